"""The host trainer: Gymnasium environments stepped on the host, learning jitted on the device.

Known optimal Q on tiny Gymnasium MDPs (one of them needs bootstrapping through truncation),
seeding independent of the batch, refused spaces, and real Gymnasium ids end to end.
"""

from __future__ import annotations

import importlib.util

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium import spaces

import jaxdqn
from compare import assert_same_run
from jaxdqn.envs.from_gymnasium import inspect_env, reset_seed

GAMMA = 0.9


class HostChain(gymnasium.Env):
    """States 0..N-1 (one-hot); action 1 moves right, 0 left; reaching N-1 pays 1 and
    terminates. Starts uniformly in 0..N-2 (from Gymnasium's own RNG). Registered with a
    time limit of 5 steps: the time is not in the state and truncation bootstraps, so
    ``Q*`` is that of the chain without a limit."""

    N = 5

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1.0, (self.N,), np.float32)
        self.action_space = spaces.Discrete(2)
        self.position = 0

    def _obs(self):
        return np.eye(self.N, dtype=np.float32)[self.position]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = int(self.np_random.integers(0, self.N - 1))
        return self._obs(), {}

    def step(self, action):
        self.position = self.position + 1 if action == 1 else max(self.position - 1, 0)
        terminated = self.position == self.N - 1
        return self._obs(), float(terminated), terminated, False, {}

    @classmethod
    def optimal_q(cls, gamma):
        value = np.array([gamma ** (cls.N - 2 - s) for s in range(cls.N - 1)])
        q = np.zeros((cls.N - 1, 2))
        q[:, 1] = value
        q[:, 0] = [gamma * value[max(s - 1, 0)] for s in range(cls.N - 1)]
        return q


class HostTreadmill(gymnasium.Env):
    """One state that never terminates; action 0 pays 1, action 1 pays 0; a ``TimeLimit`` of
    5 steps truncates. Bootstrapping through the truncation gives ``Q*(0) = 1/(1-γ) = 10``;
    treating it as termination would give at most ``(1-γ^5)/(1-γ) ≈ 4.1``. Its observation
    has the chain's shape, so both share one compilation."""

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1.0, (HostChain.N,), np.float32)
        self.action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(HostChain.N, np.float32), {}

    def step(self, action):
        return np.ones(HostChain.N, np.float32), float(action == 0), False, False, {}


class DictObservation(gymnasium.Env):
    def __init__(self):
        self.observation_space = spaces.Dict({"x": spaces.Box(0.0, 1.0, (2,))})
        self.action_space = spaces.Discrete(2)


for env_id, entry_point, limit in (
    ("jaxdqn_test/Chain-v0", HostChain, 5),
    ("jaxdqn_test/Treadmill-v0", HostTreadmill, 5),
    ("jaxdqn_test/DictObs-v0", DictObservation, 10),
):
    if env_id not in gymnasium.registry:
        gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=limit)

CHAIN = "gymnasium:jaxdqn_test/Chain-v0"
TREADMILL = "gymnasium:jaxdqn_test/Treadmill-v0"

# The config of tests/test_train.py's tiny-MDP tests.
BASE = jaxdqn.DQNConfig(
    total_timesteps=2000,
    learning_starts=200,
    train_freq=1,
    target_update_interval=50,
    learning_rate=1e-3,
    net_arch=(32,),
    exploration_fraction=0.3,
    exploration_final_eps=0.2,
    gamma=GAMMA,
    seed_group_size=2,
    buffer_size=2000,
)
# One device: every test below reuses one compilation of BASE's programs (a second device
# would compile them again; the per-group call is the same program on every device).
ONE_DEVICE = jax.devices()[:1]


@pytest.fixture(scope="module")
def chain4():
    """Four seeds in two groups (one compilation, shared by the tests below)."""
    return jaxdqn.train(BASE, CHAIN, seeds=4, progress=False, devices=ONE_DEVICE)


