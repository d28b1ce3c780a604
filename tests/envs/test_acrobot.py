"""Acrobot-v1 against Gymnasium's, transition by transition, and its own contract.

Each comparison puts Gymnasium's ``AcrobotEnv`` and ours in the same state (Gymnasium's
``env.unwrapped.state`` a float64 array, ours ``AcrobotState.from_raw`` of the same values,
drawn as float32 so that both hold the very same numbers), takes the same action, and
compares the observation to 1e-5 in every component, the reward and ``terminated``.

The states are drawn over the whole state space: angles uniform in [-π, π], velocities
uniform within ±4π and ±9π. There, Gymnasium's single RK4 step over dt = 0.2 is badly
conditioned at high velocities (a rounding of 1e-7 inside the step moves the next velocity
by up to 1e-3), so float32 cannot reproduce Gymnasium's float64 result on a few percent of
the states, and Gymnasium's own code run in float32 cannot either. So:

- in float64 (JAX's x64 mode), the port matches Gymnasium on every state;
- in float32 (the default), it matches on every state with ``|dθ2| <= 3π`` (any angles, any
  ``dθ1``), on every state a random policy visits, and over the whole state space it misses
  1e-5 less often than Gymnasium's own step computed in float32.

Compilations are few: the float32 batched step is compiled once (a module-scoped fixture,
one batch shape for every comparison), the float64 ones once per dynamics, and each other
test compiles one small function. The file runs in about 20 s on two cores.
"""

from __future__ import annotations

import gymnasium
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.envs.classic_control.acrobot import AcrobotEnv
from hypothesis import given, settings

import jaxdqn
from jaxdqn.envs.acrobot import Acrobot, AcrobotParams, AcrobotState

NUM_STATES = 1024  # transitions per comparison; one compiled batch shape serves them all
TOLERANCE = 1e-5
MAX_VEL_1, MAX_VEL_2 = 4 * np.pi, 9 * np.pi


def sample_states(
    rng: np.random.Generator, n: int = NUM_STATES, max_vel_2: float = MAX_VEL_2
) -> np.ndarray:
    """``float32 [n, 4]`` raw states over the state space (``|dθ2| <= max_vel_2``), edges included."""
    raw = np.stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-MAX_VEL_1, MAX_VEL_1, n),
            rng.uniform(-max_vel_2, max_vel_2, n),
        ],
        axis=1,
    ).astype(np.float32)
    edges = np.array(
        [
            [0.0, 0.0, 0.0, 0.0],  # hanging at rest
            [np.pi, 0.0, 0.0, 0.0],  # upright: terminal
            [-np.pi, np.pi, MAX_VEL_1, max_vel_2],
            [np.pi, -np.pi, -MAX_VEL_1, -max_vel_2],
            [3.0, 0.2, 0.0, 0.0],
        ],
        np.float32,
    )
    raw[: len(edges)] = edges
    return raw


def gymnasium_steps(raw: np.ndarray, actions: np.ndarray, book_or_nips: str = "book"):
    """Gymnasium's float64 step from each state: ``(obs [n, 6], reward [n], terminated [n])``."""
    env = AcrobotEnv()
    env.book_or_nips = book_or_nips
    env.reset(seed=0)
    obs, reward, terminated = [], [], []
    for state, action in zip(raw, actions, strict=True):
        env.state = state.astype(np.float64)
        o, r, t, _, _ = env.step(int(action))
        obs.append(o)
        reward.append(r)
        terminated.append(t)
    return np.array(obs), np.array(reward, np.float32), np.array(terminated)


def gymnasium_float32_obs(raw: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Gymnasium's own ``_dsdt``, fed float32, integrated with its RK4 in float32."""
    env = AcrobotEnv()
    dt, half = np.float32(0.2), np.float32(0.1)
    out = []
    for state, action in zip(raw, actions, strict=True):
        y0 = np.append(state, np.float32(env.AVAIL_TORQUE[action])).astype(np.float32)

        def derivatives(y):
            return np.array(env._dsdt(y), np.float32)

        k1 = derivatives(y0)
        k2 = derivatives(y0 + half * k1)
        k3 = derivatives(y0 + half * k2)
        k4 = derivatives(y0 + dt * k3)
        t1, t2, w1, w2 = (y0 + dt / np.float32(6) * (k1 + 2 * k2 + 2 * k3 + k4))[:4]
        w1, w2 = np.clip(w1, -MAX_VEL_1, MAX_VEL_1), np.clip(w2, -MAX_VEL_2, MAX_VEL_2)
        out.append([np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2), w1, w2])
    return np.array(out, np.float32)


