"""CartPole-v1 and MountainCar-v0 against Gymnasium's, transition by transition, and their
contract.

Each comparison puts Gymnasium's environment (``CartPoleEnv``, ``MountainCarEnv``) and ours in
the same state (Gymnasium's ``env.unwrapped.state`` a float64 array, ours
``<State>.from_raw`` of the same values, drawn as float32 so that both hold the very same
numbers), takes the same action, and compares the next state, the observation, the reward
and ``terminated``. The states are drawn uniformly over the observation space (CartPole's
cart velocities within ±5 m/s and pole velocities within ±5 rad/s, beyond what an episode
reaches; terminal states included) with edge cases added, and taken from the episodes of a
random and a heuristic policy. So:

- in float64 (JAX's x64 mode) the next state is Gymnasium's to ``FLOAT64_TOLERANCE`` (1e-12;
  measured: CartPole to 9e-16, the last bit of the terms it sums, because under ``vmap`` XLA
  turns the division by an unbatched mass into a multiplication by its reciprocal and
  contracts multiply-adds into FMAs; MountainCar bitwise), and the observation, reward and
  ``terminated`` are equal;
- in float32 (the default) every variable is within ``float32_tolerance`` of Gymnasium's
  float64 result, ``4·ε₃₂·(1 + |value|)``: a float32 result is at best Gymnasium's rounded,
  ``ε₃₂/2·|value|`` off, and the few float32 operations of one step add a few more such
  roundings, relative to the inputs' magnitudes where a sum cancels (the ``1 +``); the largest
  error measured is 0.75 of that unit (CartPole's θ̇), so 4 leaves a margin of 5. Reward and
  ``terminated`` are Gymnasium's except where its next state lies within that tolerance of a
  threshold, where float32 cannot decide as float64 does (none in these samples).

Compilations are few: one batched step per environment and precision (module-scoped
fixtures, one batch shape for every comparison), one rollout per environment, and a small
function per remaining test. The file runs in about 15 s on two cores.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv

import jaxdqn
from jaxdqn.envs.cartpole import CartPole, CartPoleParams, CartPoleState
from jaxdqn.envs.mountain_car import MountainCar, MountainCarParams, MountainCarState
from jaxdqn.envs.to_gymnasium import GymnasiumEnv

NUM_STATES = 4096  # transitions per comparison; one compiled batch shape serves them all
FLOAT64_TOLERANCE = 1e-12
FLOAT32_UNITS = 4  # the float32 tolerance in units of ε₃₂·(1 + |value|)
EPS32 = float(np.finfo(np.float32).eps)
THETA_LIMIT = 12 * 2 * np.pi / 360  # Gymnasium's theta_threshold_radians


def float32_tolerance(reference: np.ndarray) -> np.ndarray:
    """How far a float32 step may be from Gymnasium's float64 ``reference``, per variable."""
    return FLOAT32_UNITS * EPS32 * (1.0 + np.abs(reference))


# ----------------------------------------------------------------- the two ports


def cartpole_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """``float32 [n, 4]`` states over the observation space, edges first."""
    raw = np.stack(
        [
            rng.uniform(-4.8, 4.8, n),
            rng.uniform(-5.0, 5.0, n),
            rng.uniform(-2 * THETA_LIMIT, 2 * THETA_LIMIT, n),
            rng.uniform(-5.0, 5.0, n),
        ],
        axis=1,
    ).astype(np.float32)
    edges = [
        [0.0, 0.0, 0.0, 0.0],  # balanced at rest
        [2.4, 1.0, 0.0, 0.0],  # at the edge of the track, leaving it
        [0.0, 0.0, 0.2, 1.0],  # the pole about to pass 12°
        [3.0, 0.0, 0.3, 0.0],  # already terminal: Gymnasium's first step from it pays 1
        [-2.39, -1.0, -0.2, -2.0],
    ]
    raw[: len(edges)] = edges
    return raw


