"""Tests of ``Maze-v0`` (``jaxdqn.envs.maze``), the lecture's grid maze.

Movement and rewards are checked against ``reference_move`` below, an independent numpy
rewrite of the documented rules, and against hand-worked positions on ``TINY``. Jitted
functions are module-scoped fixtures, each compiled once and reused.
"""

from __future__ import annotations

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxdqn import make
from jaxdqn.envs.maze import Maze, MazeParams, MazeState, default_layout

# x is the column, y the row (0 at the top):
#   y=0  S . # .
#   y=1  . # . .
#   y=2  . . K G
TINY = """
    S.#.
    .#..
    ..KG
"""
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
F32 = np.float32
HYPOTHESIS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def reference_move(wall: np.ndarray, position: tuple[int, int], action: int) -> tuple[int, int]:
    """The documented movement rule, written independently of the environment."""
    dx, dy = {UP: (0, -1), DOWN: (0, 1), LEFT: (-1, 0), RIGHT: (1, 0)}[action]
    x, y = position[0] + dx, position[1] + dy
    height, width = wall.shape
    if not (0 <= x < width and 0 <= y < height) or wall[y, x]:
        return position
    return (x, y)


def shortest_path_actions(wall: np.ndarray, start, goal) -> list[int]:
    """Breadth-first search over ``reference_move``: the actions of one shortest path."""
    previous = {tuple(start): None}
    frontier = deque([tuple(start)])
    while frontier:
        cell = frontier.popleft()
        for action in (UP, DOWN, LEFT, RIGHT):
            nxt = reference_move(wall, cell, action)
            if nxt not in previous:
                previous[nxt] = (cell, action)
                frontier.append(nxt)
    actions, cell = [], tuple(goal)
    while previous[cell] is not None:
        cell, action = previous[cell]
        actions.append(action)
    return actions[::-1]


def state_at(position, goal, visited: bool = False, time: int = 0) -> MazeState:
    return MazeState(
        position=jnp.array(position, jnp.int32),
        goal=jnp.array(goal, jnp.int32),
        sub_goal_visited=jnp.bool_(visited),
        time=jnp.int32(time),
    )


def take(step, state, action: int, params: MazeParams, seed: int = 0):
    """One call of a jitted ``step``, with the action's dtype fixed so it never recompiles."""
    return step(jax.random.key(seed), state, jnp.int32(action), params)


@pytest.fixture(scope="module")
def maze() -> Maze:
    return Maze()


@pytest.fixture(scope="module")
def tiny() -> Maze:
    return Maze(TINY)


@pytest.fixture(scope="module")
def step(maze):
    return jax.jit(maze.step)


@pytest.fixture(scope="module")
def tiny_step(tiny):
    return jax.jit(tiny.step)


@pytest.fixture(scope="module")
def batch_reset(maze):
    return jax.jit(jax.vmap(maze.reset, in_axes=(0, None)))


# ---------------------------------------------------------------------------------------
# Layout


def test_default_layout_is_the_shipped_file(maze):
    rows = default_layout().split()
    assert (maze.height, maze.width) == (len(rows), len(rows[0])) == (9, 9)
    np.testing.assert_array_equal(maze.wall_mask, np.array([[c == "#" for c in r] for r in rows]))
    assert maze.start_cell == (1, 1) and maze.goal_cell == (7, 7) and maze.sub_goal_cell == (5, 5)
    assert maze.num_free_cells == len(maze.free_cells) == 32
    # The documented promises: a 16-step shortest path, every pair solvable within 40 steps.
    assert len(shortest_path_actions(maze.wall_mask, maze.start_cell, maze.goal_cell)) == 16
    for cell in maze.free_cells[::5]:
        for other in maze.free_cells:
            assert len(shortest_path_actions(maze.wall_mask, cell, other)) <= 40


