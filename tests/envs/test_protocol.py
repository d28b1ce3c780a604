"""The environment protocol every environment the trainer takes must follow.

One test module, parametrized over jaxdqn's environments and gymnax's ``CartPole-v1``: if
both kinds pass, the trainer (which only calls ``reset``, ``step``, ``num_actions`` and the
spaces) takes either. Each environment is compiled a few times, in module-scoped fixtures.
"""

from __future__ import annotations

import inspect
import itertools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdqn
from jaxdqn.envs import CORE_ENV_IDS
from jaxdqn.envs.core import reset_where

NUM_ENVS = 8
ROLLOUT_STEPS = 100  # both rollouts: one compilation serves the two
SHORT_EPISODE = 4  # max_steps_in_episode of the rollout that ends many episodes


def _make(case: tuple[str, str]):
    source, env_id = case
    if source == "gymnax":
        import gymnax  # here, not at the top: jaxdqn sets JAX's CPU devices up when imported first

        return gymnax.make(env_id)
    env, params = jaxdqn.make(env_id)
    if source == "lazy":  # the same environment, resetting through reset_where
        env.reset_lazily = True
    return env, params


def _case_param(source: str, env_id: str):
    case = (source, env_id)
    try:
        _make(case)
    except ImportError as error:  # an environment still being written
        return pytest.param(case, id=env_id, marks=pytest.mark.skip(reason=f"{error}"))
    return pytest.param(case, id=f"{source}:{env_id}" if source != "jaxdqn" else env_id)


# Brax environments are checked in test_brax.py: their compilations take tens of seconds.
# Their lazy reset (reset_lazily) is checked here too, on Tank, whose reset draws a random level.
CASES = [_case_param("jaxdqn", env_id) for env_id in CORE_ENV_IDS] + [
    _case_param("gymnax", "CartPole-v1"),
    _case_param("lazy", "Tank-v0"),
]


class Rollout(NamedTuple):
    """A random-action rollout of ``jit(vmap(step))``: every leaf ``[T, NUM_ENVS, ...]``."""

    state: Any  # the state *before* each step
    obs: jax.Array
    next_state: Any
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_observation: jax.Array


class Case(NamedTuple):
    source: str  # "jaxdqn" or "gymnax"
    name: str
    env: Any
    params: Any
    reset_obs: jax.Array  # [NUM_ENVS, ...]
    reset_state: Any
    rollout: Rollout
    short_params: Any
    short_rollout: Rollout
    step_batch: Any  # jit(vmap(env.step)), compiled once


def _rollout_fn(env, step_batch):
    def rollout(key, state, params):
        def body(state, key):
            action_key, step_key = jax.random.split(key)
            actions = jax.random.randint(action_key, (NUM_ENVS,), 0, env.num_actions)
            step_keys = jax.random.split(step_key, NUM_ENVS)
            obs, next_state, reward, terminated, truncated, info = step_batch(
                step_keys, state, actions, params
            )
            out = Rollout(
                state,
                obs,
                next_state,
                reward,
                terminated,
                truncated,
                info["final_observation"],
            )
            return next_state, out

        return jax.lax.scan(body, state, jax.random.split(key, ROLLOUT_STEPS))[1]

    return jax.jit(rollout)


@pytest.fixture(scope="module", params=CASES)
def case(request) -> Case:
    env, params = _make(request.param)
    reset_batch = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    step_batch = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    reset_obs, reset_state = reset_batch(jax.random.split(jax.random.key(0), NUM_ENVS), params)
    rollout = _rollout_fn(env, step_batch)
    short_params = params.replace(max_steps_in_episode=SHORT_EPISODE)
    return Case(
        source=request.param[0],
        name=request.param[1],
        env=env,
        params=params,
        reset_obs=reset_obs,
        reset_state=reset_state,
        rollout=rollout(jax.random.key(1), reset_state, params),
        short_params=short_params,
        short_rollout=rollout(jax.random.key(2), reset_state, short_params),
        step_batch=jax.jit(step_batch),
    )


