"""Tank-v0 against the report's dynamics: exact level change, band reward, limits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxdqn
from jaxdqn.envs.tank import TankState


@pytest.fixture(scope="module")
def tank():
    env, params = jaxdqn.make("Tank-v0")
    return env, params, jax.jit(env.step)


def state(height, set_point, time=0):
    return TankState(
        height=jnp.float32(height), set_point=jnp.float32(set_point), time=jnp.int32(time)
    )


@settings(max_examples=60, deadline=None)
@given(height=st.integers(1, 99), set_point=st.integers(20, 80), action=st.integers(0, 1))
def test_level_changes_exactly_and_band_reward(tank, height, set_point, action):
    env, params, step = tank
    obs, new, reward, terminated, truncated, info = step(
        jax.random.key(0), state(height, set_point), action, params
    )
    expected = height + (10.0 - action * 20.0) / 10.0  # (F_in - a F_out) / A, one minute
    final = np.asarray(info["final_observation"])
    assert final[0] == expected and final[1] == set_point
    ended = expected <= 0 or expected >= 100
    assert bool(terminated) == ended and not bool(truncated)
    assert float(reward) == (1.0 if abs(expected - set_point) <= 2 and not ended else 0.0)
    space = env.observation_space(params)
    assert bool(space.contains(obs)) and bool(space.contains(final))


def test_truncates_after_1000_steps_and_resets(tank):
    env, params, step = tank
    # Hold the level: alternate closed/open around the set point.
    s = state(50, 50)
    total = 0.0
    for t in range(1000):
        obs, s, reward, terminated, truncated, _ = step(jax.random.key(t), s, t % 2, params)
        total += float(reward)
        assert not bool(terminated)
        assert bool(truncated) == (t == 999)
    assert total == 1000.0  # the band reward is paid on every step, the 1000th included
    assert int(s.time) == 0  # reset


def test_reset_draws_integers_in_20_80_and_differs_across_episodes(tank):
    env, params, _ = tank
    obs, _ = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(jax.random.key(1), 2000), params
    )
    obs = np.asarray(obs)
    assert (obs == np.round(obs)).all() and obs.min() == 20 and obs.max() == 80
    assert len(np.unique(obs[:, 0])) == 61 and len(np.unique(obs[:, 1])) == 61


def test_set_point_schedule_and_fixed_set_point():
    env, params = jaxdqn.make(
        "Tank-v0", set_point=40.0, setpoint_change_step=500, setpoint_change_value=55.0
    )
    _, s = env.reset(jax.random.key(0), params)
    assert float(s.set_point) == 40.0
    step = jax.jit(env.step)
    for t in range(500):
        _, s, *_ = step(jax.random.key(t), s.replace(height=jnp.float32(50.0)), 0, params)
    assert float(s.set_point) == 55.0 and int(s.time) == 500


def test_torricelli_outflow_matches_its_ode():
    from scipy.integrate import solve_ivp

    env, params = jaxdqn.make("Tank-v0", torricelli=True)
    height = env.next_height(jnp.float32(60.0), 1, params)
    exact = solve_ivp(
        lambda t, h: (10.0 - np.sqrt(2 * 9.8 * h)) / 10.0, (0, 1), [60.0], rtol=1e-10
    ).y[0, -1]
    assert abs(float(height) - exact) < 1e-4


def test_bad_values_are_named():
    with pytest.raises(ValueError, match="band"):
        jaxdqn.make("Tank-v0", band=-1.0)
    with pytest.raises(ValueError, match="torricelli_substeps"):
        jaxdqn.make("Tank-v0", torricelli_substeps=0)
