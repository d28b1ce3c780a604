"""Tabular Q-learning: converges to the optimal Q of value iteration on a small maze,
reproducible per seed, greedy success, validated config."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdqn
from jaxdqn.envs.maze import MazeState
from jaxdqn.tabular.analysis import greedy_success, start_goal_pairs
from jaxdqn.tabular.qlearning import QLearningConfig, TabularResult, train_tabular

# 3 x 4, 10 free cells; the longest shortest path (corner to corner) is 5 steps.
SMALL = """
    S..#
    .#..
    ...G
"""
GAMMA = 0.9
# Q-learning on a deterministic maze converges geometrically; after the run below the
# largest error over all (cell, goal, action) is ~1e-6. 1e-3 leaves room for float32.
TOLERANCE = 1e-3


def transitions(env, params):
    """``(next_cell, reward, terminated)``, each ``[F, F, 4]`` indexed (cell, goal, action),
    from the maze's own ``step_env``."""
    cells = jnp.asarray(env.free_cells)

    def one(cell, goal, action):
        state = MazeState(
            position=cells[cell],
            goal=cells[goal],
            sub_goal_visited=jnp.bool_(False),
            time=jnp.int32(0),
        )
        _, nxt, reward, terminated, _ = env.step_env(jax.random.key(0), state, action, params)
        return env.cell_index(nxt.position[0], nxt.position[1]), reward, terminated

    n = env.num_free_cells
    c, g, a = np.meshgrid(np.arange(n), np.arange(n), np.arange(4), indexing="ij")
    out = jax.vmap(one)(c.ravel(), g.ravel(), a.ravel())
    return tuple(np.asarray(x).reshape(n, n, 4) for x in out)


def value_iteration(env, params, gamma: float, sweeps: int = 500) -> np.ndarray:
    """Optimal ``Q*[cell, goal, action]`` of the maze (the goal is absorbing), in numpy."""
    next_cell, reward, terminated = transitions(env, params)
    n = env.num_free_cells
    goal_index = np.broadcast_to(np.arange(n)[None, :, None], next_cell.shape)
    q = np.zeros((n, n, 4))
    for _ in range(sweeps):
        v = q.max(axis=-1)  # [cell, goal]
        q = reward + gamma * np.where(terminated, 0.0, v[next_cell, goal_index])
    return q


def test_converges_to_value_iteration_with_random_start_and_goal():
    # A 6-step limit truncates most exploring episodes: targets must bootstrap there, or
    # every value far from the goal would be pulled toward the truncation's "0 after".
    env, params = jaxdqn.make(
        "Maze-v0", layout=SMALL, random_start=True, random_goal=True, max_steps_in_episode=6
    )
    config = QLearningConfig(episodes=4000, alpha=0.5, gamma=GAMMA, epsilon=1.0, history_every=400)
    result = train_tabular(config, (env, params), seeds=2)
    n = env.num_free_cells
    assert result.q_table.shape == (2, n, n, 4)
    assert result.q_history.shape == (2, config.num_history, n, n, 4)
    assert result.episode_returns.shape == (2, config.episodes)
    np.testing.assert_array_equal(result.q_history[:, 0], 0.0)
    np.testing.assert_array_equal(result.q_history[:, -1], result.q_table)

    optimal = value_iteration(env, params, GAMMA)
    # The goal cell is terminal: its own row is never a state and stays at 0.
    off_goal = ~np.eye(n, dtype=bool)
    error = np.abs(result.q_table - optimal[None])[:, off_goal]
    assert error.max() < TOLERANCE, error.max()
    # Most exploring episodes were truncated: their last targets had to bootstrap.
    assert (~result.episode_reached_goal).mean() > 0.3

    success = greedy_success(result, (env, params))
    assert success.shape == (2, n * (n - 1))
    assert success.all()
    history = greedy_success(result, (env, params), over_history=True)
    assert history.shape == (2, config.num_history, n * (n - 1))
    assert not history[:, 0].all()  # an all-zero table always goes "up"
    assert_solved_matches_history(result, history)


def assert_solved_matches_history(result, history):
    """The in-loop check after every episode equals ``greedy_success`` of the recorded
    tables at the episodes they were recorded, and ``episodes_to_solve`` /
    ``steps_to_solve`` read its first success."""
    every = result.config.history_every
    recorded = result.episode_solved[:, every - 1 :: every]  # after episodes every, 2*every, ...
    np.testing.assert_array_equal(recorded, history[:, 1:].all(axis=-1))
    solved = result.episode_solved
    assert solved.any(axis=1).all() and not solved.all(axis=1).any()
    episodes = result.episodes_to_solve()
    for i in range(result.num_seeds):
        first = int(np.flatnonzero(solved[i])[0])
        assert episodes[i] == first + 1
        assert result.steps_to_solve()[i] == result.episode_lengths[i, : first + 1].sum()


