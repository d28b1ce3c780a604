"""``Maze-v0``: the lecture's grid maze for tabular Q-learning (``docs/seed-systems.md`` §1):
an agent walks a walled grid from a start cell to a goal cell, observing ``(x, y, goal_x,
goal_y)``, with +10 at the goal, -0.1 per other step and 40 steps per episode; the start and
goal may be drawn every episode (``Maze`` gives the rules and the choices the lecture leaves
open)."""

from __future__ import annotations

from collections import deque
from importlib import resources
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState

#: The ``(dx, dy)`` of each action, in action order: up, down, left, right (``y`` grows downward).
ACTION_DELTAS = np.array([[0, -1], [0, 1], [-1, 0], [1, 0]], dtype=np.int32)
ACTION_NAMES = ("up", "down", "left", "right")

LAYOUT_CHARS = "#.SGK"

# Render colours, indexed by the cell codes of ``Maze.render``.
_WALL, _FREE, _GOAL, _SUB_GOAL, _AGENT = range(5)
_PALETTE = np.array(
    [
        [50, 50, 60],  # wall: dark
        [235, 235, 230],  # free: light
        [40, 170, 70],  # goal: green
        [235, 200, 40],  # sub-goal, not yet visited: yellow
        [50, 100, 220],  # agent: blue
    ],
    dtype=np.uint8,
)


def default_layout() -> str:
    """The shipped default layout, ``jaxdqn/envs/layouts/default.txt``, as text."""
    return (resources.files("jaxdqn.envs") / "layouts" / "default.txt").read_text()


@struct.dataclass
class MazeState(EnvState):
    position: jax.Array  # int32 [2]: the agent's (x, y)
    goal: jax.Array  # int32 [2]: the goal's (x, y)
    sub_goal_visited: jax.Array  # bool []: the K cell was entered this episode
    time: jax.Array  # int32 []: steps taken this episode


@struct.dataclass
class MazeParams(EnvParams):
    random_start: bool = False
    random_goal: bool = False
    sub_goal: bool = False
    goal_reward: float = 10.0
    step_reward: float = -0.1
    sub_goal_reward: float = 5.0
    max_steps_in_episode: int = 40


def _find(grid: list[str], char: str) -> list[tuple[int, int]]:
    return [(x, y) for y, row in enumerate(grid) for x, c in enumerate(row) if c == char]


def parse_layout(layout: str) -> list[str]:
    """The layout's rows, validated; raises ``ValueError`` naming the row and character.

    Rows and columns in messages count from 0, like ``y`` and ``x``.
    """
    grid = [line.strip() for line in layout.strip().splitlines()]
    if not grid or not grid[0]:
        raise ValueError("maze layout is empty")
    width = len(grid[0])
    for y, row in enumerate(grid):
        if len(row) != width:
            raise ValueError(
                f"maze layout is not rectangular: row {y} has {len(row)} columns, row 0 has {width}"
            )
        for x, char in enumerate(row):
            if char not in LAYOUT_CHARS:
                raise ValueError(
                    f"maze layout row {y}, column {x}: unknown character {char!r} "
                    f"(use '#' wall, '.' free, 'S' start, 'G' goal, 'K' sub-goal)"
                )
    for char, name, allowed in (
        ("S", "start", (1,)),
        ("G", "goal", (1,)),
        ("K", "sub-goal", (0, 1)),
    ):
        cells = _find(grid, char)
        if len(cells) not in allowed:
            where = ", ".join(f"row {y} column {x}" for x, y in cells) or "none"
            need = "exactly one" if allowed == (1,) else "at most one"
            raise ValueError(
                f"maze layout needs {need} {char!r} ({name}) cell, found {len(cells)}: {where}"
            )
    # Exactly one S and one G: at least two free cells. Every free cell must be reachable.
    height = len(grid)
    start = _find(grid, "S")[0]
    reached = {start}
    frontier = deque([start])
    while frontier:
        x, y = frontier.popleft()
        for dx, dy in ACTION_DELTAS.tolist():
            nx, ny = x + dx, y + dy
            if 0 <= nx < width and 0 <= ny < height and grid[ny][nx] != "#":
                if (nx, ny) not in reached:
                    reached.add((nx, ny))
                    frontier.append((nx, ny))
    for y, row in enumerate(grid):
        for x, char in enumerate(row):
            if char != "#" and (x, y) not in reached:
                raise ValueError(
                    f"maze layout row {y}, column {x}: free cell {char!r} cannot be reached "
                    f"from 'S'; every free cell must be connected"
                )
    return grid