def mountain_car_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """``float32 [n, 2]`` states over the observation space, edges first."""
    raw = np.stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n)], axis=1)
    raw = raw.astype(np.float32)
    raw[:64, 0] = -1.2  # at the left wall ...
    raw[:64, 1] = -np.abs(raw[:64, 1])  # ... moving into it: it stops there
    raw[64:128, 0] = rng.uniform(-1.2, -1.1, 64)  # near the wall
    edges = [[0.5, 0.0], [0.499, 0.001], [0.6, 0.07], [-0.5, 0.0], [-1.2, 0.0]]
    raw[128 : 128 + len(edges)] = edges
    return raw


def cartpole_near_edge(next_raw: np.ndarray) -> np.ndarray:
    """Gymnasium's next states whose termination float32 cannot decide."""
    tolerance = float32_tolerance(next_raw)
    return (np.abs(np.abs(next_raw[:, 0]) - 2.4) <= tolerance[:, 0]) | (
        np.abs(np.abs(next_raw[:, 2]) - THETA_LIMIT) <= tolerance[:, 2]
    )


def mountain_car_near_edge(next_raw: np.ndarray) -> np.ndarray:
    """Next states at the goal or the wall, where float32 may decide otherwise."""
    tolerance = float32_tolerance(next_raw)
    position, velocity = next_raw[:, 0], next_raw[:, 1]
    return (
        (np.abs(position - 0.5) <= tolerance[:, 0]) & (velocity >= 0)
        | (np.abs(velocity) <= tolerance[:, 1]) & (position >= 0.5)
        | (np.abs(position + 1.2) <= tolerance[:, 0]) & (position > -1.2)
    )


def cartpole_lean(obs: Any) -> Any:
    """Push the way the pole falls: balances for 500 steps from every reset."""
    return (3.0 * obs[..., 2] + obs[..., 3] > 0).astype(np.int32)


def mountain_car_pump(obs: Any) -> Any:
    """Push the way the car moves: reaches the goal in well under 200 steps."""
    return ((obs[..., 1] > 0) * 2).astype(np.int32)


class Port(NamedTuple):
    env: Any
    state_class: type
    gymnasium_class: type
    sample: Callable[[np.random.Generator, int], np.ndarray]
    near_edge: Callable[[np.ndarray], np.ndarray]
    policy: Callable[[Any], Any]  # truncates CartPole's episodes, terminates MountainCar's
    idle_action: int  # CartPole: always right (falls); MountainCar: no push (truncated)
    terminating: tuple[list[float], int]  # a state and an action that end the episode
    reset_drawn: int  # how many leading variables the reset draws (the others start at 0)


PORTS = {
    "CartPole-v1": Port(
        env=CartPole(),
        state_class=CartPoleState,
        gymnasium_class=CartPoleEnv,
        sample=cartpole_states,
        near_edge=cartpole_near_edge,
        policy=cartpole_lean,
        idle_action=1,
        terminating=([0.0, 0.0, 0.2, 1.0], 0),
        reset_drawn=4,
    ),
    "MountainCar-v0": Port(
        env=MountainCar(),
        state_class=MountainCarState,
        gymnasium_class=MountainCarEnv,
        sample=mountain_car_states,
        near_edge=mountain_car_near_edge,
        policy=mountain_car_pump,
        idle_action=1,
        terminating=([0.49, 0.05], 2),
        reset_drawn=1,
    ),
}


@pytest.fixture(scope="module", params=list(PORTS))
def port(request) -> Port:
    return PORTS[request.param]


def gymnasium_steps(gym_env: gymnasium.Env, raw: np.ndarray, actions: np.ndarray):
    """Gymnasium's float64 step from each state: ``(next_raw [n, d] float64, obs [n, d],
    reward [n], terminated [n])``."""
    gym_env.reset(seed=0)
    next_raw, obs, reward, terminated = [], [], [], []
    for state, action in zip(raw, actions, strict=True):
        gym_env.state = state.astype(np.float64)
        gym_env.steps_beyond_terminated = None  # CartPole: a first step from this state
        o, r, t, _, _ = gym_env.step(int(action))
        next_raw.append(np.asarray(gym_env.state, np.float64))
        obs.append(o)
        reward.append(r)
        terminated.append(t)
    return np.array(next_raw), np.array(obs), np.array(reward, np.float32), np.array(terminated)