def test_chain_learns_optimal_q(chain4):
    q = jaxdqn.q_values(chain4, np.eye(HostChain.N, dtype=np.float32)[:-1])
    optimal = HostChain.optimal_q(GAMMA)
    assert q.shape == (4, *optimal.shape)
    assert not chain4.diverged.any()
    error = np.abs(q - optimal[None]).max(axis=(1, 2))
    assert (error < 0.03).all(), error
    assert chain4.env_id == CHAIN
    assert chain4.episode_counts.min() > 100
    np.testing.assert_array_equal(chain4.seeds, [0, 1, 2, 3])


def test_treadmill_bootstraps_through_truncation():
    result = jaxdqn.train(BASE, TREADMILL, [0, 1], progress=False, devices=ONE_DEVICE)
    q = jaxdqn.q_values(result, np.ones((1, HostChain.N), np.float32))[:, 0]
    optimal = np.array([1 / (1 - GAMMA), GAMMA / (1 - GAMMA)])
    # Within 0.5 of Q* at this budget (still converging, from below); as termination the
    # values could not exceed 4.1.
    assert (np.abs(q - optimal).max(axis=-1) < 0.5).all(), q
    assert (np.abs(q[:, 0] - q[:, 1] - 1.0) < 0.1).all(), q
    # Every episode is exactly the time limit long: truncated, not terminated.
    lengths = result.episode_lengths[result.episode_lengths >= 0]
    assert set(lengths.tolist()) == {5}


def _assert_same_seed(a: jaxdqn.TrainResult, i: int, b: jaxdqn.TrainResult, j: int) -> None:
    np.testing.assert_array_equal(
        a.episode_returns[i, : a.episode_counts[i]], b.episode_returns[j, : b.episode_counts[j]]
    )
    np.testing.assert_array_equal(
        a.episode_end_steps[i, : a.episode_counts[i]], b.episode_end_steps[j, : b.episode_counts[j]]
    )
    np.testing.assert_array_equal(a.loss[i], b.loss[j])
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params), strict=True):
        np.testing.assert_array_equal(x[i], y[j])


def test_seed_alone_equals_seed_among_four(chain4):
    # Seed 3 is row 1 of group (2, 3) in the batch, row 0 of (3, padding) alone.
    alone = jaxdqn.train(BASE, CHAIN, seeds=[3], progress=False, devices=ONE_DEVICE)
    _assert_same_seed(chain4, 3, alone, 0)
    kernels = jax.tree.leaves(chain4.params)[1]
    assert len({kernels[i].tobytes() for i in range(4)}) == 4


def test_refused_spaces_name_the_space():
    with pytest.raises(ValueError, match=r"Discrete action space, got Box"):
        jaxdqn.train(BASE, "gymnasium:Pendulum-v1", seeds=1)
    with pytest.raises(ValueError, match=r"flat Box observation space .* got Dict"):
        jaxdqn.train(BASE, "gymnasium:jaxdqn_test/DictObs-v0", seeds=1)
    with pytest.raises(ValueError, match="checkpoint"):
        jaxdqn.train(BASE, CHAIN, [0], checkpoint_dir="/tmp/nowhere")


def test_cartpole_end_to_end_with_evaluation():
    config = jaxdqn.DQNConfig(
        total_timesteps=600,
        learning_starts=100,
        net_arch=(16,),
        buffer_size=600,
        seed_group_size=2,
        eval_freq=300,
        eval_episodes=2,
    )
    steps = []
    result = jaxdqn.train(
        config, "gymnasium:CartPole-v1", seeds=2, progress=False, callback=steps.append
    )
    assert steps[-1] == 600
    assert result.env_id == "gymnasium:CartPole-v1"
    assert result.episode_returns.shape[0] == 2 and (result.episode_counts > 5).all()
    assert np.isfinite(result.loss[:, -1]).all() and np.isnan(result.loss[:, 0]).all()
    assert result.eval_episode_returns.shape == (2, 2, 2)
    np.testing.assert_array_equal(result.eval_steps, [300, 600])
    assert (result.eval_episode_returns >= 1).all()
    assert jax.tree.leaves(result.params)[0].shape[0] == 2
    returns = jaxdqn.evaluate(result, episodes=3)
    assert returns.shape == (2, 3) and (returns >= 1).all()
    np.testing.assert_array_equal(returns, jaxdqn.evaluate(result, result.env_id, episodes=3))
    assert jaxdqn.q_values(result, np.zeros((5, 4))).shape == (2, 5, 2)

    # The tuple form, with kwargs for gymnasium.make (same shapes: no new compilation).
    spec = ("gymnasium:CartPole-v1", {"sutton_barto_reward": False})
    tuple_result = jaxdqn.train(config, spec, seeds=[1], progress=False)
    assert tuple_result.env_id == 'gymnasium:CartPole-v1 {"sutton_barto_reward": false}'
    assert tuple_result.eval_episode_returns.shape == (1, 2, 2)
    assert jaxdqn.evaluate(tuple_result, episodes=1).shape == (1, 1)


