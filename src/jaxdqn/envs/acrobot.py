"""``Acrobot-v1``: a pure-JAX port of Gymnasium's Acrobot (``docs/seed-systems.md`` §5): two
links hang from a pivot, a torque of -1, 0 or +1 drives the joint between them, and an episode
of at most 500 steps at -1 each ends when the free end swings a link's length above the pivot;
the transition is Gymnasium's, term by term (``Acrobot`` gives it, its precision and its
speed)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState, frame_size

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@struct.dataclass
class AcrobotState(EnvState):
    """Joint angles (rad) and angular velocities (rad/s); ``joint_angle2`` is relative to link 1."""

    joint_angle1: jax.Array
    joint_angle2: jax.Array
    velocity_1: jax.Array
    velocity_2: jax.Array
    time: jax.Array

    @classmethod
    def from_raw(cls, raw: Any, time: Any = 0) -> AcrobotState:
        """A state from Gymnasium's layout ``raw[..., 4] = [θ1, θ2, dθ1, dθ2]``.

        The dtype is kept where JAX allows it: a float64 ``raw`` becomes float32 unless x64
        mode is on.
        """
        raw = jnp.asarray(raw)
        if raw.shape[-1:] != (4,):
            raise ValueError(f"AcrobotState.from_raw: raw must end in 4 values, got {raw.shape}")
        return cls(
            joint_angle1=raw[..., 0],
            joint_angle2=raw[..., 1],
            velocity_1=raw[..., 2],
            velocity_2=raw[..., 3],
            time=jnp.broadcast_to(jnp.asarray(time, jnp.int32), raw.shape[:-1]),
        )

    def raw(self) -> jax.Array:
        """Gymnasium's layout ``[..., 4] = [θ1, θ2, dθ1, dθ2]``."""
        return jnp.stack(
            [self.joint_angle1, self.joint_angle2, self.velocity_1, self.velocity_2], axis=-1
        )


@struct.dataclass
class AcrobotParams(EnvParams):
    """Gymnasium's constants; every field is an array leaf and may vary across a sweep."""

    available_torque: jax.Array = dataclasses.field(
        default_factory=lambda: np.array([-1.0, 0.0, 1.0], np.float32)
    )
    dt: float = 0.2
    link_length_1: float = 1.0
    link_length_2: float = 1.0  # only drawn: the dynamics do not depend on it
    link_mass_1: float = 1.0
    link_mass_2: float = 1.0
    link_com_pos_1: float = 0.5
    link_com_pos_2: float = 0.5
    link_moi: float = 1.0
    gravity: float = 9.8
    max_vel_1: float = 4 * _PI
    max_vel_2: float = 9 * _PI
    torque_noise_max: float = 0.0  # > 0: uniform noise in [-max, max] added to the torque
    reset_low: float = -0.1
    reset_high: float = 0.1
    max_steps_in_episode: int = 500