def row(tree, i: int):
    """Environment ``i`` of a batched pytree."""
    return jax.tree.map(lambda x: x[i], tree)


def batched_step_env(env: Acrobot):
    """``jit(vmap(step_env))`` over states, actions and keys, params shared."""
    return jax.jit(jax.vmap(env.step_env, in_axes=(0, 0, 0, None)))


def run_ours(step, env: Acrobot, raw: np.ndarray, actions: np.ndarray):
    keys = jax.random.split(jax.random.key(0), len(raw))
    obs, state, reward, terminated, _ = step(
        keys, AcrobotState.from_raw(raw), jnp.asarray(actions), env.default_params
    )
    return np.asarray(obs), state, np.asarray(reward), np.asarray(terminated)


@pytest.fixture(scope="module")
def env() -> Acrobot:
    return Acrobot()


@pytest.fixture(scope="module")
def step_float32(env):
    return batched_step_env(env)


@pytest.fixture(scope="module")
def uniform_transitions():
    """States over the whole state space, actions, and Gymnasium's float64 and float32 steps."""
    rng = np.random.default_rng(20261213)
    raw = sample_states(rng)
    actions = rng.integers(0, 3, len(raw))
    reference = gymnasium_steps(raw, actions)
    return raw, actions, reference, gymnasium_float32_obs(raw, actions)


def assert_obs_close(got: np.ndarray, expected: np.ndarray, what: str) -> None:
    error = np.abs(got - expected)
    worst = np.unravel_index(np.argmax(error), error.shape)
    assert error.max() <= TOLERANCE, (
        f"{what}: observation component {worst[1]} of transition {worst[0]} is off by "
        f"{error.max():.3g}: {got[worst[0]]} vs Gymnasium {expected[worst[0]]}"
    )


def test_matches_gymnasium_in_float64_on_the_whole_state_space(env, uniform_transitions):
    raw, actions, (obs, reward, terminated), _ = uniform_transitions
    with jax.enable_x64(True):
        ours_obs, state, ours_reward, ours_terminated = run_ours(
            batched_step_env(env), env, raw.astype(np.float64), actions
        )
        assert state.velocity_1.dtype == jnp.float64
        assert env.reset(jax.random.key(0))[1].velocity_1.dtype == jnp.float64
    assert ours_obs.dtype == np.float32
    assert_obs_close(ours_obs, obs, "float64")
    np.testing.assert_array_equal(ours_reward, reward)
    np.testing.assert_array_equal(ours_terminated, terminated)
    assert terminated.any() and not terminated.all()


def test_matches_gymnasium_nips_dynamics_in_float64():
    rng = np.random.default_rng(3)
    raw = sample_states(rng, 256)
    actions = rng.integers(0, 3, len(raw))
    obs, reward, terminated = gymnasium_steps(raw, actions, book_or_nips="nips")
    env = Acrobot(book_or_nips="nips")
    with jax.enable_x64(True):
        ours_obs, _, ours_reward, ours_terminated = run_ours(
            batched_step_env(env), env, raw.astype(np.float64), actions
        )
    assert_obs_close(ours_obs, obs, "nips, float64")
    np.testing.assert_array_equal(ours_reward, reward)
    np.testing.assert_array_equal(ours_terminated, terminated)


def test_matches_gymnasium_in_float32_below_a_third_of_the_velocity_bound(env, step_float32):
    rng = np.random.default_rng(11)
    raw = sample_states(rng, max_vel_2=MAX_VEL_2 / 3)
    actions = rng.integers(0, 3, len(raw))
    obs, reward, terminated = gymnasium_steps(raw, actions)
    ours_obs, state, ours_reward, ours_terminated = run_ours(step_float32, env, raw, actions)
    assert state.velocity_1.dtype == jnp.float32
    assert_obs_close(ours_obs, obs, "float32, |dθ2| <= 3π")
    np.testing.assert_array_equal(ours_reward, reward)
    np.testing.assert_array_equal(ours_terminated, terminated)