def test_free_cells_are_row_major_and_cell_index_inverts_them(maze):
    free = maze.free_cells
    assert free.dtype == np.int32 and free.shape == (maze.num_free_cells, 2)
    assert not maze.wall_mask[free[:, 1], free[:, 0]].any()
    assert list(map(tuple, free)) == sorted(map(tuple, free), key=lambda c: (c[1], c[0]))
    ys, xs = np.meshgrid(np.arange(-1, maze.height + 1), np.arange(-1, maze.width + 1))
    index = np.asarray(jax.jit(maze.cell_index)(xs, ys))
    inside = (xs >= 0) & (xs < maze.width) & (ys >= 0) & (ys < maze.height)
    expected_free = (
        inside & ~maze.wall_mask[np.clip(ys, 0, maze.height - 1), np.clip(xs, 0, maze.width - 1)]
    )
    assert (index[~expected_free] == -1).all()
    np.testing.assert_array_equal(free[index[expected_free]], np.stack([xs, ys], -1)[expected_free])


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        ("", "empty"),
        ("  \n\n ", "empty"),
        ("S.G\n..", "not rectangular: row 1 has 2 columns, row 0 has 3"),
        ("S.X.G", r"row 0, column 2: unknown character 'X'"),
        ("S.G\n. .", r"row 1, column 1: unknown character ' '"),
        ("..G", r"exactly one 'S' \(start\) cell, found 0"),
        ("S.S\n..G", r"exactly one 'S' \(start\) cell, found 2: row 0 column 0, row 0 column 2"),
        ("S...", r"exactly one 'G' \(goal\) cell, found 0"),
        ("S.GG", r"exactly one 'G' \(goal\) cell, found 2"),
        ("SKKG", r"at most one 'K' \(sub-goal\) cell, found 2"),
        ("S#G", r"row 0, column 2: free cell 'G' cannot be reached from 'S'"),
        ("S.G\n###\n..#", r"row 2, column 0: free cell '.' cannot be reached"),
    ],
)
def test_bad_layouts_raise_naming_the_problem(layout, message):
    with pytest.raises(ValueError, match=message):
        Maze(layout)


def test_bad_cell_px_raises():
    with pytest.raises(ValueError, match="cell_px must be >= 1, got 0"):
        Maze(TINY, cell_px=0)


