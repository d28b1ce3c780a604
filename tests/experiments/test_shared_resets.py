"""The pure-JAX Acrobot reset from Gymnasium's own initial states (``acrobot-gym-vs-jax``)."""

from __future__ import annotations

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import jaxdqn
from jaxdqn.envs.acrobot import Acrobot, AcrobotState
from jaxdqn.experiments.shared_resets import (
    AcrobotFromStates,
    StatesParams,
    gymnasium_initial_states,
)


def test_the_table_is_the_stream_a_host_run_resets_from():
    seed, episodes = 3, 3
    table = gymnasium_initial_states(seed, episodes)
    venv = SyncVectorEnv(
        [lambda: gymnasium.make("Acrobot-v1")], autoreset_mode=AutoresetMode.SAME_STEP
    )
    venv.reset(seed=[jaxdqn.gymnasium_reset_seed(seed, 0)])
    seen = [np.array(venv.envs[0].unwrapped.state)]
    rng = np.random.default_rng(0)
    while len(seen) < episodes:
        _, _, terminated, truncated, _ = venv.step(rng.integers(0, 3, size=1))
        if terminated[0] or truncated[0]:
            seen.append(np.array(venv.envs[0].unwrapped.state))
    venv.close()
    np.testing.assert_array_equal(np.stack(seen), table)
    # Another seed draws other states.
    assert not np.array_equal(gymnasium_initial_states(seed + 1, episodes), table)


def test_episodes_start_from_the_table_rows_in_order_and_step_as_the_port():
    table = np.array([[0.05, -0.02, 0.01, 0.0], [-0.08, 0.07, -0.03, 0.02]], np.float32)
    env = AcrobotFromStates()
    params = StatesParams(initial_states=table, max_steps_in_episode=3)
    port, port_params = Acrobot(), Acrobot().default_params
    key = jax.random.key(0)
    obs, state = env.reset(key, params)
    np.testing.assert_array_equal(obs, port.get_obs(AcrobotState.from_raw(table[0])))
    starts = []
    for t in range(7):
        expected, *_ = port.step_env(key, AcrobotState.from_raw(state.raw()), 2, port_params)
        obs, state, reward, terminated, truncated, info = env.step(key, state, jnp.int32(2), params)
        np.testing.assert_array_equal(info["final_observation"], expected)
        if truncated:
            starts.append((t, int(state.episode), np.asarray(state.raw())))
    # Episodes of 3 steps: the second starts from row 1, later ones stay at the last row.
    assert [(t, e) for t, e, _ in starts] == [(2, 1), (5, 2)]
    np.testing.assert_array_equal(starts[0][2], table[1])
    np.testing.assert_array_equal(starts[1][2], table[1])
