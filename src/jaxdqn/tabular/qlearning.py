"""Tabular Q-learning on ``Maze-v0``, the lecture's learner (``docs/seed-systems.md`` §1): one
``float32 [F, F, 4]`` table per seed, indexed by (agent cell, goal cell, action), learned with
ε-greedy Q-learning in one jitted computation vmapped over seeds (``train_tabular`` gives the
update and the shape of a run), with the greedy-success checks and rollouts the maze
experiment reads."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar, Literal

import jax
import jax.numpy as jnp
import numpy as np

from jaxdqn import process
from jaxdqn.devices import on_each_device, pad_index
from jaxdqn.envs.core import time_limit, truncated_only
from jaxdqn.envs.maze import Maze, MazeParams, MazeState

EpsilonSchedule = Literal["constant", "linear"]
_EPSILON_SCHEDULES = ("constant", "linear")


@dataclasses.dataclass(frozen=True)
class QLearningConfig:
    """A tabular Q-learning run; every field is validated when the config is made.

    episodes: training episodes per seed (the lecture's ``max_episodes``, 300 by default).
    alpha: step size α in (0, 1]. gamma: discount γ in [0, 1].
    epsilon_schedule: "constant" (ε = ``epsilon`` throughout) or "linear" (ε from
      ``epsilon`` to ``epsilon_final`` over the first ``epsilon_decay_fraction`` of the
      episodes, then constant); ε changes between episodes, never within one.
    initial_q: the value every table entry starts from.
    history_every: a copy of the table is kept after every ``history_every`` episodes (and
      before the first), for the value heat-map animation and for ``greedy_success`` along
      training; ``H = episodes // history_every + 1`` copies.
    """

    episodes: int = 300
    alpha: float = 0.1
    gamma: float = 0.9
    epsilon_schedule: EpsilonSchedule = "constant"
    epsilon: float = 0.1
    epsilon_final: float = 0.05
    epsilon_decay_fraction: float = 0.5
    initial_q: float = 0.0
    history_every: int = 10

    def __post_init__(self) -> None:
        def fail(name: str, why: str) -> None:
            raise ValueError(f"QLearningConfig.{name}={getattr(self, name)!r}: {why}")

        for name in ("episodes", "history_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                fail(name, "must be an int")
            if value < 1:
                fail(name, "must be >= 1")
        for name in ("alpha", "gamma", "epsilon", "epsilon_final", "epsilon_decay_fraction"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                fail(name, "must be a number")
            if not math.isfinite(value):
                fail(name, "must be finite")
        if isinstance(self.initial_q, bool) or not isinstance(
            self.initial_q, int | float | np.floating
        ):
            fail("initial_q", "must be a number")
        if not math.isfinite(self.initial_q):
            fail("initial_q", "must be finite")
        if not 0.0 < self.alpha <= 1.0:
            fail("alpha", "must be in (0, 1]")
        if not 0.0 <= self.gamma <= 1.0:
            fail("gamma", "must be in [0, 1]")
        for name in ("epsilon", "epsilon_final"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                fail(name, "must be in [0, 1]")
        if not 0.0 < self.epsilon_decay_fraction <= 1.0:
            fail("epsilon_decay_fraction", "must be in (0, 1]")
        if self.epsilon_schedule not in _EPSILON_SCHEDULES:
            fail("epsilon_schedule", f"must be one of {', '.join(_EPSILON_SCHEDULES)}")
        if self.history_every > self.episodes:
            fail("history_every", f"must be <= episodes ({self.episodes})")

    @property
    def num_history(self) -> int:
        """Tables kept: before training and after every ``history_every`` episodes."""
        return self.episodes // self.history_every + 1

    @property
    def history_episodes(self) -> np.ndarray:
        """``int [H]``: episodes finished when each history table was taken."""
        return np.arange(self.num_history, dtype=np.int64) * self.history_every

    def replace(self, **changes: Any) -> QLearningConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class TabularResult:
    """Per-seed results of ``train_tabular``; every array has a leading seed axis ``[S, ...]``.

    ``F`` is the maze's ``num_free_cells``; tables are indexed ``[cell, goal, action]``.
    """

    env_id: str
    config: QLearningConfig
    env_params: MazeParams  # the parameters trained on (host arrays)
    seeds: np.ndarray  # int64 [S]
    episode_returns: np.ndarray  # float32 [S, episodes]: undiscounted return
    episode_lengths: np.ndarray  # int32 [S, episodes]: steps taken
    episode_reached_goal: np.ndarray  # bool [S, episodes]: the episode terminated at the goal
    # bool [S, episodes]: after the episode, the greedy policy (argmax, first on ties) reaches
    # the goal within the time limit for every (start, goal) pair the reset can draw
    episode_solved: np.ndarray
    q_table: np.ndarray  # float32 [S, F, F, 4]: after the last episode
    q_history: np.ndarray  # float32 [S, H, F, F, 4]: after config.history_episodes
    wall_time: float = float("nan")

    @property
    def num_seeds(self) -> int:
        return len(self.seeds)

    @property
    def history_episodes(self) -> np.ndarray:
        return self.config.history_episodes

    def episodes_to_solve(self) -> np.ndarray:
        """``float64 [S]``: episodes trained when ``episode_solved`` first holds (nan: never
        within the run)."""
        solved = np.asarray(self.episode_solved, bool)
        first = np.argmax(solved, axis=1) + 1
        return np.where(solved.any(axis=1), first, np.nan).astype(np.float64)

    def steps_to_solve(self) -> np.ndarray:
        """``float64 [S]``: environment steps taken until ``episode_solved`` first holds (the
        lengths of those episodes summed; nan: never)."""
        episodes = self.episodes_to_solve()
        steps = np.cumsum(np.asarray(self.episode_lengths, np.int64), axis=1)
        done = np.isfinite(episodes)
        index = np.where(done, episodes, 1).astype(np.int64) - 1
        taken = np.take_along_axis(steps, index[:, None], axis=1)[:, 0]
        return np.where(done, taken, np.nan).astype(np.float64)

    _ARRAYS: ClassVar[tuple[str, ...]] = (
        "seeds",
        "episode_returns",
        "episode_lengths",
        "episode_reached_goal",
        "episode_solved",
        "q_table",
        "q_history",
    )

    def save(self, path: str | os.PathLike) -> Path:
        """One ``.npz`` (no pickle), written atomically; ``load`` reads it back."""
        from jaxdqn.io.rundir import atomic_write

        meta = {
            "env_id": self.env_id,
            "config": self.config.to_dict(),
            "env_params": {
                f.name: np.asarray(getattr(self.env_params, f.name)).item()
                for f in dataclasses.fields(self.env_params)
            },
            "wall_time": self.wall_time,
        }
        buffer = io.BytesIO()
        arrays = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        np.savez(buffer, meta=np.asarray(json.dumps(meta)), **arrays)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, buffer.getvalue())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> TabularResult:
        """Read a ``save``d file, refusing (``ValueError`` naming the file and the entry) one
        whose metadata or arrays are not what ``save`` writes: a loaded file is untrusted."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta_text = str(data["meta"]) if "meta" in data.files else None
                arrays = {name: np.asarray(data[name]) for name in cls._ARRAYS if name in data}
        except (OSError, EOFError, ValueError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: not a saved tabular run ({error})") from error
        missing = [name for name in cls._ARRAYS if name not in arrays]
        if meta_text is None or missing:
            raise ValueError(
                f"{path} has no {', '.join(['meta'] * (meta_text is None) + missing)}: it was "
                "saved by a jaxdqn without them; train again"
            )
        try:
            meta = json.loads(meta_text)
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: its meta is not JSON ({error})") from error
        return cls(**_checked_meta(path, meta), **_checked_arrays(path, meta, arrays))


def _checked_meta(path: Any, meta: Any) -> dict[str, Any]:
    """``env_id``, ``config``, ``env_params`` and ``wall_time`` of a saved file, checked."""
    keys = {"env_id", "config", "env_params", "wall_time"}
    if not isinstance(meta, dict) or set(meta) != keys:
        found = sorted(meta) if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{path}: its meta must hold {sorted(keys)}, found {found}")
    if not isinstance(meta["env_id"], str):
        raise ValueError(f"{path}: env_id {meta['env_id']!r} is not a string")
    made = {}
    for name, kind in (("config", QLearningConfig), ("env_params", MazeParams)):
        fields = {f.name for f in dataclasses.fields(kind)}
        value = meta[name]
        if not isinstance(value, dict) or not set(value) <= fields:
            extra = sorted(set(value) - fields) if isinstance(value, dict) else value
            raise ValueError(f"{path}: {name} has entries {kind.__name__} lacks: {extra!r}")
        try:
            made[name] = kind(**value)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{path}: {name}: {error}") from error
    Maze().check_params(made["env_params"])
    wall_time = meta["wall_time"]
    if isinstance(wall_time, bool) or not isinstance(wall_time, int | float):
        raise ValueError(f"{path}: wall_time {wall_time!r} is not a number")
    return {"env_id": meta["env_id"], **made, "wall_time": float(wall_time)}


def _checked_arrays(path: Any, meta: dict, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The arrays of a saved file, each with the seeds' leading axis and its own shape."""
    seeds = arrays["seeds"]
    if seeds.ndim != 1 or seeds.dtype.kind not in "iu" or len(set(seeds.tolist())) != len(seeds):
        raise ValueError(
            f"{path}: seeds must be distinct ints [S], got {seeds.dtype} {seeds.shape}"
        )
    episodes = int(meta["config"]["episodes"]) if "episodes" in meta["config"] else 300
    count = len(seeds)
    for name in ("episode_returns", "episode_lengths", "episode_reached_goal", "episode_solved"):
        if arrays[name].shape != (count, episodes):
            raise ValueError(
                f"{path}: {name} has shape {list(arrays[name].shape)}, expected "
                f"{[count, episodes]} ({count} seeds × {episodes} episodes)"
            )
    table = arrays["q_table"]
    if table.ndim != 4 or table.shape[0] != count or table.shape[3] != 4:
        raise ValueError(f"{path}: q_table has shape {list(table.shape)}, expected [S, F, F, 4]")
    history = arrays["q_history"]
    if history.ndim != 5 or history.shape[0] != count or history.shape[2:] != table.shape[1:]:
        raise ValueError(
            f"{path}: q_history has shape {list(history.shape)}, expected [S, H, F, F, 4]"
        )
    return arrays


# --------------------------------------------------------------------------------------------
# Resolving inputs
# --------------------------------------------------------------------------------------------


def resolve_maze(env: Any) -> tuple[str, Maze, MazeParams]:
    """``(env_id, maze, params)`` from ``"Maze-v0"``, an ``(env, params)`` pair or a ``Maze``."""
    from jaxdqn.envs.resolve import resolve_jax

    env_id, environment, params = resolve_jax(env)
    if not isinstance(environment, Maze):
        raise ValueError(
            f"tabular Q-learning needs a Maze-v0 environment (a table over free cells), "
            f"got {type(environment).__name__}"
        )
    if any(np.ndim(leaf) for leaf in jax.tree.leaves(params)):
        raise ValueError("tabular Q-learning takes scalar MazeParams (one setting per run)")
    return env_id, environment, params


def epsilon_at(config: QLearningConfig, episode: jax.Array) -> jax.Array:
    """ε used throughout episode ``episode`` (0-based)."""
    if config.epsilon_schedule == "constant":
        return jnp.float32(config.epsilon)
    decay_episodes = max(config.episodes * config.epsilon_decay_fraction, 1.0)
    progress = jnp.minimum(episode / decay_episodes, 1.0)
    return jnp.float32(config.epsilon + progress * (config.epsilon_final - config.epsilon))


def state_cells(env: Maze, state: MazeState) -> tuple[jax.Array, jax.Array]:
    cell = env.cell_index(state.position[0], state.position[1])
    goal = env.cell_index(state.goal[0], state.goal[1])
    return cell, goal


def start_goal_pairs(env: Maze, params: MazeParams) -> np.ndarray:
    """``int [P, 2]``: every ``(start cell, goal cell)`` the environment's reset can draw.

    Fixed start and goal: the one pair ``(S, G)``. ``random_start``: every start other than
    ``G``. ``random_goal``: every goal other than ``S`` from ``S``. Both: every ordered pair
    of distinct free cells.
    """
    cells = np.arange(env.num_free_cells)
    start = int(env.cell_index_map[env.start_cell[1], env.start_cell[0]])
    goal = int(env.cell_index_map[env.goal_cell[1], env.goal_cell[0]])
    random_start = bool(np.asarray(params.random_start))
    random_goal = bool(np.asarray(params.random_goal))
    goals = cells if random_goal else [goal]
    starts = cells if random_start else [start]
    pairs = [(s, g) for g in goals for s in starts if s != g]
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def next_cell_table(env: Maze) -> np.ndarray:
    """``int [F, 4]``: the free cell reached by each action from each free cell."""
    positions = jnp.asarray(env.free_cells)
    actions = jnp.arange(4)
    moved = jax.vmap(lambda p: jax.vmap(lambda a: env.next_position(p, a))(actions))(positions)
    return np.asarray(env.cell_index(moved[..., 0], moved[..., 1]))


def greedy_reaches(
    moves: jax.Array, q: jax.Array, starts: jax.Array, goals: jax.Array, limit: int
) -> jax.Array:
    """``bool [P]``: does the greedy policy of ``q [F, F, 4]`` (``argmax_a``, first on ties)
    walk from ``starts [P]`` to ``goals [P]`` within ``limit`` steps? ``moves [F, 4]`` is
    ``next_cell_table``. The maze is deterministic, so one walk per pair decides it."""
    policy = jnp.argmax(q, axis=-1)  # [F, F]: action of (cell, goal)

    def step(carry, _):
        cell, reached = carry
        cell = moves[cell, policy[cell, goals]]
        return (cell, reached | (cell == goals)), None

    init = (starts, jnp.zeros(starts.shape, bool))
    (_, reached), _ = jax.lax.scan(step, init, None, length=limit)
    return reached


def padded_pairs(env: Maze, params: MazeParams) -> tuple[np.ndarray, np.ndarray]:
    """``(starts, goals)``, ``int32 [P']``: ``start_goal_pairs`` padded to ``P' =
    max(P, F)`` by repeating the first pair, so that the fixed, random-start and random-goal
    settings of one layout share one compiled training program; a repeated pair changes
    neither "every pair solved" nor its cost's shape."""
    pairs = start_goal_pairs(env, params)
    size = max(len(pairs), env.num_free_cells)
    if len(pairs):
        pairs = np.concatenate([pairs, np.repeat(pairs[:1], size - len(pairs), axis=0)])
    return pairs[:, 0].astype(np.int32), pairs[:, 1].astype(np.int32)


def greedy_with_random_ties(key: jax.Array, q_row: jax.Array) -> jax.Array:
    """An action of maximal ``q_row [4]``, uniformly among ties."""
    noise = jax.random.uniform(key, q_row.shape)
    return jnp.argmax(jnp.where(q_row == q_row.max(), noise, -1.0))


def choose_action(key: jax.Array, q_row: jax.Array, eps: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The ε-greedy action of one step over ``q_row [4]`` (ties broken at random), and the
    key left for the environment's step: training and rollouts choose alike."""
    key_explore, key_random, key_tie, key_env = jax.random.split(key, 4)
    greedy = greedy_with_random_ties(key_tie, q_row)
    explore = jax.random.uniform(key_explore) < eps
    return jnp.where(explore, jax.random.randint(key_random, (), 0, 4), greedy), key_env


# --------------------------------------------------------------------------------------------
# One seed
# --------------------------------------------------------------------------------------------


def _episode(
    env: Maze,
    params: MazeParams,
    config: QLearningConfig,
    limit: int,
    seed_key: jax.Array,
    q: jax.Array,
    episode: jax.Array,
) -> tuple[jax.Array, tuple[jax.Array, jax.Array, jax.Array]]:
    """One ε-greedy episode of one seed: ``q [F, F, 4] -> (q, (return, length, reached))``.

    ``episode`` is unbatched (shared by all seeds of a batch)."""
    episode_key = jax.random.fold_in(seed_key, episode)
    _, state = env.reset_env(jax.random.fold_in(episode_key, 0), params)
    eps = epsilon_at(config, episode)
    gamma = jnp.float32(config.gamma)
    alpha = jnp.float32(config.alpha)

    def step(carry, t):
        q, state, done, episode_return, length, reached = carry
        cell, goal = state_cells(env, state)
        action, key_env = choose_action(jax.random.fold_in(episode_key, t + 1), q[cell, goal], eps)
        _, next_state, reward, terminated, _ = env.step_env(key_env, state, action, params)
        terminated = jnp.asarray(terminated, bool)
        truncated = truncated_only(terminated, env.is_truncated(next_state, params))
        next_cell, _ = state_cells(env, next_state)
        # Termination: no bootstrap. Truncation: bootstrap from the real next state.
        bootstrap = jnp.where(terminated, 0.0, gamma * q[next_cell, goal].max())
        target = reward + bootstrap
        old = q[cell, goal, action]
        active = ~done
        q = q.at[cell, goal, action].set(jnp.where(active, old + alpha * (target - old), old))
        episode_return = episode_return + jnp.where(active, reward, 0.0)
        length = length + active.astype(jnp.int32)
        reached = reached | (active & terminated)
        done = done | terminated | truncated
        return (q, next_state, done, episode_return, length, reached), None

    init = (q, state, jnp.bool_(False), jnp.float32(0.0), jnp.int32(0), jnp.bool_(False))
    steps = jnp.arange(limit, dtype=jnp.int32)
    (q, _, _, episode_return, length, reached), _ = jax.lax.scan(step, init, steps)
    return q, (episode_return, length, reached)


# Compiled functions, shared by every call with the same maze layout and static settings
# (``MazeParams`` are traced arguments, so the three randomization settings of a layout share
# one compilation).
_COMPILED: dict[tuple, Any] = {}


def cached_program(key: tuple, build):
    if key not in _COMPILED:
        _COMPILED[key] = build()
    return _COMPILED[key]


def maze_key(env: Maze) -> tuple:
    return (type(env), env.layout, env.cell_px)


def _make_train(env: Maze, config: QLearningConfig, limit: int):
    """``(seeds int32 [S], params, starts [P], goals [P]) -> (q [S,F,F,4], history
    [S,H,F,F,4], returns [S,E], lengths [S,E], reached [S,E], solved [S,E])``: one device's
    block of seeds.

    Shape of a run, PureJaxRL's for tabular:

    - ``episode(seed, q, e)`` is one episode of one seed: a reset, then a ``lax.scan`` over the
      fixed ``max_steps_in_episode`` steps; a step after the episode ended changes nothing
      (masking, not a ``lax.cond``, so ``vmap`` never runs two branches around the table).
    - After every episode, each seed's greedy policy walks every ``(starts, goals)`` pair
      (``greedy_reaches``): ``solved`` is whether it reached every goal, so "episodes until
      solved" is exact, not rounded up to the next recorded table.
    - A ``lax.scan`` over blocks of ``history_every`` episodes, each a ``lax.scan`` over its
      episodes, records a copy of every seed's table after each block.
    - Every random draw of seed ``s`` in episode ``e`` comes from ``fold_in(key(s), e)``
      (reset from ``fold_in(., 0)``, step ``t`` from ``fold_in(., t + 1)``): no key is carried,
      and the episode index is unbatched, so seed ``s`` alone equals seed ``s`` in a batch.
    """
    num_cells = env.num_free_cells
    every = config.history_every
    blocks = config.episodes // every
    remainder = config.episodes - blocks * every
    moves = jnp.asarray(next_cell_table(env))

    def run_episodes(q, seed_keys, params, pairs, first_episode, count):
        def one_seed(key, table, e):
            table, (episode_return, length, reached) = _episode(
                env, params, config, limit, key, table, e
            )
            solved = greedy_reaches(moves, table, *pairs, limit).all()
            return table, (episode_return, length, reached, solved)

        def body(q, e):
            return jax.vmap(lambda k, table: one_seed(k, table, e))(seed_keys, q)

        episodes = first_episode + jnp.arange(count, dtype=jnp.int32)
        return jax.lax.scan(body, q, episodes)  # logs [count, S]

    def train_block(seeds, params, starts, goals):
        seed_keys = jax.vmap(jax.random.key)(seeds)
        q0 = jnp.full((seeds.shape[0], num_cells, num_cells, 4), config.initial_q, jnp.float32)
        pairs = (starts, goals)

        def block(q, b):
            q, logs = run_episodes(q, seed_keys, params, pairs, b * every, every)
            return q, (q, logs)

        q, (history, logs) = jax.lax.scan(block, q0, jnp.arange(blocks, dtype=jnp.int32))
        # [blocks, every, S] -> [blocks * every, S]
        logs = jax.tree.map(lambda x: x.reshape((blocks * every, *x.shape[2:])), logs)
        if remainder:
            q, tail = run_episodes(q, seed_keys, params, pairs, blocks * every, remainder)
            logs = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), logs, tail)
        history = jnp.concatenate([q0[None], history])  # [H, S, ...]
        returns, lengths, reached, solved = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), logs)
        return q, jnp.swapaxes(history, 0, 1), returns, lengths, reached, solved

    return train_block