def test_float32_misses_less_often_than_gymnasiums_own_step_in_float32(
    env, step_float32, uniform_transitions
):
    raw, actions, (obs, reward, terminated), gym_float32 = uniform_transitions
    ours_obs, _, ours_reward, ours_terminated = run_ours(step_float32, env, raw, actions)
    ours_misses = np.abs(ours_obs - obs).max(axis=1) > TOLERANCE
    gym_float32_misses = np.abs(gym_float32 - obs).max(axis=1) > TOLERANCE
    assert ours_misses.mean() <= gym_float32_misses.mean() < 0.1
    # Every miss is at a high velocity, where the RK4 step amplifies rounding.
    assert np.all(np.abs(raw[ours_misses, 3]) > MAX_VEL_2 / 3)
    np.testing.assert_array_equal(ours_reward[~ours_misses], reward[~ours_misses])
    np.testing.assert_array_equal(ours_terminated[~ours_misses], terminated[~ours_misses])


def test_matches_gymnasium_in_float32_on_states_a_random_policy_visits(env, step_float32):
    gym_env = gymnasium.make("Acrobot-v1")
    gym_env.reset(seed=5)
    gym_env.action_space.seed(5)
    visited, actions = [], []
    while len(visited) < NUM_STATES:
        action = gym_env.action_space.sample()
        visited.append(np.asarray(gym_env.unwrapped.state, np.float32))
        actions.append(action)
        _, _, terminated, truncated, _ = gym_env.step(action)
        if terminated or truncated:
            gym_env.reset()
    raw, actions = np.array(visited), np.array(actions)
    obs, reward, terminated = gymnasium_steps(raw, actions)
    ours_obs, _, ours_reward, ours_terminated = run_ours(step_float32, env, raw, actions)
    assert_obs_close(ours_obs, obs, "float32, visited states")
    np.testing.assert_array_equal(ours_reward, reward)
    np.testing.assert_array_equal(ours_terminated, terminated)


def test_constants_and_spaces_are_gymnasiums(env):
    gym_env = gymnasium.make("Acrobot-v1")
    params = env.default_params
    space = env.observation_space(params)
    np.testing.assert_array_equal(space.low, gym_env.observation_space.low)
    np.testing.assert_array_equal(space.high, gym_env.observation_space.high)
    assert space.dtype == gym_env.observation_space.dtype == np.float32
    assert env.num_actions == gym_env.action_space.n == 3
    assert params.max_steps_in_episode == gym_env.spec.max_episode_steps == 500
    g = AcrobotEnv
    np.testing.assert_array_equal(params.available_torque, g.AVAIL_TORQUE)
    assert (params.dt, params.link_moi, params.max_vel_1, params.max_vel_2) == (
        g.dt,
        g.LINK_MOI,
        g.MAX_VEL_1,
        g.MAX_VEL_2,
    )
    assert (params.link_mass_1, params.link_mass_2, params.link_length_1) == (
        g.LINK_MASS_1,
        g.LINK_MASS_2,
        g.LINK_LENGTH_1,
    )
    assert (params.link_com_pos_1, params.link_com_pos_2) == (g.LINK_COM_POS_1, g.LINK_COM_POS_2)
    assert params.torque_noise_max == g.torque_noise_max == 0.0


@pytest.fixture(scope="module")
def step_one(env):
    return jax.jit(env.step)


def float32_range(bound: float) -> st.SearchStrategy[float]:
    bound = float(np.float32(bound))  # the float32 nearest the bound, as the env stores it
    return st.floats(-bound, bound, width=32)