def row(tree, i: int):
    """Environment ``i`` of a batched pytree."""
    return jax.tree.map(lambda x: x[i], tree)


def batched_step_env(env):
    """``jit(vmap(step_env))`` over keys, states and actions, params shared."""
    return jax.jit(jax.vmap(env.step_env, in_axes=(0, 0, 0, None)))


def run_ours(step, port: Port, raw: np.ndarray, actions: np.ndarray, params: Any = None):
    keys = jax.random.split(jax.random.key(0), len(raw))
    params = port.env.default_params if params is None else params
    obs, state, reward, terminated, _ = step(
        keys, port.state_class.from_raw(raw), jnp.asarray(actions, jnp.int32), params
    )
    return np.asarray(state.raw()), np.asarray(obs), np.asarray(reward), np.asarray(terminated)


def visited_states(port: Port, n: int = NUM_STATES) -> tuple[np.ndarray, np.ndarray]:
    """States Gymnasium's own episodes visit, half under a random policy and half under the
    heuristic one, and the actions taken from them."""
    gym_env = gymnasium.make(port.env.id)
    gym_env.action_space.seed(5)
    visited, actions = [], []
    obs, _ = gym_env.reset(seed=5)
    while len(visited) < n:
        random = len(visited) < n // 2
        action = gym_env.action_space.sample() if random else int(port.policy(obs))
        visited.append(np.asarray(gym_env.unwrapped.state, np.float32))
        actions.append(action)
        obs, _, terminated, truncated, _ = gym_env.step(action)
        if terminated or truncated:
            obs, _ = gym_env.reset()
    return np.array(visited), np.array(actions)


@pytest.fixture(scope="module")
def uniform_transitions(port):
    """Uniform states, actions, and Gymnasium's float64 steps from them."""
    rng = np.random.default_rng(20261219)
    raw = port.sample(rng, NUM_STATES)
    actions = rng.integers(0, port.env.num_actions, NUM_STATES)
    return raw, actions, gymnasium_steps(port.gymnasium_class(), raw, actions)


@pytest.fixture(scope="module")
def step_float32(port):
    return batched_step_env(port.env)


def assert_float32_step_matches(port: Port, ours, reference, what: str) -> None:
    next_raw, obs, reward, terminated = ours
    ref_raw, ref_obs, ref_reward, ref_terminated = reference
    assert next_raw.dtype == np.float32 and obs.dtype == np.float32
    error = np.abs(next_raw - ref_raw) / float32_tolerance(ref_raw)
    worst = np.unravel_index(np.argmax(error), error.shape)
    assert error.max() <= 1.0, (
        f"{port.env.id}, {what}: variable {worst[1]} of transition {worst[0]} is off by "
        f"{error.max():.3g} tolerances: {next_raw[worst[0]]} vs Gymnasium {ref_raw[worst[0]]}"
    )
    np.testing.assert_array_equal(obs, next_raw)  # the observation is the state
    assert np.all(np.abs(obs - ref_obs) <= float32_tolerance(ref_raw))
    decidable = ~port.near_edge(ref_raw)
    assert decidable.mean() > 0.99
    np.testing.assert_array_equal(reward[decidable], ref_reward[decidable])
    np.testing.assert_array_equal(terminated[decidable], ref_terminated[decidable])


# ----------------------------------------------------------------- against Gymnasium


def test_matches_gymnasium_in_float64(port, uniform_transitions):
    raw, actions, (ref_raw, ref_obs, ref_reward, ref_terminated) = uniform_transitions
    with jax.enable_x64(True):
        next_raw, obs, reward, terminated = run_ours(
            batched_step_env(port.env), port, raw.astype(np.float64), actions
        )
        assert next_raw.dtype == np.float64
        assert port.env.reset(jax.random.key(0))[1].raw().dtype == jnp.float64
    assert obs.dtype == np.float32
    np.testing.assert_allclose(next_raw, ref_raw, rtol=0, atol=FLOAT64_TOLERANCE)
    np.testing.assert_array_equal(obs, ref_obs)
    np.testing.assert_array_equal(reward, ref_reward)
    np.testing.assert_array_equal(terminated, ref_terminated)
    assert terminated.any() and not terminated.all()