class Acrobot(Environment[AcrobotState, AcrobotParams]):
    """Gymnasium's ``Acrobot-v1`` in pure JAX; actions 0, 1, 2 apply torque -1, 0, +1.

    The episode terminates when the free end rises above the pivot by more than one link
    length, ``-cos(θ1) - cos(θ1 + θ2) > 1``, with reward 0; every other step pays -1. Episodes
    are truncated after 500 steps.

    The transition is Gymnasium's (``gymnasium/envs/classic_control/acrobot.py``), term by term:
    the book dynamics (or the NeurIPS paper's with ``book_or_nips="nips"``), one classical RK4
    step over ``dt = 0.2`` exactly as Gymnasium's ``rk4`` takes it, the angles wrapped into
    ``[-π, π]``, the velocities clipped to ``±4π`` and ``±9π``, and the reset drawn uniformly
    from ``[-0.1, 0.1]^4``. The observation is ``float32 [cos θ1, sin θ1, cos θ2, sin θ2, dθ1,
    dθ2]``.

    Precision. The dynamics run in the dtype of the state: ``float32`` by default, ``float64``
    when JAX's x64 mode is on (``with jax.enable_x64(True):``; the reset then draws a float64
    state, and the observation is still float32). Gymnasium integrates in float64, and at high
    joint velocities its single RK4 step over ``dt = 0.2`` is badly conditioned: a rounding of
    1e-7 inside the step can move the next velocity by 1e-3. So (``tests/envs/test_acrobot.py``
    checks each):

    - in float64 the observations match Gymnasium's to 1e-5 on every state;
    - in float32 they match to 1e-5 on every state with ``|dθ2| <= 3π``, whatever the angles
      and ``dθ1``, and on every state a random policy visits; over the whole state space a few
      percent of transitions miss 1e-5, all at ``|dθ2| > 3π``, fewer than Gymnasium's own code
      computed in float32 misses.

    Speed. The step computes the dynamics on per-environment scalars (no array per RK4 stage,
    the equations' constants once per step, ``sin θ1`` for Gymnasium's ``cos(θ1 - π/2)``), and
    builds the observation with one concatenate; it skips the torque-noise draw when the noise
    is off. ``benchmarks/env_throughput.py`` compares it with gymnax's Acrobot.

    The raw state ``[θ1, θ2, dθ1, dθ2]`` is Gymnasium's ``env.unwrapped.state``:
    ``AcrobotState.from_raw(raw)`` builds a state from it and ``state.raw()`` returns it. The
    field names are gymnax's, so code written for gymnax's Acrobot state reads this one.

    Static options: ``book_or_nips`` (``"book"``, Gymnasium's default, or ``"nips"``, the
    paper's equations without the ``dθ1² sin θ2`` term) and ``render_size`` (frame height and
    width in pixels).
    """

    id = "Acrobot-v1"

    def __init__(self, book_or_nips: str = "book", render_size: tuple[int, int] = (128, 128)):
        if book_or_nips not in ("book", "nips"):
            raise ValueError(f"book_or_nips must be 'book' or 'nips', got {book_or_nips!r}")
        self.book_or_nips = book_or_nips
        self.render_size = frame_size(render_size)

    @property
    def default_params(self) -> AcrobotParams:
        return AcrobotParams()

    @property
    def num_actions(self) -> int:
        return 3

    def observation_space(self, params: AcrobotParams | None = None) -> Box:
        """Gymnasium's bounds; for swept parameters, the widest velocity bounds of the sweep."""
        params = self.default_params if params is None else params
        max_vel_1, max_vel_2 = (np.max(np.asarray(v)) for v in (params.max_vel_1, params.max_vel_2))
        high = np.array([1.0, 1.0, 1.0, 1.0, max_vel_1, max_vel_2], np.float32)
        return Box(-high, high, (6,), jnp.float32)

    def check_params(self, params: AcrobotParams) -> None:
        super().check_params(params)
        torque = np.asarray(params.available_torque)
        if torque.shape[-1:] != (3,):
            raise ValueError(
                f"Acrobot-v1: available_torque must hold 3 torques, got shape {torque.shape}"
            )
        positive = (
            "dt",
            "link_length_1",
            "link_length_2",
            "link_mass_1",
            "link_mass_2",
            "link_com_pos_1",
            "link_com_pos_2",
            "link_moi",
            "max_vel_1",
            "max_vel_2",
        )
        for field in positive:
            if not np.all(np.asarray(getattr(params, field)) > 0):
                raise ValueError(f"Acrobot-v1: {field} must be > 0, got {getattr(params, field)!r}")
        if not np.all(np.asarray(params.torque_noise_max) >= 0):
            raise ValueError(
                f"Acrobot-v1: torque_noise_max must be >= 0, got {params.torque_noise_max!r}"
            )
        if not np.all(np.asarray(params.reset_low) <= np.asarray(params.reset_high)):
            raise ValueError(
                f"Acrobot-v1: reset_low={params.reset_low!r} must be <= reset_high={params.reset_high!r}"
            )

    def reset_env(self, key: jax.Array, params: AcrobotParams) -> tuple[jax.Array, AcrobotState]:
        # dtype=float: float32, or float64 in x64 mode (then the whole step runs in float64).
        raw = jax.random.uniform(
            key, (4,), dtype=float, minval=params.reset_low, maxval=params.reset_high
        )
        state = AcrobotState.from_raw(raw)
        return self.get_obs(state), state

    def step_env(
        self, key: jax.Array, state: AcrobotState, action: jax.Array, params: AcrobotParams
    ) -> tuple[jax.Array, AcrobotState, jax.Array, jax.Array, dict[str, Any]]:
        dtype = jnp.result_type(state.velocity_1)
        torques = jnp.asarray(params.available_torque, dtype)
        # A select chain, not a gather: cheaper under vmap.
        torque = jnp.where(
            action == 0, torques[..., 0], jnp.where(action == 1, torques[..., 1], torques[..., 2])
        )
        # The noise draw is skipped, not multiplied by zero, when the (unbatched) limit is 0.
        torque = torque + jax.lax.cond(
            jnp.any(params.torque_noise_max > 0),
            lambda: jax.random.uniform(
                key, (), dtype, -params.torque_noise_max, params.torque_noise_max
            ),
            lambda: jnp.zeros((), dtype),
        )
        theta1, theta2, dtheta1, dtheta2 = self.rk4(
            state.joint_angle1,
            state.joint_angle2,
            state.velocity_1,
            state.velocity_2,
            torque,
            params,
        )
        state = AcrobotState(
            joint_angle1=_wrap_angle(theta1),
            joint_angle2=_wrap_angle(theta2),
            velocity_1=jnp.clip(dtheta1, -params.max_vel_1, params.max_vel_1),
            velocity_2=jnp.clip(dtheta2, -params.max_vel_2, params.max_vel_2),
            time=state.time + 1,
        )
        terminated = self.is_terminated(state, params)
        reward = jnp.where(terminated, 0.0, -1.0)
        obs = self.get_obs(state, params)
        return obs, state, reward, terminated, {}

    def is_terminated(self, state: AcrobotState, params: AcrobotParams | None = None) -> jax.Array:
        """Gymnasium's ``_terminal``: the tip is above the pivot by more than one link."""
        return -jnp.cos(state.joint_angle1) - jnp.cos(state.joint_angle1 + state.joint_angle2) > 1.0

    def get_obs(self, state: AcrobotState, params: AcrobotParams | None = None) -> jax.Array:
        """``float32 [..., 6] = [cos θ1, sin θ1, cos θ2, sin θ2, dθ1, dθ2]``."""
        return _observation(
            jnp.cos(state.joint_angle1),
            jnp.sin(state.joint_angle1),
            jnp.cos(state.joint_angle2),
            jnp.sin(state.joint_angle2),
            state.velocity_1,
            state.velocity_2,
        )

    def rk4(
        self,
        theta1: jax.Array,
        theta2: jax.Array,
        dtheta1: jax.Array,
        dtheta2: jax.Array,
        torque: jax.Array,
        params: AcrobotParams,
    ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """One RK4 step over ``params.dt``, before wrapping and clipping (Gymnasium's ``rk4``).

        Everything is a scalar per environment: no array is built per stage, and the
        constants of the equations are computed once per step.
        """
        m1, m2 = params.link_mass_1, params.link_mass_2
        l1, lc1, lc2 = params.link_length_1, params.link_com_pos_1, params.link_com_pos_2
        inertia, g = params.link_moi, params.gravity
        m2_l1_lc2 = m2 * l1 * lc2
        d1_const = m1 * lc1**2 + m2 * (l1**2 + lc2**2) + 2.0 * inertia
        d2_const = m2 * lc2**2 + inertia
        gravity1 = (m1 * lc1 + m2 * l1) * g
        gravity2 = m2 * lc2 * g
        book = self.book_or_nips == "book"

        def derivatives(t1, t2, w1, w2):
            cos2, sin2 = jnp.cos(t2), jnp.sin(t2)
            d1 = d1_const + 2.0 * m2_l1_lc2 * cos2
            d2 = d2_const + m2_l1_lc2 * cos2
            # Gymnasium's cos(θ1 + θ2 - π/2) and cos(θ1 - π/2), as the sines they are.
            phi2 = gravity2 * jnp.sin(t1 + t2)
            phi1 = -m2_l1_lc2 * sin2 * (w2 * w2 + 2.0 * w2 * w1) + gravity1 * jnp.sin(t1) + phi2
            numerator = torque + d2 / d1 * phi1 - phi2
            if book:
                numerator = numerator - m2_l1_lc2 * w1 * w1 * sin2
            ddt2 = numerator / (d2_const - d2 * d2 / d1)
            ddt1 = -(d2 * ddt2 + phi1) / d1
            return w1, w2, ddt1, ddt2

        dt = params.dt
        half = dt / 2.0
        y = (theta1, theta2, dtheta1, dtheta2)
        k1 = derivatives(*y)
        k2 = derivatives(*(yi + half * ki for yi, ki in zip(y, k1, strict=True)))
        k3 = derivatives(*(yi + half * ki for yi, ki in zip(y, k2, strict=True)))
        k4 = derivatives(*(yi + dt * ki for yi, ki in zip(y, k3, strict=True)))
        return tuple(
            yi + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d)
            for yi, a, b, c, d in zip(y, k1, k2, k3, k4, strict=True)
        )

    def render(self, state: AcrobotState, params: AcrobotParams | None = None) -> jax.Array:
        """Gymnasium's picture: two cyan links, yellow joints, the target height as a line."""
        params = self.default_params if params is None else params
        height_px, width_px = self.render_size
        reach = params.link_length_1 + params.link_length_2 + 0.2
        scale = min(height_px, width_px) / (2.0 * reach)
        # World coordinates of each pixel centre, y up, the pivot at the centre of the frame.
        x = (jnp.arange(width_px)[None, :] + 0.5 - width_px / 2.0) / scale
        y = (height_px / 2.0 - jnp.arange(height_px)[:, None] - 0.5) / scale
        theta1 = state.joint_angle1.astype(jnp.float32)
        theta12 = theta1 + state.joint_angle2.astype(jnp.float32)
        elbow_x = params.link_length_1 * jnp.sin(theta1)
        elbow_y = -params.link_length_1 * jnp.cos(theta1)
        tip_x = elbow_x + params.link_length_2 * jnp.sin(theta12)
        tip_y = elbow_y - params.link_length_2 * jnp.cos(theta12)
        half_width = 0.1
        link1 = _segment_distance(x, y, 0.0, 0.0, elbow_x, elbow_y) <= half_width
        link2 = _segment_distance(x, y, elbow_x, elbow_y, tip_x, tip_y) <= half_width
        joints = ((x**2 + y**2) <= half_width**2) | (
            ((x - elbow_x) ** 2 + (y - elbow_y) ** 2) <= half_width**2
        )
        target = (jnp.abs(y - 1.0) * scale < 0.5) & (jnp.abs(x) <= reach)
        frame = jnp.full((height_px, width_px, 3), 255, jnp.uint8)
        frame = jnp.where(target[..., None], jnp.array([0, 0, 0], jnp.uint8), frame)
        frame = jnp.where((link1 | link2)[..., None], jnp.array([0, 204, 204], jnp.uint8), frame)
        frame = jnp.where(joints[..., None], jnp.array([204, 204, 0], jnp.uint8), frame)
        return frame


