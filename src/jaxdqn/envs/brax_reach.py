"""The Brax tasks: ``BraxReacher-v0`` is Brax's ``reacher`` through ``BraxDiscrete``, and
``BraxReach-v0`` the lecture's Reach task (``docs/seed-systems.md`` §2) on Brax's simulated
reacher arm."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax import math as brax_math
from brax.envs.base import State as BraxState
from flax import struct

from jaxdqn.envs.brax_adapter import (
    OBSERVATION_BOUND,
    BraxDiscrete,
    BraxEnvState,
    quiet_brax_trace,
)
from jaxdqn.envs.core import Box, EnvParams
from jaxdqn.envs.reach import REWARD_FUNCTIONS, reward_fn_indices

# ----------------------------------------------------------------- reacher

#: Brax reacher: base to elbow (body1's offset), elbow to fingertip (the fingertip's offset).
REACHER_LINKS = (0.1, 0.11)
REACHER_REACH = sum(REACHER_LINKS)
#: Brax reacher's elbow joint range (rad).
REACHER_ELBOW_LIMIT = 3.0


def reacher_fingertip(pipeline_state: Any) -> jax.Array:
    """The fingertip of Brax's reacher in metres: float32 [3] (as Brax's reacher computes it)."""
    offset = jnp.array([REACHER_LINKS[1], 0.0, 0.0], jnp.float32)
    return pipeline_state.x.pos[1] + brax_math.rotate(offset, pipeline_state.x.rot[1])


class BraxReacher(BraxDiscrete):
    """``BraxReacher-v0``: Brax's ``reacher`` discretized.

    Brax's ``reacher`` through ``BraxDiscrete`` (Brax's reward and
    observation), ``product`` of ``(-1, 0, 1)`` = 9 actions, 50 steps per episode (Gymnasium's
    Reacher limit), the view fixed on the ±0.3 m arena with the fingertip (orange) and target (red).
    """

    id = "BraxReacher-v0"

    def __init__(
        self,
        *,
        backend: str | None = None,
        bins: Sequence[float] = (-1.0, 0.0, 1.0),
        mode: str = "product",
        max_steps_in_episode: int = 50,
        render_size: int = 128,
    ):
        super().__init__(
            "reacher",
            backend=backend,
            bins=bins,
            mode=mode,
            max_steps_in_episode=max_steps_in_episode,
            render_size=render_size,
            view_radius=0.33,
        )

    def drawing(self, state):
        pipeline_state = self.drawn_pipeline(state)
        base, elbow, target = pipeline_state.x.pos[:, :2]
        tip = reacher_fingertip(pipeline_state)[:2]
        segments = jnp.stack([jnp.stack([base, elbow]), jnp.stack([elbow, tip])])
        return segments, [
            (target[None], 3.0, (220, 40, 40)),
            (jnp.stack([base, elbow]), 4.0, (60, 60, 60)),
            (tip[None], 3.5, (255, 150, 0)),
        ]


@struct.dataclass
class BraxReachState(BraxEnvState):
    """``target``, ``end_point`` float32 [2] in units of the reach; plus Brax's state and time."""

    brax_state: BraxState
    target: jax.Array
    end_point: jax.Array
    time: jax.Array


@struct.dataclass
class BraxReachParams(EnvParams):
    """Reach-v0's sweepable parameters that apply to the simulated arm (``ReachParams``).

    ``reward_fn`` may be a name, or a list or tuple of names or indices for a sweep.
    """

    reward_fn: int = 0  # index into REWARD_FUNCTIONS
    success_radius: float = 0.1  # in units of the reach
    terminate_on_success: bool = False
    random_initial_joints: bool = True
    max_steps_in_episode: int = 50

    def __post_init__(self) -> None:
        # As ReachParams: only Python strings and containers, never traced leaves.
        object.__setattr__(self, "reward_fn", reward_fn_indices(self.reward_fn))


#: Joint velocities enter the observation multiplied by this (s/rad).
VELOCITY_SCALE = 0.1