@settings(max_examples=150, deadline=None)
@given(
    theta1=float32_range(np.pi),
    theta2=float32_range(np.pi),
    dtheta1=float32_range(MAX_VEL_1),
    dtheta2=float32_range(MAX_VEL_2),
    action=st.integers(0, 2),
    time=st.integers(0, 499),
)
def test_observations_stay_inside_the_observation_space(
    env, step_one, theta1, theta2, dtheta1, dtheta2, action, time
):
    state = AcrobotState.from_raw(np.array([theta1, theta2, dtheta1, dtheta2], np.float32), time)
    obs, next_state, reward, terminated, truncated, info = step_one(
        jax.random.key(time), state, jnp.int32(action), env.default_params
    )
    space = env.observation_space()
    for x in (obs, info["final_observation"]):
        assert x.dtype == jnp.float32 and x.shape == (6,)
        assert bool(space.contains(x)), np.asarray(x)
    assert float(reward) == (0.0 if terminated else -1.0)
    assert bool(truncated) == (time == 499 and not bool(terminated))
    raw = np.asarray(next_state.raw())
    assert np.all(np.abs(raw[:2]) <= np.float32(np.pi))
    assert abs(raw[2]) <= np.float32(MAX_VEL_1) and abs(raw[3]) <= np.float32(MAX_VEL_2)


def test_episode_is_truncated_after_500_steps(env):
    params = env.default_params

    @jax.jit
    def rollout(key):
        _, state = env.reset(key, params)

        def body(state, key):
            # No torque: from a reset the links only sway and never reach the height.
            _, state, reward, terminated, truncated, _ = env.step(key, state, 1, params)
            return state, (state.time, reward, terminated, truncated)

        return jax.lax.scan(body, state, jax.random.split(key, 1001))[1]

    time, reward, terminated, truncated = map(np.asarray, rollout(jax.random.key(1)))
    assert not terminated.any()
    np.testing.assert_array_equal(np.flatnonzero(truncated), [499, 999])
    assert np.all(reward == -1.0)
    # The step after the 500th starts a new episode: its counter restarts.
    assert time[498] == 499 and time[499] == 0 and time[500] == 1


def test_reset_draws_every_variable_uniformly_in_the_reset_range(env):
    keys = jax.random.split(jax.random.key(2), 20_000)
    obs, state = jax.jit(jax.vmap(env.reset))(keys)
    raw = np.asarray(state.raw())
    assert raw.dtype == np.float32 and raw.shape == (20_000, 4)
    assert np.all(raw >= -0.1) and np.all(raw <= 0.1)
    assert np.all(raw.min(axis=0) < -0.099) and np.all(raw.max(axis=0) > 0.099)
    np.testing.assert_allclose(raw.mean(axis=0), 0.0, atol=0.003)
    np.testing.assert_allclose(raw.std(axis=0), 0.2 / np.sqrt(12), rtol=0.03)
    assert np.all(np.asarray(state.time) == 0)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(jax.vmap(env.get_obs)(state)))


def test_jit_vmap_step_equals_unjitted_single_steps(env, uniform_transitions):
    """A batch crossing terminations and time limits; float leaves to a few ulp.

    Not bitwise: XLA contracts multiply-adds into FMAs when it fuses the jitted step, and
    runs them as separate roundings op by op. Integer and boolean leaves are bitwise.
    """
    n = 8
    raw, actions = uniform_transitions[0][:n].copy(), uniform_transitions[1][:n]
    raw[:, 2:] *= 0.3  # velocities a policy reaches, where one rounding stays one rounding
    raw[5:8] = [[np.pi, 0.0, 0.0, 0.0], [3.0, 0.2, 0.0, 0.0], [-3.1, 0.0, 1.0, 0.0]]  # terminal
    time = np.where(np.arange(n) % 3 == 0, 499, np.arange(n))  # env 6 terminates at the limit
    state = AcrobotState.from_raw(raw, time)
    keys = jax.random.split(jax.random.key(4), n)
    params = env.default_params
    batched = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(
        keys, state, jnp.asarray(actions), params
    )
    terminated, truncated = np.asarray(batched[3]), np.asarray(batched[4])
    assert terminated[5:].all() and not terminated.all()
    np.testing.assert_array_equal(truncated, (time == 499) & ~terminated)
    assert truncated.any()
    for i in range(n):
        single = env.step(keys[i], row(state, i), actions[i], params)
        for path_and_leaf, expected in zip(
            jax.tree_util.tree_leaves_with_path(row(batched, i)),
            jax.tree.leaves(single),
            strict=True,
        ):
            path, got = path_and_leaf
            got, expected = np.asarray(got), np.asarray(expected)
            where = f"env {i}, leaf {jax.tree_util.keystr(path)}"
            assert got.dtype == expected.dtype and got.shape == expected.shape, where
            if np.issubdtype(got.dtype, np.floating):
                np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6, err_msg=where)
            else:
                np.testing.assert_array_equal(got, expected, err_msg=where)