def test_matches_gymnasium_in_float32_on_the_observation_space(
    port, step_float32, uniform_transitions
):
    raw, actions, reference = uniform_transitions
    ours = run_ours(step_float32, port, raw, actions)
    assert_float32_step_matches(port, ours, reference, "uniform states")
    assert reference[3].any()  # terminations are compared too


def test_matches_gymnasium_in_float32_on_states_episodes_visit(port, step_float32):
    raw, actions = visited_states(port)
    reference = gymnasium_steps(port.gymnasium_class(), raw, actions)
    ours = run_ours(step_float32, port, raw, actions)
    assert_float32_step_matches(port, ours, reference, "visited states")
    assert reference[3].any()


def test_mountain_car_stops_at_the_left_wall_as_gymnasium():
    port = PORTS["MountainCar-v0"]
    raw = np.array([[-1.2, -0.05], [-1.19, -0.03], [-1.195, -0.01], [-1.18, -0.01]], np.float32)
    actions = np.array([0, 1, 0, 2])
    ref_raw = gymnasium_steps(MountainCarEnv(), raw, actions)[0]
    next_raw = run_ours(batched_step_env(port.env), port, raw, actions)[0]
    # The first three reach the wall and stop there, with a velocity of +0.0 (not -0.0).
    np.testing.assert_array_equal(next_raw[:3, 0], np.float32(-1.2))
    assert np.all(next_raw[:3, 1] == 0) and not np.signbit(next_raw[:3, 1]).any()
    assert np.all(ref_raw[:3, 1] == 0)
    assert next_raw[3, 1] < 0 and next_raw[3, 0] > -1.2  # the last one has not reached it
    np.testing.assert_allclose(next_raw, ref_raw, rtol=0, atol=1e-6)


def test_cartpole_options_match_gymnasiums_in_float64():
    """The semi-implicit integrator, ``sutton_barto_reward`` and a heavier pole."""
    rng = np.random.default_rng(7)
    raw, actions = cartpole_states(rng, 512), rng.integers(0, 2, 512)
    gym_env = CartPoleEnv(sutton_barto_reward=True)
    gym_env.kinematics_integrator = "semi-implicit euler"  # anything but "euler"
    gym_env.masspole = 0.3
    gym_env.total_mass = gym_env.masspole + gym_env.masscart  # Gymnasium derives these once
    gym_env.polemass_length = gym_env.masspole * gym_env.length
    ref_raw, _, ref_reward, ref_terminated = gymnasium_steps(gym_env, raw, actions)
    port = PORTS["CartPole-v1"]._replace(env=CartPole(kinematics_integrator="semi-implicit"))
    params = CartPoleParams(sutton_barto_reward=True, masspole=0.3)
    with jax.enable_x64(True):
        next_raw, _, reward, terminated = run_ours(
            batched_step_env(port.env), port, raw.astype(np.float64), actions, params
        )
    np.testing.assert_allclose(next_raw, ref_raw, rtol=0, atol=FLOAT64_TOLERANCE)
    np.testing.assert_array_equal(reward, ref_reward)
    np.testing.assert_array_equal(terminated, ref_terminated)
    assert set(np.unique(reward)) == {-1.0, 0.0}