def _compiled_train(env: Maze, config: QLearningConfig, limit: int, devices: list) -> Any:
    """``(seeds [S], params, starts [P], goals [P]) -> outputs [S, ...]`` on host: each device
    runs the one-device program on its contiguous block of seeds (``on_each_device``, as the
    DQN driver)."""
    key = ("train", maze_key(env), config, limit)
    program = cached_program(key, lambda: jax.jit(_make_train(env, config, limit)))

    def train(seeds: np.ndarray, params: Any, starts, goals) -> tuple[np.ndarray, ...]:
        blocks = np.split(seeds, len(devices))
        calls = [
            jax.device_put((block, params, starts, goals), device)
            for block, device in zip(blocks, devices, strict=True)
        ]
        outputs = jax.device_get(on_each_device(program, calls))
        return tuple(np.concatenate(parts) for parts in zip(*outputs, strict=True))

    return train


def train_tabular(
    config: QLearningConfig,
    env: Any = "Maze-v0",
    seeds: int | Sequence[int] = 32,
    *,
    devices: Sequence[jax.Device] | None = None,
) -> TabularResult:
    """Tabular Q-learning, one table per seed, all seeds in one jitted computation.

    The update is the lecture's ``Q(s,a) += α (r + γ max_a' Q(s',a') − Q(s,a))``; the target is
    ``r`` alone when the step terminates (the goal is absorbing) and bootstraps from the real
    next state when the episode is cut by the time limit (truncation is not termination).
    Actions are ε-greedy; ties among the greedy actions are broken uniformly at random (an
    all-zero row would otherwise always pick "up").

    The state is the lecture's four numbers ``(x, y, goal_x, goal_y)``, held as the pair of
    free-cell indices ``(agent cell, goal cell)``: the table is ``float32 [F, F, 4]`` with
    ``F = env.num_free_cells``, indexed ``[cell, goal, action]``. With a fixed goal only the
    slice ``[:, goal_cell]`` is ever visited; with ``random_goal`` every slice is. With
    ``sub_goal`` on, the table does not see whether the bonus was taken (as the observation
    does not), so that setting is non-Markov for this learner too.

    ``_make_train`` gives the shape of a run; seed ``s`` alone equals seed ``s`` in a batch.

    Args:
      config: the run's hyperparameters.
      env: ``"Maze-v0"``, an ``(env, params)`` pair from ``jaxdqn.make`` (any layout, any of
        ``random_start`` / ``random_goal`` / ``sub_goal``), or a ``Maze`` (default params).
      seeds: a count (seeds ``0 .. n-1``) or a list of distinct ints.
      devices: the seeds are split into equal contiguous blocks, one per device (default:
        all local devices, so both cores of a 2-core CPU work; the last block is padded by
        repeating the last seed). A seed's numbers do not depend on the split.
    """
    process.setup()
    from jaxdqn.inputs import resolve_seeds

    if not isinstance(config, QLearningConfig):
        raise ValueError(f"config must be a QLearningConfig, got {type(config).__name__}")
    env_id, maze, params = resolve_maze(env)
    maze.check_params(params)
    seed_values = resolve_seeds(seeds)
    devices = list(jax.devices() if devices is None else devices)
    devices = devices[: len(seed_values)] or devices[:1]
    padded_seeds = seed_values[pad_index(len(seed_values), len(devices))].astype(np.int32)
    train = _compiled_train(maze, config, time_limit(params), devices)
    start = time.perf_counter()
    outputs = train(padded_seeds, jax.tree.map(np.asarray, params), *padded_pairs(maze, params))
    wall_time = time.perf_counter() - start
    q, history, returns, lengths, reached, solved = (x[: len(seed_values)] for x in outputs)
    return TabularResult(
        env_id=env_id,
        config=config,
        env_params=jax.device_get(params),
        seeds=seed_values,
        episode_returns=returns,
        episode_lengths=lengths,
        episode_reached_goal=reached,
        episode_solved=solved,
        q_table=q,
        q_history=history,
        wall_time=wall_time,
    )


__all__ = [
    "QLearningConfig",
    "TabularResult",
    "cached_program",
    "choose_action",
    "epsilon_at",
    "maze_key",
    "resolve_maze",
    "state_cells",
    "time_limit",
    "train_tabular",
]