class BraxReach(BraxReacher):
    """``BraxReach-v0``: Reach-v0's task on Brax's simulated reacher arm.

    The lecture's Reach task (``Reach-v0``, ``reach.py``) on Brax's reacher arm,
    moved by discretized torques instead of set on a grid of angles. What is the same: a planar
    2-link arm, its end point to a random target, the reward functions ``REWARD_FUNCTIONS``
    selected by ``reward_fn`` with distances in units of the reach (``negative_distance`` =
    ``-d``, ``distance_improvement`` = ``d_prev - d``, ``sparse`` = ``d <= success_radius``),
    ``success_radius = 0.1`` reaches, ``terminate_on_success`` (default off), the target drawn as
    the end point of a uniformly random joint configuration (always reachable), a random start
    drawn independently (``random_initial_joints``), and the first 8 observation entries
    ``[cos θ0, cos θ1, sin θ0, sin θ1, target_x, target_y, end_x, end_y]`` with positions divided
    by the reach. What differs:

    - the arm is Brax's: links 0.1 m and 0.11 m (base to elbow, elbow to fingertip), reach
      ``R = 0.21`` m; the elbow joint is limited to ``|θ1| <= 3.0`` rad (Reach-v0's wraps), so
      target and start configurations draw ``θ0`` uniform in ``[-π, π)`` and ``θ1`` uniform in
      ``[-3, 3]``; ``random_initial_joints=False`` starts stretched along +x (Reach-v0:
      ``initial_joints``); the arm starts at rest;
    - actions are torques: ``mode="one_at_a_time"`` over bins ``(-1, -0.25, 0, 0.25, 1)`` by
      default, 2 × 4 + 1 = 9 actions (Reach-v0: 2 joints × 5 increments = 10, two of them
      identical no-ops); the arm has inertia, so the state includes velocity;
    - the observation has two more entries, the joint velocities ``qd / 10`` (rad/s ÷ 10),
      bounded only by ``OBSERVATION_BOUND`` (10 entries; the first 8 in ``[-1, 1]``);
    - episodes last 50 steps (Reach-v0: 30): with Brax's dt of 0.02 s and spring's torques, a
      half turn from rest to rest takes about 36 steps;
    - the end point is the simulated fingertip (Brax's ``x`` of the second link, offset 0.11 m),
      not forward kinematics of the joint angles (spring's joints are stiff springs, so they
      agree only approximately);
    - Brax's own reward (``-|tip - target| - |u|²`` in metres) is replaced, and the action cost
      is dropped, as in Reach-v0.
    """

    id = "BraxReach-v0"

    def __init__(
        self,
        *,
        backend: str | None = None,
        bins: Sequence[float] = (-1.0, -0.25, 0.0, 0.25, 1.0),
        mode: str = "one_at_a_time",
        max_steps_in_episode: int = 50,
        render_size: int = 128,
    ):
        super().__init__(
            backend=backend,
            bins=bins,
            mode=mode,
            max_steps_in_episode=max_steps_in_episode,
            render_size=render_size,
        )
        self.observation_size = 10

    @property
    def default_params(self) -> BraxReachParams:
        return BraxReachParams(max_steps_in_episode=self.max_steps_in_episode)

    def observation_space(self, params: BraxReachParams | None = None) -> Box:
        bound = np.array([1.0] * 8 + [OBSERVATION_BOUND] * 2, np.float32)
        return Box(-bound, bound, (self.observation_size,), jnp.float32)

    def check_params(self, params: BraxReachParams) -> None:
        super().check_params(params)
        reward_fn = np.asarray(params.reward_fn)
        if not (
            np.issubdtype(reward_fn.dtype, np.integer)
            and np.all((reward_fn >= 0) & (reward_fn < len(REWARD_FUNCTIONS)))
        ):
            raise ValueError(
                f"{self.name}: reward_fn={params.reward_fn!r} is out of range (expected an int "
                f"in [0, {len(REWARD_FUNCTIONS)}) or one of {REWARD_FUNCTIONS})"
            )
        if not np.all(np.asarray(params.success_radius) > 0):
            raise ValueError(
                f"{self.name}: success_radius={params.success_radius!r} is out of range "
                "(expected > 0)"
            )

    def _random_joints(self, key: jax.Array) -> jax.Array:
        """``θ0`` uniform in [-π, π), ``θ1`` in [-3, 3] (the elbow's range): float32 [2]."""
        u = jax.random.uniform(key, (2,), jnp.float32, -1.0, 1.0)
        return u * jnp.array([math.pi, REACHER_ELBOW_LIMIT], jnp.float32)

    def end_point(self, brax_state: BraxState) -> jax.Array:
        """The fingertip in units of the reach: float32 [2]."""
        return reacher_fingertip(brax_state.pipeline_state)[:2] / REACHER_REACH

    def reset_env(
        self, key: jax.Array, params: BraxReachParams
    ) -> tuple[jax.Array, BraxReachState]:
        key_target, key_joints = jax.random.split(key)
        target_joints = self._random_joints(key_target)
        absolute = jnp.cumsum(target_joints)
        lengths = jnp.asarray(REACHER_LINKS, jnp.float32)
        target_m = jnp.stack(
            [jnp.sum(lengths * jnp.cos(absolute)), jnp.sum(lengths * jnp.sin(absolute))]
        )
        joints = jnp.where(
            params.random_initial_joints, self._random_joints(key_joints), jnp.zeros(2)
        )
        # Brax's reacher q: the two arm joints, then the target's two slide joints.
        q = jnp.concatenate([joints, target_m])
        with quiet_brax_trace():
            pipeline_state = self.brax_env.pipeline_init(q, jnp.zeros_like(q))
        zero = jnp.zeros((), jnp.float32)
        brax_state = BraxState(
            pipeline_state=pipeline_state,
            obs=self.brax_env._get_obs(pipeline_state),  # Brax's obs, kept for Brax's step
            reward=zero,
            done=zero,
            metrics={"reward_dist": zero, "reward_ctrl": zero},
        )
        state = BraxReachState(
            brax_state=brax_state,
            target=target_m / REACHER_REACH,
            end_point=self.end_point(brax_state),
            time=jnp.int32(0),
        )
        return self.get_obs(state), state

    def step_env(
        self, key: jax.Array, state: BraxReachState, action: jax.Array, params: BraxReachParams
    ) -> tuple[jax.Array, BraxReachState, jax.Array, jax.Array, dict[str, Any]]:
        brax_state = self.brax_step(state.brax_state, self.continuous_action(action))
        end_point = self.end_point(brax_state)
        distance_before = jnp.sqrt(jnp.sum((state.end_point - state.target) ** 2))
        distance = jnp.sqrt(jnp.sum((end_point - state.target) ** 2))
        success = distance <= params.success_radius
        rewards = jnp.stack([-distance, distance_before - distance, success.astype(jnp.float32)])
        reward = rewards[jnp.asarray(params.reward_fn, jnp.int32)]
        terminated = jnp.logical_and(params.terminate_on_success, success)
        state = state.replace(brax_state=brax_state, end_point=end_point, time=state.time + 1)
        info = {"distance": distance, "success": success}
        return self.get_obs(state), state, reward, terminated, info

    def get_obs(self, state: BraxReachState) -> jax.Array:
        """``[cos θ (2), sin θ (2), target (2), end (2)]`` clipped to [-1, 1], ``qd / 10`` (2)."""
        pipeline_state = state.brax_state.pipeline_state
        theta = pipeline_state.q[:2]
        bounded = jnp.concatenate([jnp.cos(theta), jnp.sin(theta), state.target, state.end_point])
        velocity = pipeline_state.qd[:2] * VELOCITY_SCALE
        return jnp.concatenate([jnp.clip(bounded, -1.0, 1.0), velocity]).astype(jnp.float32)