@HYPOTHESIS
@given(data=st.data())
def test_any_connected_layout_parses_to_its_walls(data):
    height = data.draw(st.integers(1, 5))
    width = data.draw(st.integers(2 if height == 1 else 1, 5))
    chars = data.draw(
        st.lists(st.sampled_from("#."), min_size=height * width, max_size=height * width)
    )
    start, goal = data.draw(
        st.lists(st.integers(0, height * width - 1), min_size=2, max_size=2, unique=True)
    )
    chars[start], chars[goal] = "S", "G"
    rows = ["".join(chars[y * width : (y + 1) * width]) for y in range(height)]
    wall = np.array([[c == "#" for c in row] for row in rows])
    start_xy = (start % width, start // width)
    reachable = {start_xy}
    frontier = [start_xy]
    while frontier:
        cell = frontier.pop()
        for action in (UP, DOWN, LEFT, RIGHT):
            nxt = reference_move(wall, cell, action)
            if nxt not in reachable:
                reachable.add(nxt)
                frontier.append(nxt)
    if len(reachable) < (~wall).sum():
        with pytest.raises(ValueError, match="cannot be reached from 'S'"):
            Maze("\n".join(rows))
        return
    env = Maze("\n".join(rows))
    np.testing.assert_array_equal(env.wall_mask, wall)
    assert env.start_cell == start_xy and env.goal_cell == (goal % width, goal // width)
    assert env.num_free_cells == (~wall).sum()
    np.testing.assert_array_equal(
        env.cell_index_map[env.free_cells[:, 1], env.free_cells[:, 0]],
        np.arange(env.num_free_cells),
    )


# ---------------------------------------------------------------------------------------
# Spaces


def test_spaces(tiny):
    space = tiny.observation_space()
    assert space.shape == (4,) and space.dtype == jnp.float32
    np.testing.assert_array_equal(space.low, [0, 0, 0, 0])
    np.testing.assert_array_equal(space.high, [3, 2, 3, 2])
    assert tiny.num_actions == 4 and tiny.action_space().n == 4


# ---------------------------------------------------------------------------------------
# Movement


@pytest.mark.parametrize(
    ("position", "action", "expected"),
    [
        ((0, 0), UP, (0, 0)),  # border
        ((0, 0), LEFT, (0, 0)),  # border
        ((0, 0), RIGHT, (1, 0)),
        ((0, 0), DOWN, (0, 1)),
        ((1, 0), RIGHT, (1, 0)),  # wall at (2, 0)
        ((1, 0), DOWN, (1, 0)),  # wall at (1, 1)
        ((1, 0), LEFT, (0, 0)),
        ((3, 0), UP, (3, 0)),  # border
        ((3, 0), RIGHT, (3, 0)),  # border
        ((3, 0), LEFT, (3, 0)),  # wall at (2, 0)
        ((3, 0), DOWN, (3, 1)),
        ((2, 1), LEFT, (2, 1)),  # wall at (1, 1)
        ((2, 1), UP, (2, 1)),  # wall at (2, 0)
        ((2, 1), DOWN, (2, 2)),
        ((0, 2), DOWN, (0, 2)),  # border
        ((0, 2), RIGHT, (1, 2)),
    ],
)
def test_walls_and_border_block_moves(tiny, tiny_step, position, action, expected):
    params = tiny.default_params
    obs, state, reward, terminated, truncated, _ = take(
        tiny_step, state_at(position, (3, 2)), action, params
    )
    np.testing.assert_array_equal(state.position, expected)
    np.testing.assert_array_equal(obs, [*expected, 3, 2])
    assert reward == F32(-0.1) and not terminated and not truncated
    assert reference_move(tiny.wall_mask, position, action) == expected


@HYPOTHESIS
@given(
    cell=st.integers(0, 31),
    goal=st.integers(0, 31),
    action=st.integers(0, 3),
    sub_goal=st.booleans(),
    visited=st.booleans(),
)
def test_every_transition_matches_the_reference(maze, step, cell, goal, action, sub_goal, visited):
    if cell == goal:
        goal = (goal + 1) % maze.num_free_cells
    position = tuple(int(v) for v in maze.free_cells[cell])
    goal_xy = tuple(int(v) for v in maze.free_cells[goal])
    params = maze.default_params.replace(sub_goal=sub_goal)
    _, _, reward, terminated, truncated, info = take(
        step, state_at(position, goal_xy, visited), action, params
    )
    expected = reference_move(maze.wall_mask, position, action)
    np.testing.assert_array_equal(info["final_observation"], [*expected, *goal_xy])
    reached = expected == goal_xy
    bonus = F32(5.0) if sub_goal and not visited and expected == maze.sub_goal_cell else F32(0.0)
    assert reward == (F32(10.0) if reached else F32(-0.1)) + bonus
    assert bool(terminated) == reached and not truncated


def test_random_actions_never_enter_walls_or_leave_the_space(maze):
    num_envs, num_steps = 64, 300
    params = maze.default_params.replace(random_start=True, random_goal=True, sub_goal=True)

    @jax.jit
    def rollout(key):
        key_reset, key_run = jax.random.split(key)
        obs, state = jax.vmap(maze.reset, in_axes=(0, None))(
            jax.random.split(key_reset, num_envs), params
        )

        def one_step(carry, key):
            obs, state = carry
            key_action, key_step = jax.random.split(key)
            actions = jax.random.randint(key_action, (num_envs,), 0, 4)
            next_obs, state, _, terminated, truncated, info = jax.vmap(
                maze.step, in_axes=(0, 0, 0, None)
            )(jax.random.split(key_step, num_envs), state, actions, params)
            return (next_obs, state), (
                obs,
                next_obs,
                info["final_observation"],
                terminated,
                truncated,
            )

        _, trajectory = jax.lax.scan(one_step, (obs, state), jax.random.split(key_run, num_steps))
        return trajectory

    before, after, final, terminated, truncated = map(np.asarray, rollout(jax.random.key(0)))
    space = maze.observation_space()
    for obs in (before, after, final):
        assert (obs >= space.low).all() and (obs <= space.high).all()
        assert (obs == np.round(obs)).all()
        cells = obs.astype(int)
        assert not maze.wall_mask[cells[..., 1], cells[..., 0]].any()  # agents
        assert not maze.wall_mask[cells[..., 3], cells[..., 2]].any()  # goals
    # Within an episode an agent moves at most one cell per step, and its goal stays.
    assert (np.abs(final[..., :2] - before[..., :2]).sum(-1) <= 1).all()
    np.testing.assert_array_equal(final[..., 2:], before[..., 2:])
    # Terminations are exactly the steps that reach the goal; the rollout saw both endings.
    np.testing.assert_array_equal(terminated, (final[..., :2] == final[..., 2:]).all(-1))
    assert terminated.any() and truncated.any() and not (terminated & truncated).any()
    assert ((after[..., :2] != after[..., 2:]).any(-1)).all()  # never starts on the goal


# ---------------------------------------------------------------------------------------
# Rewards and episode ends


def test_goal_pays_goal_reward_terminates_and_resets(tiny, tiny_step):
    params = tiny.default_params
    for position, action in (((3, 1), DOWN), ((2, 2), RIGHT)):
        obs, state, reward, terminated, truncated, info = take(
            tiny_step, state_at(position, (3, 2), time=5), action, params
        )
        assert reward == F32(10.0) and terminated and not truncated
        np.testing.assert_array_equal(info["final_observation"], [3, 2, 3, 2])
        np.testing.assert_array_equal(obs, [0, 0, 3, 2])  # the fixed start S
        np.testing.assert_array_equal(state.position, [0, 0])
        assert state.time == 0


def test_a_goal_on_the_sub_goal_pays_both(tiny, tiny_step):
    params = tiny.default_params.replace(sub_goal=True)
    _, _, reward, terminated, _, _ = take(tiny_step, state_at((1, 2), (2, 2)), RIGHT, params)
    assert reward == F32(15.0) and terminated


def test_shortest_path_return_and_termination_on_the_last_allowed_step(maze, step):
    actions = shortest_path_actions(maze.wall_mask, maze.start_cell, maze.goal_cell)
    for max_steps in (40, len(actions)):
        params = maze.default_params.replace(max_steps_in_episode=max_steps)
        _, state = maze.reset(jax.random.key(0), params)
        rewards, ends = [], []
        for t, action in enumerate(actions):
            _, state, reward, terminated, truncated, _ = take(step, state, action, params, seed=t)
            rewards.append(float(reward))
            ends.append((bool(terminated), bool(truncated)))
        assert rewards == [F32(-0.1)] * (len(actions) - 1) + [10.0]
        assert ends == [(False, False)] * (len(actions) - 1) + [(True, False)]


def test_truncation_at_exactly_40_steps_then_reset(maze, step):
    params = maze.default_params
    assert params.max_steps_in_episode == 40
    obs, state = maze.reset(jax.random.key(0), params)
    np.testing.assert_array_equal(obs, [1, 1, 7, 7])
    for t in range(1, 41):
        # RIGHT from S reaches (3, 1) and then presses against the wall at (4, 1).
        obs, state, reward, terminated, truncated, info = take(step, state, RIGHT, params, seed=t)
        assert reward == F32(-0.1) and not terminated
        if t < 40:
            assert not truncated and state.time == t
    assert truncated
    np.testing.assert_array_equal(info["final_observation"], [3, 1, 7, 7])
    np.testing.assert_array_equal(obs, [1, 1, 7, 7])
    assert state.time == 0


def test_sub_goal_bonus_is_paid_once_per_episode(tiny, tiny_step):
    path = [DOWN, DOWN, RIGHT, RIGHT, LEFT, RIGHT, RIGHT]  # ..., onto K, off, onto K, onto G
    with_bonus = [-0.1, -0.1, -0.1, F32(-0.1) + F32(5.0), -0.1, -0.1, 10.0]
    for sub_goal, expected in ((True, with_bonus), (False, [-0.1] * 6 + [10.0])):
        params = tiny.default_params.replace(sub_goal=sub_goal)
        _, state = tiny.reset(jax.random.key(0), params)
        for episode in range(2):  # the flag is cleared by the auto-reset
            assert not state.sub_goal_visited
            rewards = []
            for t, action in enumerate(path):
                _, state, reward, terminated, _, _ = take(tiny_step, state, action, params, seed=t)
                rewards.append(reward)
                if t == 3:
                    assert state.sub_goal_visited
            assert terminated, episode
            np.testing.assert_array_equal(np.array(rewards, F32), np.array(expected, F32))


def test_an_episode_starting_on_the_sub_goal_counts_it_visited(tiny):
    params = tiny.default_params.replace(random_start=True, sub_goal=True)
    _, states = jax.jit(jax.vmap(tiny.reset, in_axes=(0, None)))(
        jax.random.split(jax.random.key(3), 200), params
    )
    on_k = (np.asarray(states.position) == tiny.sub_goal_cell).all(-1)
    assert on_k.any() and not on_k.all()
    np.testing.assert_array_equal(np.asarray(states.sub_goal_visited), on_k)


# ---------------------------------------------------------------------------------------
# Start and goal


def _draws(maze, batch_reset, **flags):
    params = maze.default_params.replace(**flags)
    obs, state = batch_reset(jax.random.split(jax.random.key(1), 4000), params)
    starts = np.asarray(state.position)
    goals = np.asarray(state.goal)
    np.testing.assert_array_equal(np.asarray(obs), np.concatenate([starts, goals], -1))
    return starts, goals


def _assert_uniform_over(cells: np.ndarray, allowed: set) -> None:
    values, counts = np.unique(cells, axis=0, return_counts=True)
    assert set(map(tuple, values.tolist())) == allowed
    expected = len(cells) / len(allowed)
    assert (np.abs(counts - expected) < 5 * np.sqrt(expected)).all(), counts


def test_fixed_mode_always_starts_at_s_with_goal_g(maze, batch_reset, step):
    starts, goals = _draws(maze, batch_reset)
    assert (starts == maze.start_cell).all() and (goals == maze.goal_cell).all()
    params = maze.default_params.replace(max_steps_in_episode=1)  # every step ends an episode
    _, state = maze.reset(jax.random.key(0), params)
    for t in range(8):
        obs, state, *_ = take(step, state, DOWN, params, seed=t)
        np.testing.assert_array_equal(obs, [1, 1, 7, 7])


@pytest.mark.parametrize(
    "flags",
    [{"random_start": True}, {"random_goal": True}, {"random_start": True, "random_goal": True}],
)
def test_random_start_and_goal_are_uniform_over_free_cells(maze, batch_reset, flags):
    starts, goals = _draws(maze, batch_reset, **flags)
    free = set(map(tuple, maze.free_cells.tolist()))
    assert ((starts != goals).any(-1)).all()
    if flags.get("random_goal"):
        _assert_uniform_over(goals, free if flags.get("random_start") else free - {maze.start_cell})
    else:
        assert (goals == maze.goal_cell).all()
    if flags.get("random_start"):
        if not flags.get("random_goal"):
            _assert_uniform_over(starts, free - {maze.goal_cell})
        else:
            assert set(map(tuple, starts.tolist())) == free
    else:
        assert (starts == maze.start_cell).all()


@pytest.mark.parametrize("flag", ["random_start", "random_goal"])
def test_consecutive_episodes_start_from_different_states(maze, step, flag):
    params = maze.default_params.replace(max_steps_in_episode=1, **{flag: True})
    obs, state = maze.reset(jax.random.key(0), params)
    starts = [tuple(np.asarray(obs).tolist())]
    key = jax.random.key(7)
    for _ in range(10):
        key, key_step = jax.random.split(key)
        obs, state, *_ = step(key_step, state, jnp.int32(UP), params)
        starts.append(tuple(np.asarray(obs).tolist()))
    assert len(set(starts)) >= 5, starts


# ---------------------------------------------------------------------------------------
# Vectorization


def test_jit_vmap_step_equals_unjitted_per_env_step(maze):
    num_envs, num_steps = 6, 6
    params = MazeParams(
        random_start=jnp.array([True, False, True, False, True, False]),
        random_goal=jnp.array([False, True, True, False, False, True]),
        sub_goal=jnp.array([True, False, True, True, False, True]),
        goal_reward=jnp.array([10.0, 1.0, 10.0, 2.0, 10.0, 3.0]),
        step_reward=jnp.array([-0.1, -0.2, -0.1, -0.3, 0.0, -0.1]),
        sub_goal_reward=jnp.full(num_envs, 5.0),
        max_steps_in_episode=jnp.array([2, 3, 4, 40, 1, 5]),
    )
    keys = jax.random.split(jax.random.key(11), (num_steps + 1, num_envs))
    actions = jax.random.randint(jax.random.key(12), (num_steps, num_envs), 0, 4)
    batched_reset = jax.jit(jax.vmap(maze.reset))
    batched_step = jax.jit(jax.vmap(maze.step))

    def env(tree, i):
        return jax.tree.map(lambda leaf: leaf[i], tree)

    _, batch_state = batched_reset(keys[0], params)
    single_states = [maze.reset(keys[0, i], env(params, i))[1] for i in range(num_envs)]
    for i in range(num_envs):
        jax.tree.map(np.testing.assert_array_equal, env(batch_state, i), single_states[i])
    for t in range(num_steps):
        batch_out = batched_step(keys[t + 1], batch_state, actions[t], params)
        batch_state = batch_out[1]
        for i in range(num_envs):
            single_out = maze.step(keys[t + 1, i], single_states[i], actions[t, i], env(params, i))
            single_states[i] = single_out[1]
            jax.tree.map(np.testing.assert_array_equal, env(batch_out, i), single_out)


# ---------------------------------------------------------------------------------------
# Rendering


def test_render_colours_each_cell(tiny):
    render = jax.jit(tiny.render)
    px = tiny.cell_px

    def cell_colours(frame):
        frame = np.asarray(frame)
        assert frame.dtype == np.uint8 and frame.shape == (3 * px, 4 * px, 3)
        blocks = frame.reshape(3, px, 4, px, 3)
        assert (blocks == blocks[:, :1, :, :1]).all()  # each cell is one colour
        return {
            (x, y): tuple(int(c) for c in blocks[y, 0, x, 0]) for y in range(3) for x in range(4)
        }

    on = tiny.default_params.replace(sub_goal=True)
    colours = cell_colours(render(state_at((1, 2), (3, 2)), on))
    wall, free = colours[(2, 0)], colours[(0, 0)]
    assert sum(wall) < 250 < sum(free) and colours[(1, 1)] == wall
    r, g, b = colours[(3, 2)]  # goal
    assert g > r + 60 and g > b + 60
    r, g, b = colours[(2, 2)]  # sub-goal
    assert r > b + 100 and g > b + 100
    r, g, b = colours[(1, 2)]  # agent
    assert b > r + 60 and b > g + 60
    assert len({wall, free, colours[(3, 2)], colours[(2, 2)], colours[(1, 2)]}) == 5
    visited = cell_colours(render(state_at((1, 2), (3, 2), visited=True), on))
    off = cell_colours(render(state_at((1, 2), (3, 2)), tiny.default_params))
    assert visited[(2, 2)] == off[(2, 2)] == free
    goal_on_k = cell_colours(render(state_at((0, 0), (2, 2)), on))
    assert goal_on_k[(2, 2)] == colours[(3, 2)] and goal_on_k[(3, 2)] == free
    moved = cell_colours(render(state_at((0, 1), (1, 0)), tiny.default_params))
    assert moved[(0, 1)] == colours[(1, 2)] and moved[(1, 0)] == colours[(3, 2)]
    assert moved[(3, 2)] == free and moved[(1, 2)] == free


def test_render_cell_px_sets_the_frame_size():
    env = Maze(TINY, cell_px=3)
    _, state = env.reset(jax.random.key(0))
    assert env.render(state).shape == (9, 12, 3)


# ---------------------------------------------------------------------------------------
# make and parameter checks


def test_make_builds_a_custom_layout_with_random_goal():
    env, params = make("Maze-v0", layout=TINY, random_goal=True, cell_px=4)
    assert isinstance(env, Maze) and (env.height, env.width, env.cell_px) == (3, 4, 4)
    assert params.random_goal is True and params.random_start is False
    obs, _ = env.reset(jax.random.key(0), params)
    assert bool(env.observation_space(params).contains(obs))
    assert tuple(np.asarray(obs[:2]).tolist()) == (0, 0)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"layout": "S#G"}, "cannot be reached from 'S'"),
        ({"layout": "S.G\n.."}, "not rectangular"),
        ({"goal_reward": float("nan")}, "goal_reward=nan must be finite"),
        ({"step_reward": float("inf")}, "step_reward=inf must be finite"),
        ({"sub_goal_reward": float("-inf")}, "sub_goal_reward=-inf must be finite"),
        ({"max_steps_in_episode": 0}, "max_steps_in_episode must be >= 1, got 0"),
        ({"max_steps_in_episode": 2.5}, r"max_steps_in_episode=2.5 must be an integer"),
        ({"random_start": 2}, "random_start=2 must be a bool"),
        ({"random_goal": np.array([0, 3])}, "random_goal=.* must be a bool"),
        ({"layout": "S..G", "sub_goal": True}, "sub_goal=True needs a 'K' cell"),
        ({"cell_px": 0}, "cell_px must be >= 1"),
        ({"maze_layout": TINY}, "unknown override"),
    ],
)
def test_make_refuses_bad_values_naming_them(overrides, message):
    with pytest.raises(ValueError, match=message):
        make("Maze-v0", **overrides)