def test_constants_spaces_and_time_limits_are_gymnasiums(port):
    gym_env = gymnasium.make(port.env.id)
    params = port.env.default_params
    space = port.env.observation_space(params)
    np.testing.assert_array_equal(space.low, gym_env.observation_space.low)
    np.testing.assert_array_equal(space.high, gym_env.observation_space.high)
    assert space.dtype == gym_env.observation_space.dtype == np.float32
    assert space.shape == gym_env.observation_space.shape
    assert port.env.num_actions == gym_env.action_space.n
    assert params.max_steps_in_episode == gym_env.spec.max_episode_steps
    g = gym_env.unwrapped
    names = [n for n in type(params).__dataclass_fields__ if hasattr(g, n)]
    expected = {
        CartPoleParams: [
            "gravity",
            "masscart",
            "masspole",
            "length",
            "force_mag",
            "tau",
            "theta_threshold_radians",
            "x_threshold",
        ],
        MountainCarParams: [
            "min_position",
            "max_position",
            "max_speed",
            "goal_position",
            "goal_velocity",
            "force",
            "gravity",
        ],
    }[type(params)]
    assert names == expected
    for name in names:
        assert getattr(params, name) == getattr(g, name), name
    if isinstance(params, CartPoleParams):
        assert g.kinematics_integrator == port.env.kinematics_integrator == "euler"
        assert params.sutton_barto_reward is g._sutton_barto_reward is False
        assert (g.total_mass, g.polemass_length) == (
            params.masspole + params.masscart,
            params.masspole * params.length,
        )
    assert port.env.render_fps == g.metadata["render_fps"]


def test_reset_draws_gymnasiums_ranges(port):
    keys = jax.random.split(jax.random.key(2), 20_000)
    obs, state = jax.jit(jax.vmap(port.env.reset))(keys)
    raw = np.asarray(state.raw())
    assert raw.dtype == np.float32 and np.all(np.asarray(state.time) == 0)
    np.testing.assert_array_equal(np.asarray(obs), raw)
    gym_env = gymnasium.make(port.env.id)
    gym_starts = np.array([gym_env.reset(seed=s)[0] for s in range(2000)])
    params = port.env.default_params
    low, high = params.reset_low, params.reset_high
    width, drawn = high - low, port.reset_drawn
    # Gymnasium's starts fill the same range: it is neither wider nor narrower than ours.
    for starts in (raw[:, :drawn], gym_starts[:, :drawn]):
        assert np.all(starts >= low) and np.all(starts <= high)
        assert np.all(starts.min(axis=0) < low + 0.01 * width)
        assert np.all(starts.max(axis=0) > high - 0.01 * width)
    np.testing.assert_allclose(raw[:, :drawn].mean(axis=0), (low + high) / 2, atol=0.03 * width)
    np.testing.assert_allclose(raw[:, :drawn].std(axis=0), width / np.sqrt(12), rtol=0.03)
    # The others (MountainCar's velocity) start at rest, as Gymnasium's.
    assert np.all(raw[:, drawn:] == 0) and np.all(gym_starts[:, drawn:] == 0)


def test_episodes_end_by_termination_or_by_the_time_limit(port):
    """A heuristic policy and a constant action, through ``step``'s time limit and reset:
    CartPole balances to the limit or falls, MountainCar reaches the goal or idles to it."""
    env, params = port.env, port.env.default_params
    limit = params.max_steps_in_episode

    @jax.jit
    def rollout(key, use_policy):
        _, state = env.reset(key, params)

        def body(state, key):
            obs = env.get_obs(state)
            action = jnp.where(use_policy, port.policy(obs), port.idle_action)
            _, state, reward, terminated, truncated, _ = env.step(key, state, action, params)
            return state, (state.time, reward, terminated, truncated)

        return jax.lax.scan(body, state, jax.random.split(key, 2 * limit + 1))[1]

    reward_per_step = {CartPole: 1.0, MountainCar: -1.0}[type(env)]
    for use_policy in (True, False):
        time, reward, terminated, truncated = map(
            np.asarray, rollout(jax.random.key(1), use_policy)
        )
        assert np.all(reward == reward_per_step)
        assert not np.any(terminated & truncated)
        balancing = isinstance(env, CartPole) == use_policy
        if balancing:  # CartPole balanced, MountainCar idle: only the time limit ends them
            assert not terminated.any()
            np.testing.assert_array_equal(np.flatnonzero(truncated), [limit - 1, 2 * limit - 1])
            assert time[limit - 2] == limit - 1 and time[limit - 1] == 0 and time[limit] == 1
        else:  # CartPole pushed one way, MountainCar pumped: each episode terminates early
            assert not truncated.any() and terminated.sum() >= 2
            ends = np.flatnonzero(terminated)
            assert np.all(np.diff(np.concatenate([[-1], ends])) < limit)
            assert np.all(time[ends] == 0)


