"""The pure-JAX Acrobot reset from the initial states Gymnasium draws for the same seed.

The host trainer seeds each Gymnasium sub-env once, with ``jaxdqn.gymnasium_reset_seed(seed, j)``,
and every later reset continues that env's NumPy generator (Acrobot's step draws nothing
while ``torque_noise_max`` is 0). ``gymnasium_initial_states`` replays that stream;
``AcrobotFromStates`` starts its episodes from such a table in order. With both, the only
difference left between the ``acrobot-gym-vs-jax`` arms is who integrates the dynamics.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

import jaxdqn
from jaxdqn.envs.acrobot import Acrobot, AcrobotParams, AcrobotState


def gymnasium_initial_states(seed: int, episodes: int, env_index: int = 0) -> np.ndarray:
    """``float32 [episodes, 4]``: the raw state ``[θ1, θ2, dθ1, dθ2]`` at the start of each of
    the first ``episodes`` episodes of Gymnasium's ``Acrobot-v1`` sub-env ``env_index`` in a
    host run of ``seed``."""
    env = gymnasium.make("Acrobot-v1").unwrapped
    states = np.empty((episodes, 4), np.float32)
    env.reset(seed=jaxdqn.gymnasium_reset_seed(seed, env_index))
    for episode in range(episodes):
        if episode:
            env.reset()
        states[episode] = env.state
    env.close()
    return states


@struct.dataclass
class StatesParams(AcrobotParams):
    """Acrobot's constants and ``initial_states [K, 4]``, the start of episode ``k`` in row
    ``k`` (for rows past the table, its last row)."""

    initial_states: jax.Array = struct.field(default_factory=lambda: np.zeros((1, 4), np.float32))


@struct.dataclass
class CountedState(AcrobotState):
    """An Acrobot state with the index of its episode."""

    episode: jax.Array = struct.field(default_factory=lambda: jnp.zeros((), jnp.int32))


class AcrobotFromStates(Acrobot):
    """Gymnasium's ``Acrobot-v1`` in pure JAX, each episode started from the next row of
    ``params.initial_states`` instead of a uniform draw."""

    id = "Acrobot-v1"

    @property
    def default_params(self) -> StatesParams:
        return StatesParams()

    def _start(self, params: StatesParams, episode: jax.Array) -> tuple[jax.Array, CountedState]:
        table = jnp.asarray(params.initial_states)
        raw = table[jnp.minimum(episode, table.shape[0] - 1)]
        base = AcrobotState.from_raw(raw.astype(jnp.result_type(float)))
        state = CountedState(**_fields(base), episode=jnp.asarray(episode, jnp.int32))
        return self.get_obs(state), state

    def reset_env(self, key: jax.Array, params: StatesParams) -> tuple[jax.Array, CountedState]:
        return self._start(params, jnp.zeros((), jnp.int32))

    def step_env(
        self, key: jax.Array, state: CountedState, action: jax.Array, params: StatesParams
    ) -> tuple[jax.Array, CountedState, jax.Array, jax.Array, dict[str, Any]]:
        obs, stepped, reward, terminated, info = super().step_env(key, state, action, params)
        return (
            obs,
            CountedState(**_fields(stepped), episode=state.episode),
            reward,
            terminated,
            info,
        )

    def step(
        self, key: jax.Array, state: CountedState, action: jax.Array, params: Any = None
    ) -> tuple[jax.Array, CountedState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        """The base step (its truncation and ``final_observation``), the reset taken from
        the table's next row instead of its first."""
        params = self.default_params if params is None else params
        obs, new_state, reward, terminated, truncated, info = super().step(
            key, state, action, params
        )
        started = self._start(params, state.episode + 1)
        obs, new_state = jax.tree.map(
            lambda a, b: jnp.where(terminated | truncated, a, b), started, (obs, new_state)
        )
        return obs, new_state, reward, terminated, truncated, info


def _fields(state: AcrobotState) -> dict[str, jax.Array]:
    """An Acrobot state's fields, to rebuild it as a ``CountedState``."""
    return {f.name: getattr(state, f.name) for f in dataclasses.fields(AcrobotState)}


def environment_for(seed: int, episodes: int) -> tuple[AcrobotFromStates, StatesParams]:
    """The port reset from Gymnasium's first ``episodes`` initial states of ``seed``."""
    return AcrobotFromStates(), StatesParams(
        initial_states=gymnasium_initial_states(seed, episodes)
    )
