"""Tiny MDPs with known optimal Q, written against jaxdqn's environment protocol."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState


@struct.dataclass
class TinyState(EnvState):
    position: jax.Array
    time: jax.Array


@struct.dataclass
class TinyParams(EnvParams):
    max_steps_in_episode: int = 50


class Bandit(Environment):
    """One state, one step: action a pays ``REWARDS[a]`` and terminates. ``Q*(a) = REWARDS[a]``."""

    REWARDS = (0.2, 1.0, 0.5)
    id = "Bandit"

    @property
    def default_params(self):
        return TinyParams(max_steps_in_episode=1)

    @property
    def num_actions(self):
        return len(self.REWARDS)

    def observation_space(self, params=None):
        return Box(0.0, 1.0, (1,))

    def reset_env(self, key, params):
        state = TinyState(position=jnp.int32(0), time=jnp.int32(0))
        return jnp.ones((1,)), state

    def step_env(self, key, state, action, params):
        reward = jnp.asarray(self.REWARDS)[action]
        state = state.replace(time=state.time + 1)
        return jnp.ones((1,)), state, reward, jnp.bool_(True), {}

    def optimal_q(self, gamma):
        return np.asarray(self.REWARDS)[None, :]

    def all_observations(self):
        return np.ones((1, 1), np.float32)


class Chain(Environment):
    """States 0..N-1 (one-hot); right moves on, left back; reaching N-1 pays 1 and terminates.

    Episodes start uniformly in 0..N-2 so every state is visited.
    """

    N = 5
    id = "Chain"

    @property
    def default_params(self):
        return TinyParams(max_steps_in_episode=50)

    @property
    def num_actions(self):
        return 2

    def observation_space(self, params=None):
        return Box(0.0, 1.0, (self.N,))

    def _obs(self, position):
        return jax.nn.one_hot(position, self.N)

    def reset_env(self, key, params):
        position = jax.random.randint(key, (), 0, self.N - 1)
        return self._obs(position), TinyState(position=position, time=jnp.int32(0))

    def step_env(self, key, state, action, params):
        position = jnp.where(action == 1, state.position + 1, jnp.maximum(state.position - 1, 0))
        terminated = position == self.N - 1
        state = TinyState(position=position, time=state.time + 1)
        return self._obs(position), state, terminated.astype(jnp.float32), terminated, {}

    def optimal_q(self, gamma):
        n = self.N
        value = np.array([gamma ** (n - 2 - s) for s in range(n - 1)])  # V*(s), s < N-1
        q = np.zeros((n - 1, 2))
        q[:, 1] = value
        q[:, 0] = [gamma * value[max(s - 1, 0)] for s in range(n - 1)]
        return q

    def all_observations(self):
        return np.eye(self.N, dtype=np.float32)[: self.N - 1]


class Treadmill(Environment):
    """One state, never terminates, truncated after T steps; action 0 pays 1, action 1 pays 0.

    The time limit is not part of the state, so the right targets bootstrap through the
    truncation: ``Q*(0) = 1/(1-γ)``, ``Q*(1) = γ/(1-γ)``. Treating the truncation as a
    termination instead gives much smaller values.
    """

    id = "Treadmill"

    @property
    def default_params(self):
        return TinyParams(max_steps_in_episode=5)

    @property
    def num_actions(self):
        return 2

    def observation_space(self, params=None):
        return Box(0.0, 1.0, (1,))

    def reset_env(self, key, params):
        return jnp.ones((1,)), TinyState(position=jnp.int32(0), time=jnp.int32(0))

    def step_env(self, key, state, action, params):
        state = state.replace(time=state.time + 1)
        reward = jnp.where(action == 0, 1.0, 0.0)
        return jnp.ones((1,)), state, reward, jnp.bool_(False), {}

    def optimal_q(self, gamma):
        return np.array([[1.0 / (1 - gamma), gamma / (1 - gamma)]])

    def all_observations(self):
        return np.ones((1, 1), np.float32)