def _observation(*values: jax.Array) -> jax.Array:
    """The values as ``float32 [..., 6]``.

    For the scalars of one environment (inside ``vmap``) this is ``jnp.array``, which
    lowers to one fusible concatenate; ``jnp.stack`` would add a transpose to every vmapped
    step.
    """
    if all(jnp.ndim(v) == 0 for v in values):
        return jnp.array(values, dtype=jnp.float32)
    return jnp.stack(values, axis=-1).astype(jnp.float32)


def _wrap_angle(angle: jax.Array) -> jax.Array:
    """Gymnasium's ``wrap(x, -π, π)``; an angle already inside is returned untouched."""
    wrapped = angle - _TWO_PI * jnp.floor((angle + _PI) / _TWO_PI)
    return jnp.where(jnp.abs(angle) > _PI, wrapped, angle)


def _segment_distance(
    x: jax.Array, y: jax.Array, x0: Any, y0: Any, x1: jax.Array, y1: jax.Array
) -> jax.Array:
    """Distance from each point ``(x, y)`` to the segment ``(x0, y0)-(x1, y1)``."""
    dx, dy = x1 - x0, y1 - y0
    t = jnp.clip(((x - x0) * dx + (y - y0) * dy) / jnp.maximum(dx * dx + dy * dy, 1e-12), 0.0, 1.0)
    return jnp.sqrt((x - x0 - t * dx) ** 2 + (y - y0 - t * dy) ** 2)