def _leaves_equal(a, b) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def _in_bounds(space, x) -> np.ndarray:
    """Per-row ``low <= x <= high`` for ``x [N, *space.shape]``."""
    x = np.asarray(x)
    low, high = np.asarray(space.low), np.asarray(space.high)
    axes = tuple(range(1, x.ndim))
    return np.all((x >= low) & (x <= high), axis=axes)


def test_signatures(case: Case):
    reset_args = list(inspect.signature(case.env.reset).parameters)
    step_args = list(inspect.signature(case.env.step).parameters)
    assert reset_args[:2] == ["key", "params"]
    assert step_args[:4] == ["key", "state", "action", "params"]


def test_reset_and_step_return_shapes_and_dtypes(case: Case):
    env, params = case.env, case.params
    space = env.observation_space(params)
    result = env.reset(jax.random.key(3), params)
    assert isinstance(result, tuple) and len(result) == 2
    obs, state = result
    assert obs.shape == tuple(space.shape) and obs.dtype == jnp.dtype(space.dtype)
    assert int(state.time) == 0

    result = env.step(jax.random.key(4), state, jnp.int32(0), params)
    assert isinstance(result, tuple) and len(result) == 6
    obs, next_state, reward, terminated, truncated, info = result
    assert obs.shape == tuple(space.shape) and obs.dtype == jnp.dtype(space.dtype)
    assert jax.tree.structure(next_state) == jax.tree.structure(state)
    assert jnp.shape(reward) == () and jnp.issubdtype(jnp.result_type(reward), jnp.floating)
    assert isinstance(info, dict)
    # terminated/truncated are bool scalars, never ints or floats: the trainer masks with them.
    for flag in (terminated, truncated):
        assert jnp.shape(flag) == () and jnp.result_type(flag) == jnp.bool_

    rollout = case.rollout
    assert rollout.obs.shape == (ROLLOUT_STEPS, NUM_ENVS, *space.shape)
    assert rollout.obs.dtype == jnp.dtype(space.dtype)
    assert rollout.reward.shape == (ROLLOUT_STEPS, NUM_ENVS)
    assert rollout.terminated.dtype == jnp.bool_ and rollout.truncated.dtype == jnp.bool_
    assert rollout.terminated.shape == rollout.truncated.shape == (ROLLOUT_STEPS, NUM_ENVS)


def test_num_actions_and_spaces(case: Case):
    env, params = case.env, case.params
    assert isinstance(env.num_actions, int) and env.num_actions >= 1
    action_space = env.action_space(params)
    assert action_space.n == env.num_actions
    assert tuple(action_space.shape) == ()
    assert jnp.issubdtype(jnp.dtype(action_space.dtype), jnp.integer)
    for action in range(env.num_actions):
        assert bool(action_space.contains(jnp.int32(action)))
    assert not bool(action_space.contains(jnp.int32(env.num_actions)))
    assert not bool(action_space.contains(jnp.int32(-1)))
    sampled = jax.vmap(action_space.sample)(jax.random.split(jax.random.key(5), 16))
    assert jnp.all((sampled >= 0) & (sampled < env.num_actions))

    obs_space = env.observation_space(params)
    assert isinstance(obs_space.shape, tuple)
    assert np.asarray(obs_space.low).shape in ((), obs_space.shape)
    assert np.asarray(obs_space.high).shape in ((), obs_space.shape)
    assert np.all(np.asarray(obs_space.low) <= np.asarray(obs_space.high))
    for obs in case.reset_obs:
        assert bool(obs_space.contains(obs))


def test_final_observation_is_the_observation_before_the_reset(case: Case):
    for rollout in (case.rollout, case.short_rollout):
        done = np.asarray(rollout.terminated | rollout.truncated)
        obs, final = np.asarray(rollout.obs), np.asarray(rollout.final_observation)
        # Mid-episode the two are the same observation; at the end obs is the next episode's.
        assert np.array_equal(obs[~done], final[~done], equal_nan=True)
        time, prev_time = np.asarray(rollout.next_state.time), np.asarray(rollout.state.time)
        assert np.all(time[done] == 0)
        assert np.all(time[~done] == prev_time[~done] + 1)
    # The short rollout ends episodes (by the time limit at the latest).
    assert done.any()