def test_params_vary_across_a_vmapped_sweep(env):
    """Mass and torque noise as batched leaves: noise 0 ignores the key, noise > 0 uses it."""
    sweep = jax.tree.map(
        lambda x: jnp.broadcast_to(jnp.asarray(x), (3, *np.shape(x))), env.default_params
    )
    params = sweep.replace(
        link_mass_2=jnp.array([1.0, 1.0, 2.0]), torque_noise_max=jnp.array([0.0, 0.5, 0.0])
    )
    state = AcrobotState.from_raw(np.array([0.5, -0.3, 1.0, -2.0], np.float32))

    @jax.jit
    def next_raw(key):
        step = jax.vmap(env.step_env, in_axes=(None, None, None, 0))
        return step(key, state, 2, params)[1].raw()

    first, second = np.asarray(next_raw(jax.random.key(0))), np.asarray(next_raw(jax.random.key(1)))
    np.testing.assert_array_equal(first[0], second[0])  # no noise: the key does not matter
    assert not np.array_equal(first[1], second[1])  # noise: it does
    assert not np.allclose(first[2], first[0])  # a heavier second link moves differently
    single = env.step_env(jax.random.key(0), state, 2, env.default_params)[1].raw()
    np.testing.assert_allclose(first[0], np.asarray(single), rtol=1e-6, atol=1e-6)


def test_render_draws_the_links_where_the_state_puts_them(env):
    render = jax.jit(env.render)
    hanging = render(AcrobotState.from_raw(np.zeros(4, np.float32)))
    upright = render(AcrobotState.from_raw(np.array([np.pi, 0.0, 0.0, 0.0], np.float32)))
    for frame in (hanging, upright):
        assert frame.shape == (128, 128, 3) and frame.dtype == jnp.uint8
    link = np.all(np.asarray(hanging) == [0, 204, 204], axis=-1)
    rows = np.flatnonzero(link.any(axis=1))
    assert rows.min() >= 64 - 4 and rows.max() > 100  # below the pivot, both links long
    up_rows = np.flatnonzero(np.all(np.asarray(upright) == [0, 204, 204], axis=-1).any(axis=1))
    assert up_rows.max() <= 64 + 4 and up_rows.min() < 28  # above it, past the target line
    assert np.all(np.asarray(hanging)[0, 0] == 255)  # white background
    assert (np.asarray(hanging) == 0).all(axis=-1).any()  # the black target line


def test_make_builds_it_and_refuses_bad_values():
    env, params = jaxdqn.make("Acrobot-v1")
    assert isinstance(env, Acrobot) and isinstance(params, AcrobotParams)
    assert env.name == "Acrobot-v1"
    env, params = jaxdqn.make("Acrobot-v1", book_or_nips="nips", dt=0.1)
    assert env.book_or_nips == "nips" and params.dt == 0.1
    with pytest.raises(ValueError, match="link_mass_1"):
        jaxdqn.make("Acrobot-v1", link_mass_1=0.0)
    with pytest.raises(ValueError, match="available_torque"):
        jaxdqn.make("Acrobot-v1", available_torque=np.array([-1.0, 1.0]))
    with pytest.raises(ValueError, match="torque_noise_max"):
        jaxdqn.make("Acrobot-v1", torque_noise_max=-0.1)
    with pytest.raises(ValueError, match="book_or_nips"):
        jaxdqn.make("Acrobot-v1", book_or_nips="paper")


def test_raw_state_round_trips_in_gymnasiums_layout():
    raw = np.array([[0.1, -0.2, 0.3, -0.4], [1.0, 2.0, 3.0, 4.0]], np.float32)
    state = AcrobotState.from_raw(raw, time=7)
    np.testing.assert_array_equal(np.asarray(state.raw()), raw)
    assert state.joint_angle2.shape == (2,) and np.all(np.asarray(state.time) == 7)
    with pytest.raises(ValueError, match="4 values"):
        AcrobotState.from_raw(np.zeros(3))