@pytest.mark.skipif(
    importlib.util.find_spec("Box2D") is None, reason="Box2D is not installed (gymnasium[box2d])"
)
def test_lunar_lander_sub_envs_are_seeded_by_seed_and_copy():
    host_env = inspect_env("gymnasium:LunarLander-v3")
    assert (host_env.obs_shape, host_env.num_actions, host_env.time_limit) == ((8,), 4, 1000)
    first = host_env.vector(3)
    second = host_env.vector(2)
    try:
        seeds = [reset_seed(s, 1, 0) for s in (0, 1, 2)]
        obs_a, _ = first.reset(seed=seeds)
        obs_b, _ = second.reset(seed=seeds[1:])
    finally:
        first.close()
        second.close()
    np.testing.assert_array_equal(obs_a[1:], obs_b)
    assert not np.array_equal(obs_a[0], obs_a[1])


@pytest.mark.parametrize(
    ("args", "field"), [((-1,), "seed"), ((0, -2), "env_index"), ((1.5,), "seed")]
)
def test_gymnasium_reset_seed_names_a_bad_argument(args, field):
    with pytest.raises(ValueError, match=f"^{field} must be an int"):
        jaxdqn.gymnasium_reset_seed(*args)


#: Every Rainbow component on (prioritized replay, C51, noisy nets, dueling, double, n-step).
RAINBOW_FIELDS = {
    "prioritized_replay": True,
    "num_atoms": 11,
    "v_min": -1.0,
    "v_max": 10.0,  # the maze pays -0.1 a step and +10 at the goal
    "noisy": True,
    "exploration_initial_eps": 0.1,
    "exploration_final_eps": 0.1,
    "dueling": True,
    "double_dqn": True,
    "n_steps": 2,
}


@pytest.mark.parametrize(
    "components",
    [{}, pytest.param(RAINBOW_FIELDS, marks=pytest.mark.slow)],
    ids=["dqn", "rainbow"],
)
def test_host_trainer_equals_jax_trainer_on_a_deterministic_env(components):
    """A Maze-v0 with a fixed start and goal has no randomness of its own, so both trainers
    see the same environment: jaxdqn's pure-JAX step in ``jaxdqn.train``, and its Gymnasium
    adapter stepped on the host. Every other random number (initialisation, acting, replay)
    comes from the same keys, and a 6-step limit in a small maze gives both terminations
    (the goal) and truncations (through both trainers' final-observation paths). Same
    config, same seeds: the same run, bit for bit — the loops differ only in where the
    environment steps. With every Rainbow component on, the host trainer's per-seed sum
    trees, categorical targets and noise draws are the device trainer's too."""
    layout = "#####\n#S..#\n#.#G#\n#####"
    options = {"layout": layout, "max_steps_in_episode": 6}
    config = jaxdqn.DQNConfig(
        total_timesteps=600,
        learning_starts=100,
        train_freq=2,
        target_update_interval=150,
        exploration_fraction=0.5,
        learning_rate=1e-3,
        seed_group_size=2,
        **components,
    )
    on_device = jaxdqn.train(
        config, jaxdqn.make("Maze-v0", **options), seeds=[3, 4], progress=False
    )
    on_host = jaxdqn.train(
        config, ("gymnasium:jaxdqn/Maze-v0", options), seeds=[3, 4], progress=False
    )
    lengths = on_device.episode_lengths[on_device.episode_lengths > 0]
    assert (lengths == 6).any() and (lengths < 6).any()  # truncations and terminations
    np.testing.assert_array_equal(on_host.episode_lengths, on_device.episode_lengths)
    for i in (0, 1):
        assert_same_run(on_host, i, on_device, i)