def test_one_seed_alone_equals_that_seed_in_a_batch_on_any_device_count(tmp_path):
    env, params = jaxdqn.make("Maze-v0", layout=SMALL, random_goal=True)
    config = QLearningConfig(
        episodes=60, alpha=0.3, epsilon_schedule="linear", epsilon=1.0, history_every=20
    )
    batch = train_tabular(config, (env, params), seeds=[4, 7, 9])
    alone = train_tabular(config, (env, params), seeds=[7])
    one_device = train_tabular(config, (env, params), seeds=[4, 7, 9], devices=jax.devices()[:1])
    for name in ("episode_returns", "episode_lengths", "episode_solved", "q_table", "q_history"):
        np.testing.assert_array_equal(getattr(alone, name)[0], getattr(batch, name)[1], name)
        np.testing.assert_array_equal(getattr(one_device, name), getattr(batch, name), name)
    assert not np.array_equal(batch.q_table[0], batch.q_table[1])
    # Random goal: 9 pairs padded to the 10 free cells, checked after every episode.
    history = greedy_success(batch, (env, params), over_history=True)
    np.testing.assert_array_equal(batch.episode_solved[:, 19::20], history[:, 1:].all(axis=-1))
    # Saved and loaded whole; a file without a field is refused by name, not half-loaded.
    loaded = TabularResult.load(alone.save(tmp_path / "alone.npz"))
    for name in TabularResult._ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(alone, name), name)
    with np.load(tmp_path / "alone.npz") as data:
        partial = {k: data[k] for k in data.files if k != "episode_solved"}
    np.savez(tmp_path / "partial.npz", **partial)
    with pytest.raises(ValueError, match="episode_solved"):
        TabularResult.load(tmp_path / "partial.npz")
    # Episodes run to the time limit or to the goal, and pay what the maze pays.
    lengths = batch.episode_lengths
    assert ((lengths >= 1) & (lengths <= 40)).all()
    reached = batch.episode_reached_goal
    assert (lengths[~reached] == 40).all()
    expected = np.where(reached, 10.0 - 0.1 * (lengths - 1), -0.1 * lengths)
    np.testing.assert_allclose(batch.episode_returns, expected, atol=1e-4)


def test_start_goal_pairs_follow_the_randomization_flags():
    base = dict(layout=SMALL)
    env, fixed = jaxdqn.make("Maze-v0", **base)
    start = env.cell_index_map[env.start_cell[1], env.start_cell[0]]
    goal = env.cell_index_map[env.goal_cell[1], env.goal_cell[0]]
    n = env.num_free_cells
    assert start_goal_pairs(env, fixed).tolist() == [[start, goal]]
    _, random_start = jaxdqn.make("Maze-v0", random_start=True, **base)
    pairs = start_goal_pairs(env, random_start)
    assert len(pairs) == n - 1 and (pairs[:, 1] == goal).all() and goal not in pairs[:, 0]
    _, random_goal = jaxdqn.make("Maze-v0", random_goal=True, **base)
    pairs = start_goal_pairs(env, random_goal)
    assert len(pairs) == n - 1 and (pairs[:, 0] == start).all() and start not in pairs[:, 1]


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"episodes": 0}, "episodes"),
        ({"episodes": 2.5}, "episodes"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.5}, "alpha"),
        ({"gamma": 1.1}, "gamma"),
        ({"epsilon": -0.1}, "epsilon"),
        ({"epsilon_final": 2.0}, "epsilon_final"),
        ({"epsilon_decay_fraction": 0.0}, "epsilon_decay_fraction"),
        ({"epsilon_schedule": "exponential"}, "epsilon_schedule"),
        ({"history_every": 0}, "history_every"),
        ({"episodes": 10, "history_every": 20}, "history_every"),
        ({"initial_q": float("nan")}, "initial_q"),
    ],
)
def test_bad_config_values_raise_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=rf"QLearningConfig\.{field}="):
        QLearningConfig(**changes)


def test_non_maze_environment_is_refused():
    with pytest.raises(ValueError, match="Maze-v0"):
        train_tabular(QLearningConfig(episodes=10), "Tank-v0", seeds=1)