def test_terminated_and_truncated_follow_the_time_limit(case: Case):
    rollout = case.short_rollout
    truncated, terminated = np.asarray(rollout.truncated), np.asarray(rollout.terminated)
    steps_taken = np.asarray(rollout.state.time) + 1
    if case.source == "jaxdqn":
        # jaxdqn's are exclusive; gymnax also truncates an episode that terminates at the
        # limit, so the trainer must not bootstrap when terminated, whatever truncated says.
        assert not np.any(terminated & truncated)
    assert np.all(steps_taken <= SHORT_EPISODE)
    assert np.all(steps_taken[truncated] == SHORT_EPISODE)
    # Every episode that reaches the limit without terminating is truncated there.
    at_limit = steps_taken == SHORT_EPISODE
    assert np.all(truncated[at_limit & ~terminated])


def _batch_crossing_a_reset(case: Case):
    """``(keys, state, actions)`` for one batched step; half the batch ends its episode in it."""
    last_step = jnp.arange(NUM_ENVS) < NUM_ENVS // 2
    state = case.reset_state.replace(
        time=jnp.where(last_step, case.params.max_steps_in_episode - 1, case.reset_state.time)
    )
    keys = jax.random.split(jax.random.key(7), NUM_ENVS)
    actions = jnp.arange(NUM_ENVS, dtype=jnp.int32) % case.env.num_actions
    return keys, state, actions


def _unjitted_single_steps(case: Case, keys, state, actions) -> list:
    with jax.disable_jit():  # gymnax's step is itself decorated with jit
        return [
            case.env.step(keys[i], _row(state, i), actions[i], case.params) for i in range(NUM_ENVS)
        ]


def _row(tree, i: int):
    return jax.tree.map(lambda x: x[i], tree)


# A jitted, batched step against the same step unjitted, one env at a time: not a promise of
# bit-identity (that is made only between runs of the same compiled shapes). XLA on CPU
# evaluates sin/cos with a vectorized polynomial on a batch and contracts multiply-adds when it
# fuses, and how depends on the CPU (AVX2 or AVX-512), so float leaves compare to 1e-6 (a few
# ulp); the envs below move further, for the reason given. Bools and ints stay bitwise.
FLOAT_ROUNDING = {
    "Acrobot-v1": "RK4 through sin/cos: float32 leaves differ by up to ~13 ulp",
    "CartPole-v1": "sin/cos of the pole angle: float32 leaves differ by 1 ulp",
}


def test_jit_vmap_step_equals_unjitted_single_steps(case: Case):
    keys, state, actions = _batch_crossing_a_reset(case)
    singles = _unjitted_single_steps(case, keys, state, actions)
    batched = case.step_batch(keys, state, actions, case.params)
    done = np.asarray(batched[3] | batched[4])
    assert done[: NUM_ENVS // 2].all(), "the first half of the batch should end its episode"
    for i, single in enumerate(singles):
        for path_and_leaf, expected in zip(
            jax.tree_util.tree_leaves_with_path(_row(batched, i)),
            jax.tree.leaves(single),
            strict=True,
        ):
            path, got = path_and_leaf
            got, expected = np.asarray(got), np.asarray(expected)
            where = f"{case.name}: env {i}, leaf {jax.tree_util.keystr(path)}"
            assert got.dtype == expected.dtype and got.shape == expected.shape, where
            if np.issubdtype(got.dtype, np.floating):
                rtol = 1e-5 if case.name in FLOAT_ROUNDING else 1e-6
                np.testing.assert_allclose(got, expected, rtol=rtol, atol=1e-6, err_msg=where)
            else:
                assert np.array_equal(got, expected, equal_nan=True), f"{where}: not bitwise"


def test_consecutive_episodes_start_from_different_states(case: Case):
    first = _row(case.reset_state, 0)
    if all(_leaves_equal(_row(case.reset_state, i), first) for i in range(NUM_ENVS)):
        pytest.skip(f"{case.name}: reset is deterministic")
    rollout = case.short_rollout
    done = np.asarray(rollout.terminated | rollout.truncated)
    for i in range(NUM_ENVS):
        starts = [_row(case.reset_state, i)] + [
            _row(_row(rollout.next_state, t), i) for t in np.flatnonzero(done[:, i])
        ]
        assert len(starts) > ROLLOUT_STEPS // SHORT_EPISODE
        repeats = sum(_leaves_equal(a, b) for a, b in itertools.pairwise(starts))
        # Resetting from a repeated key would start every episode alike (purejaxrl#35).
        assert repeats <= (len(starts) - 1) // 4, (
            f"{case.name}: env {i} starts {repeats} of {len(starts) - 1} episodes "
            "where the previous one started"
        )