def test_jit_vmap_step_equals_unjitted_single_steps(port, uniform_transitions):
    """A batch crossing terminations and the time limit; float leaves to a few ulp (XLA fuses
    the jitted step, and runs the unjitted one op by op); ints and bools bitwise."""
    n = 8
    raw, actions = uniform_transitions[0][:n].copy(), uniform_transitions[1][:n].copy()
    raw[3:6], actions[3:6] = port.terminating[0], port.terminating[1]
    limit = port.env.default_params.max_steps_in_episode
    time = np.where(np.arange(n) % 3 == 0, limit - 1, np.arange(n))  # env 3 ends at the limit
    state = port.state_class.from_raw(raw, time)
    keys = jax.random.split(jax.random.key(4), n)
    params = port.env.default_params
    batched = jax.jit(jax.vmap(port.env.step, in_axes=(0, 0, 0, None)))(
        keys, state, jnp.asarray(actions, jnp.int32), params
    )
    terminated, truncated = np.asarray(batched[3]), np.asarray(batched[4])
    assert terminated[3:6].all() and truncated.any()
    # Terminating on its last allowed step is terminated, not truncated.
    np.testing.assert_array_equal(truncated, (time == limit - 1) & ~terminated)
    assert not truncated[3]
    for i in range(n):
        single = port.env.step(keys[i], row(state, i), actions[i], params)
        for path_and_leaf, expected in zip(
            jax.tree_util.tree_leaves_with_path(row(batched, i)),
            jax.tree.leaves(single),
            strict=True,
        ):
            path, got = path_and_leaf
            got, expected = np.asarray(got), np.asarray(expected)
            where = f"{port.env.id}: env {i}, leaf {jax.tree_util.keystr(path)}"
            assert got.dtype == expected.dtype and got.shape == expected.shape, where
            if np.issubdtype(got.dtype, np.floating):
                np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6, err_msg=where)
            else:
                np.testing.assert_array_equal(got, expected, err_msg=where)


# ----------------------------------------------------------------- both registrations


def test_registered_both_ways_and_stepped_through_gymnasium_as_gymnasiums_own(port):
    """``jaxdqn.make(id)`` and ``gymnasium.make("jaxdqn/<id>")`` are ours; Gymnasium's own
    ``<id>`` is untouched. Through the adapter, each transition is Gymnasium's from the same
    state (our float32 state is the observation), and the episode ends as ours does."""
    env_id = port.env.id
    env, params = jaxdqn.make(env_id)
    assert type(env) is type(port.env) and env.name == env_id
    ours = gymnasium.make(f"jaxdqn/{env_id}")
    theirs = gymnasium.make(env_id)
    assert isinstance(ours.unwrapped, GymnasiumEnv) and type(ours.unwrapped.env) is type(env)
    assert type(theirs.unwrapped) is port.gymnasium_class
    assert ours.spec.max_episode_steps is None  # the environment truncates itself
    assert theirs.spec.max_episode_steps == params.max_steps_in_episode
    reference = theirs.unwrapped
    reference.reset(seed=0)
    ours.action_space.seed(0)
    obs, _ = ours.reset(seed=0)
    steps, ends = 0, []
    for _ in range(450):
        action = ours.action_space.sample()
        reference.state = obs.astype(np.float64)
        reference.steps_beyond_terminated = None
        ref_obs, ref_reward, ref_terminated, _, _ = reference.step(int(action))
        obs, reward, terminated, truncated, _ = ours.step(action)
        steps += 1
        assert np.all(np.abs(obs - ref_obs) <= float32_tolerance(ref_obs))
        assert (reward, terminated) == (ref_reward, ref_terminated)
        assert truncated == (steps == params.max_steps_in_episode and not terminated)
        if terminated or truncated:
            ends.append("terminated" if terminated else "truncated")
            obs, _ = ours.reset()
            steps = 0
    # Random actions: CartPole falls within tens of steps; the car idles to the time limit.
    assert set(ends) == {"terminated" if isinstance(env, CartPole) else "truncated"}
    assert len(ends) >= 2