class Maze(Environment[MazeState, MazeParams]):
    """The lecture's grid maze; actions ``0`` up, ``1`` down, ``2`` left, ``3`` right.

    The agent walks a grid with walls from a start cell to a goal cell. It observes its own cell
    and the goal's cell, ``(x, y, goal_x, goal_y)`` as ``float32``; it moves up, down, left or
    right; it gets +10 at the goal and -0.1 on every other step; an episode ends at the goal or
    after 40 steps. The lecture's constructor is ``Maze(maze_layout, sub_goal=False,
    random_start=False, random_goal=False)``: here the layout (which fixes array shapes) is a
    constructor option and the three flags are array leaves of ``MazeParams``, so one vmapped
    sweep may mix them.

    Choices the lecture leaves open, made here:

    - Layout. Text, one line per row: ``#`` wall, ``.`` free, ``S`` start, ``G`` goal, ``K`` the
      optional sub-goal; ``S``, ``G`` and ``K`` cells are free cells. Leading and trailing
      whitespace of the text and of each line is ignored. The layout must be rectangular, hold
      exactly one ``S``, exactly one ``G`` (so at least two free cells) and at most one ``K``,
      and every free cell must be reachable from ``S`` (a randomly drawn start or goal could
      otherwise be unsolvable). The lecture's layout is not in the document; the default,
      ``layouts/default.txt``, is a 9 x 9 maze whose shortest ``S`` -> ``G`` path is 16 steps,
      with ``K`` on a side corridor off that path; any two free cells are at most 20 steps apart,
      so every random start/goal pair is solvable within the 40-step limit.
    - Coordinates. ``x`` is the column (0 at the left), ``y`` the row (0 at the top line of the
      text). Actions: ``0`` up (``y - 1``), ``1`` down (``y + 1``), ``2`` left (``x - 1``),
      ``3`` right (``x + 1``). A move into a wall or across the border leaves the agent in place
      (and costs the step reward).
    - Reward. The step that enters the goal pays ``goal_reward`` (+10) alone, not
      ``goal_reward + step_reward``, and terminates the episode; every other step pays
      ``step_reward`` (-0.1). The episode is truncated after ``max_steps_in_episode`` (40)
      steps; reaching the goal on the 40th step is a termination.
    - Sub-goal. The lecture names the flag ``sub_goal`` but never explains it. Here, with
      ``sub_goal`` on, the first step of an episode that enters the ``K`` cell pays
      ``sub_goal_reward`` in addition to that step's reward; later visits pay nothing extra. An
      episode that starts on ``K`` (possible with ``random_start``) counts it as visited. The
      state keeps a ``sub_goal_visited`` flag but the observation stays the lecture's four
      numbers, so with ``sub_goal`` on the observation is non-Markov until the bonus is taken
      (the same cell is worth more before than after); afterwards it is Markov again. With
      ``sub_goal`` off, ``K`` is an ordinary free cell. A goal drawn onto ``K`` by
      ``random_goal`` pays both rewards on the step that enters it.
    - Randomization, drawn from the reset key of every episode, uniformly over free cells:
      ``random_goal`` draws the goal (excluding the layout's ``S`` when the start is fixed);
      ``random_start`` draws the start among the free cells other than the goal. With both,
      the pair is uniform over all ordered pairs of distinct free cells. With neither, the
      episode runs from ``S`` to ``G``. The start is never the goal.

    Static options: ``layout`` (text, see *Layout* above; ``None`` is the shipped
    default) and ``cell_px`` (pixels per cell side in ``render``).

    Static arrays, fixed by the layout (numpy):

    - ``wall_mask``: ``bool [height, width]``, indexed ``[y, x]``.
    - ``free_cells``: ``int32 [num_free_cells, 2]``, the ``(x, y)`` of each free cell in
      row-major order (the numbering tabular Q-learning uses); ``cell_index(x, y)``
      (jittable) is the inverse.
    - ``start_cell``, ``goal_cell``: ``(x, y)`` of ``S`` and ``G``; ``sub_goal_cell``: of ``K``,
      or ``None`` when the layout has none.
    """

    id = "Maze-v0"

    def __init__(self, layout: str | None = None, cell_px: int = 16):
        if int(cell_px) < 1:
            raise ValueError(f"Maze-v0: cell_px must be >= 1, got {cell_px!r}")
        self.cell_px = int(cell_px)
        grid = parse_layout(default_layout() if layout is None else layout)
        self.layout = "\n".join(grid)
        self.height = len(grid)
        self.width = len(grid[0])
        self.wall_mask = np.array([[c == "#" for c in row] for row in grid], dtype=bool)
        self.free_cells = np.array(
            [
                (x, y)
                for y in range(self.height)
                for x in range(self.width)
                if not self.wall_mask[y, x]
            ],
            dtype=np.int32,
        )
        self.num_free_cells = len(self.free_cells)
        self.cell_index_map = np.full((self.height, self.width), -1, dtype=np.int32)
        self.cell_index_map[self.free_cells[:, 1], self.free_cells[:, 0]] = np.arange(
            self.num_free_cells, dtype=np.int32
        )
        self.start_cell = _find(grid, "S")[0]
        self.goal_cell = _find(grid, "G")[0]
        sub_goals = _find(grid, "K")
        self.sub_goal_cell = sub_goals[0] if sub_goals else None

    @property
    def default_params(self) -> MazeParams:
        return MazeParams()

    @property
    def num_actions(self) -> int:
        return 4

    def observation_space(self, params: MazeParams | None = None) -> Box:
        """``(x, y, goal_x, goal_y)``: integer cell coordinates as ``float32``."""
        high = np.array([self.width - 1, self.height - 1] * 2, dtype=np.float32)
        return Box(0.0, high, (4,), jnp.float32)

    def check_params(self, params: MazeParams) -> None:
        super().check_params(params)
        for field in ("random_start", "random_goal", "sub_goal"):
            value = np.asarray(getattr(params, field))
            if not np.all((value == 0) | (value == 1)):
                raise ValueError(f"Maze-v0: {field}={getattr(params, field)!r} must be a bool")
        for field in ("goal_reward", "step_reward", "sub_goal_reward"):
            if not np.all(np.isfinite(np.asarray(getattr(params, field), dtype=np.float64))):
                raise ValueError(f"Maze-v0: {field}={getattr(params, field)!r} must be finite")
        steps = np.asarray(params.max_steps_in_episode)
        if not np.all(steps == np.round(steps)):
            raise ValueError(
                f"Maze-v0: max_steps_in_episode={params.max_steps_in_episode!r} must be an integer"
            )
        if self.sub_goal_cell is None and np.any(np.asarray(params.sub_goal)):
            raise ValueError(
                f"Maze-v0: sub_goal={params.sub_goal!r} needs a 'K' cell, and the layout has none"
            )

    def cell_index(self, x: jax.Array, y: jax.Array) -> jax.Array:
        """Index of cell ``(x, y)`` in ``free_cells`` (``int32``), or -1 for a wall or a cell
        outside the grid. Jittable and broadcasting."""
        x = jnp.asarray(x, jnp.int32)
        y = jnp.asarray(y, jnp.int32)
        inside = (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
        index = jnp.asarray(self.cell_index_map)[
            jnp.clip(y, 0, self.height - 1), jnp.clip(x, 0, self.width - 1)
        ]
        return jnp.where(inside, index, -1)

    def _sub_goal_xy(self) -> jax.Array:
        # A layout without K gets a cell no agent can occupy, so the bonus never fires.
        cell = (-1, -1) if self.sub_goal_cell is None else self.sub_goal_cell
        return jnp.array(cell, jnp.int32)

    def reset_env(self, key: jax.Array, params: MazeParams) -> tuple[jax.Array, MazeState]:
        key_goal, key_start = jax.random.split(key)
        free_cells = jnp.asarray(self.free_cells)
        start_index = self.cell_index_map[self.start_cell[1], self.start_cell[0]]
        goal_index = self.cell_index_map[self.goal_cell[1], self.goal_cell[0]]
        random_start = jnp.asarray(params.random_start, bool)
        random_goal = jnp.asarray(params.random_goal, bool)
        # A drawn goal avoids the fixed start; a drawn start avoids the goal, drawn or not.
        drawn_goal = self._draw_free_cell(key_goal, start_index, ~random_start)
        goal_index = jnp.where(random_goal, drawn_goal, goal_index)
        drawn_start = self._draw_free_cell(key_start, goal_index, jnp.bool_(True))
        start_index = jnp.where(random_start, drawn_start, start_index)
        position = free_cells[start_index]
        state = MazeState(
            position=position,
            goal=free_cells[goal_index],
            sub_goal_visited=jnp.all(position == self._sub_goal_xy()),
            time=jnp.int32(0),
        )
        return self.get_obs(state), state

    def _draw_free_cell(self, key: jax.Array, excluded: jax.Array, exclude: jax.Array) -> jax.Array:
        """A free-cell index drawn uniformly, skipping index ``excluded`` when ``exclude``."""
        count = self.num_free_cells - exclude.astype(jnp.int32)
        index = jax.random.randint(key, (), 0, count, dtype=jnp.int32)
        return index + (exclude & (index >= excluded)).astype(jnp.int32)

    def next_position(self, position: jax.Array, action: jax.Array) -> jax.Array:
        """The cell after ``action`` from ``position`` (``int32 [2]``); walls and border block."""
        target = position + jnp.asarray(ACTION_DELTAS)[action]
        x, y = target[0], target[1]
        inside = (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
        wall = jnp.asarray(self.wall_mask)[
            jnp.clip(y, 0, self.height - 1), jnp.clip(x, 0, self.width - 1)
        ]
        return jnp.where(inside & ~wall, target, position)

    def step_env(
        self, key: jax.Array, state: MazeState, action: jax.Array, params: MazeParams
    ) -> tuple[jax.Array, MazeState, jax.Array, jax.Array, dict[str, Any]]:
        position = self.next_position(state.position, action)
        terminated = jnp.all(position == state.goal)
        on_sub_goal = jnp.all(position == self._sub_goal_xy())
        bonus = jnp.asarray(params.sub_goal, bool) & on_sub_goal & ~state.sub_goal_visited
        reward = jnp.where(terminated, params.goal_reward, params.step_reward) + jnp.where(
            bonus, params.sub_goal_reward, 0.0
        )
        state = MazeState(
            position=position,
            goal=state.goal,
            sub_goal_visited=state.sub_goal_visited | on_sub_goal,
            time=state.time + 1,
        )
        return self.get_obs(state), state, reward, terminated, {}

    def get_obs(self, state: MazeState, params: MazeParams | None = None) -> jax.Array:
        """``float32 [4]``: ``(x, y, goal_x, goal_y)``."""
        return jnp.concatenate([state.position, state.goal]).astype(jnp.float32)

    def render(self, state: MazeState, params: MazeParams | None = None) -> jax.Array:
        """``uint8 [height * cell_px, width * cell_px, 3]``: walls dark, free cells light, the
        goal green, the sub-goal yellow (while ``sub_goal`` is on and it is not yet visited;
        a goal on it is drawn green), the agent blue (drawn last)."""
        params = self.default_params if params is None else params
        codes = jnp.where(jnp.asarray(self.wall_mask), _WALL, _FREE)
        if self.sub_goal_cell is not None:
            kx, ky = self.sub_goal_cell
            show = jnp.asarray(params.sub_goal, bool) & ~state.sub_goal_visited
            codes = codes.at[ky, kx].set(jnp.where(show, _SUB_GOAL, codes[ky, kx]))
        # The goal is drawn over a sub-goal it was drawn onto, the agent over everything.
        codes = codes.at[state.goal[1], state.goal[0]].set(_GOAL)
        codes = codes.at[state.position[1], state.position[0]].set(_AGENT)
        frame = jnp.asarray(_PALETTE)[codes]
        return jnp.repeat(jnp.repeat(frame, self.cell_px, axis=0), self.cell_px, axis=1)