def test_observations_stay_inside_the_declared_bounds(case: Case):
    space = case.env.observation_space(case.params)
    for rollout in (case.rollout, case.short_rollout):
        for name in ("obs", "final_observation"):
            x = np.asarray(getattr(rollout, name))
            flat = x.reshape(-1, *space.shape)
            inside = _in_bounds(space, flat)
            assert inside.all(), (
                f"{case.name}: {name} leaves the declared bounds, e.g. {flat[~inside][0]}"
            )


# ----------------------------------------------------------------- the lazy reset


def _select_reference(pred, keys, scale, otherwise):
    fresh = jax.vmap(jax.vmap(lambda k: scale * jax.random.normal(k, (3,))))(keys)
    return jnp.where(pred[..., None], fresh, otherwise)


def test_reset_where_is_a_select_under_nested_vmap():
    """Per element, bit for bit, what ``jnp.where`` over a computed reset gives."""

    def one(pred, key, scale, otherwise):
        return reset_where(
            pred, lambda k, s: s * jax.random.normal(k, (3,)), (key, scale), otherwise
        )

    keys = jax.random.split(jax.random.key(0), 12).reshape(3, 4)
    otherwise = jnp.arange(36, dtype=jnp.float32).reshape(3, 4, 3)
    scale = jnp.float32(2.0)  # unbatched: broadcast by the vmap rule
    nested = jax.jit(jax.vmap(jax.vmap(one, in_axes=(0, 0, None, 0)), in_axes=(0, 0, None, 0)))
    for pred in (
        np.array([[True, False, False, True], [False] * 4, [False, True, False, False]]),
        np.zeros((3, 4), bool),
        np.ones((3, 4), bool),
    ):
        got = nested(jnp.asarray(pred), keys, scale, otherwise)
        want = _select_reference(jnp.asarray(pred), keys, scale, otherwise)
        assert np.array_equal(np.asarray(got), np.asarray(want)), pred
    single = jax.jit(one)
    assert np.array_equal(single(True, keys[0, 0], scale, otherwise[0, 0]), want[0, 0])
    assert np.array_equal(single(False, keys[0, 0], scale, otherwise[0, 0]), otherwise[0, 0])


def test_reset_where_computes_the_reset_only_in_steps_where_some_element_needs_it():
    """Counted by a callback inside the reset: under a vmapped select it would run every step."""
    calls = []

    def reset_fn(key):
        jax.debug.callback(lambda: calls.append(1))
        return jax.random.normal(key, (2,))

    def step(otherwise, inputs):
        pred, keys = inputs
        out = jax.vmap(lambda p, k, o: reset_where(p, reset_fn, (k,), o))(pred, keys, otherwise)
        return out, None

    steps, batch = 10, 4
    pred = np.zeros((steps, batch), bool)
    pred[2, 1] = pred[5, 0] = pred[5, 3] = pred[9, 2] = True
    keys = jax.random.split(jax.random.key(1), steps * batch).reshape(steps, batch)
    jax.block_until_ready(
        jax.jit(lambda o, p, k: jax.lax.scan(step, o, (p, k)))(
            jnp.zeros((batch, 2)), jnp.asarray(pred), keys
        )
    )
    jax.effects_barrier()
    assert len(calls) == 3  # steps 2, 5 and 9, once each for the whole batch