# ----------------------------------------------------------------- the rest of the contract


def test_render_draws_the_cart_where_the_state_puts_it(port):
    render = jax.jit(port.env.render)
    if isinstance(port.env, CartPole):  # the cart on either side, the pole leaning right
        states = [[-1.5, 0.0, 0.0, 0.0], [1.5, 0.0, 0.3, 0.0]]
    else:  # the car low on the left hill, then on the right slope
        states = [[-1.0, 0.0], [0.3, 0.0]]
    frames = [np.asarray(render(port.state_class.from_raw(np.float32(s)))) for s in states]
    for frame in frames:
        assert frame.shape == (*port.env.render_size, 3) and frame.dtype == np.uint8
        assert np.all(frame[0, 0] == 255)  # white background
    # The black pixels of one frame that are not black in the other: the cart, left then right.
    black = [np.all(frame == 0, axis=-1) for frame in frames]
    moved = [black[0] & ~black[1], black[1] & ~black[0]]
    columns = [np.flatnonzero(m.any(axis=0)).mean() for m in moved]
    assert columns[0] < port.env.render_size[1] / 2 < columns[1]
    if isinstance(port.env, CartPole):  # the pole leans right in the second frame
        pole = np.all(frames[1] == [202, 152, 101], axis=-1)
        rows, cols = np.nonzero(pole)
        assert np.corrcoef(rows, cols)[0, 1] < -0.5  # higher up, further right


def test_make_builds_it_and_refuses_bad_values():
    env, params = jaxdqn.make("CartPole-v1", kinematics_integrator="semi-implicit", tau=0.01)
    assert env.kinematics_integrator == "semi-implicit" and params.tau == 0.01
    env, params = jaxdqn.make("MountainCar-v0", goal_velocity=0.01, max_steps_in_episode=999)
    assert isinstance(env, MountainCar) and params.goal_velocity == 0.01
    for env_id, override, field in [
        ("CartPole-v1", {"masspole": 0.0}, "masspole"),
        ("CartPole-v1", {"reset_low": 0.1}, "reset_low"),
        ("CartPole-v1", {"kinematics_integrator": "rk4"}, "kinematics_integrator"),
        ("MountainCar-v0", {"max_speed": -0.07}, "max_speed"),
        ("MountainCar-v0", {"min_position": 1.0}, "min_position"),
    ]:
        with pytest.raises(ValueError, match=field):
            jaxdqn.make(env_id, **override)


def test_params_vary_across_a_vmapped_sweep():
    """A swept pole mass changes the derived total mass too (gymnax's would not)."""
    env = CartPole()
    sweep = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (2,)), env.default_params)
    params = sweep.replace(masspole=jnp.array([0.1, 0.5]))
    state = CartPoleState.from_raw(np.array([0.1, 0.2, 0.05, -0.3], np.float32))
    step = jax.jit(jax.vmap(env.step_env, in_axes=(None, None, None, 0)))
    next_raw = np.asarray(step(jax.random.key(0), state, 1, params)[1].raw())
    for masspole, got in zip((0.1, 0.5), next_raw, strict=True):
        gym_env = CartPoleEnv()
        gym_env.masspole = masspole
        gym_env.total_mass = gym_env.masspole + gym_env.masscart
        gym_env.polemass_length = gym_env.masspole * gym_env.length
        ref_raw = gymnasium_steps(gym_env, np.asarray(state.raw())[None], np.array([1]))[0][0]
        assert np.all(np.abs(got - ref_raw) <= float32_tolerance(ref_raw))
    assert not np.allclose(next_raw[0], next_raw[1])


def test_raw_state_round_trips_in_gymnasiums_layout(port):
    width = port.env.observation_space().shape[0]
    raw = np.arange(2 * width, dtype=np.float32).reshape(2, width) / 10
    state = port.state_class.from_raw(raw, time=7)
    np.testing.assert_array_equal(np.asarray(state.raw()), raw)
    assert np.all(np.asarray(state.time) == 7)
    with pytest.raises(ValueError, match=f"{width} values"):
        port.state_class.from_raw(np.zeros(width + 1))
