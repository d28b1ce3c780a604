"""``MountainCar-v0``: a pure-JAX port of Gymnasium's MountainCar: an underpowered car in a
valley, pushed left, not at all, or right, -1 for every step of an episode of at most 200 that
ends on the right hilltop (position ≥ 0.5); the transition is Gymnasium's, term by term
(``MountainCar`` gives it, its precision, and what gymnax's port does differently)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState, frame_size


@struct.dataclass
class MountainCarState(EnvState):
    """The car's position along the x-axis and its velocity (per step)."""

    position: jax.Array
    velocity: jax.Array
    time: jax.Array

    @classmethod
    def from_raw(cls, raw: Any, time: Any = 0) -> MountainCarState:
        """A state from Gymnasium's layout ``raw[..., 2] = [position, velocity]`` (float64
        becomes float32 unless JAX's x64 mode is on)."""
        raw = jnp.asarray(raw)
        if raw.shape[-1:] != (2,):
            raise ValueError(
                f"MountainCarState.from_raw: raw must end in 2 values, got {raw.shape}"
            )
        return cls(
            position=raw[..., 0],
            velocity=raw[..., 1],
            time=jnp.broadcast_to(jnp.asarray(time, jnp.int32), raw.shape[:-1]),
        )

    def raw(self) -> jax.Array:
        """Gymnasium's layout ``[..., 2] = [position, velocity]`` (its ``env.unwrapped.state``)."""
        return jnp.stack([self.position, self.velocity], axis=-1)


@struct.dataclass
class MountainCarParams(EnvParams):
    """Gymnasium 1.3.0's constants under its names (``MountainCarEnv.__init__`` in
    ``gymnasium/envs/classic_control/mountain_car.py``, unless said); every field is an array
    leaf and may vary across a sweep."""

    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.5
    goal_velocity: float = 0.0  # MountainCarEnv(goal_velocity=0)
    force: float = 0.001
    gravity: float = 0.0025
    reset_low: float = -0.6  # reset(): position uniform in [low, high], velocity 0
    reset_high: float = -0.4
    max_steps_in_episode: int = 200  # gymnasium/envs/__init__.py: max_episode_steps=200


class MountainCar(Environment[MountainCarState, MountainCarParams]):
    """Gymnasium's ``MountainCar-v0`` in pure JAX; actions 0, 1, 2 accelerate left, not, right.

    The transition is Gymnasium's ``MountainCarEnv.step``, term by term and in its order of
    operations: ``velocity += (action - 1) * force + cos(3 * position) * (-gravity)``, clipped
    to ``±max_speed``; ``position += velocity``, clipped to ``[min_position, max_position]``;
    the left wall is inelastic (a car clipped to ``min_position`` while moving left stops: its
    velocity becomes 0; the right end has no such rule, as in Gymnasium, since the goal lies
    before it). The episode terminates when ``position >= goal_position`` and ``velocity >=
    goal_velocity``; every step pays -1. Episodes are truncated after 200 steps; the reset
    draws the position uniformly from ``[-0.6, -0.4]`` with velocity 0. The observation is
    ``float32 [position, velocity]`` in ``[-1.2, 0.6] × [-0.07, 0.07]``.

    Precision. The step runs in the dtype of the state: float32 by default, float64 in JAX's
    x64 mode (``with jax.enable_x64(True):``, where the reset draws a float64 state; the
    observation is float32 either way). ``tests/envs/test_classic_control.py`` measures it:

    - in float64 the next state is Gymnasium's to 1e-12 (measured: bitwise, on XLA's CPU),
      and the observation, reward and ``terminated`` are equal;
    - in float32 each variable is within ``4·ε₃₂·(1 + |value|)`` of Gymnasium's float64
      result (measured: 0.26 of ``ε₃₂·(1 + |value|)``), and ``terminated`` is Gymnasium's
      except where its float64 state lies within that distance of the goal or the wall.

    gymnax's ``MountainCar-v0`` (gymnax 1.1.0) computes ``(velocity + (action - 1) * force) -
    cos(3 * position) * gravity``, another order of the same sum, which in float64 is off
    Gymnasium's by an ulp on about one transition in seven; and it stops the car at the wall
    by multiplying by 0, which leaves ``-0.0`` where Gymnasium has ``0``. It returns float64
    observations in x64 mode.

    The raw state ``[position, velocity]`` is Gymnasium's ``env.unwrapped.state``:
    ``MountainCarState.from_raw(raw)`` builds a state from it and ``state.raw()`` returns it;
    the field names are gymnax's. Static option: ``render_size`` (frame height and width in
    pixels).
    """

    id = "MountainCar-v0"
    render_fps = 30  # Gymnasium's metadata

    def __init__(self, render_size: tuple[int, int] = (128, 192)):
        self.render_size = frame_size(render_size)

    @property
    def default_params(self) -> MountainCarParams:
        return MountainCarParams()

    @property
    def num_actions(self) -> int:
        return 3

    def observation_space(self, params: MountainCarParams | None = None) -> Box:
        """Gymnasium's bounds; for swept parameters, the widest bounds of the sweep."""
        params = self.default_params if params is None else params
        max_speed = np.max(np.asarray(params.max_speed))
        low = np.array([np.min(np.asarray(params.min_position)), -max_speed], np.float32)
        high = np.array([np.max(np.asarray(params.max_position)), max_speed], np.float32)
        return Box(low, high, (2,), jnp.float32)

    def check_params(self, params: MountainCarParams) -> None:
        super().check_params(params)
        if not np.all(np.asarray(params.max_speed) > 0):
            raise ValueError(f"MountainCar-v0: max_speed must be > 0, got {params.max_speed!r}")
        for low, high in (("min_position", "max_position"), ("reset_low", "reset_high")):
            if not np.all(np.asarray(getattr(params, low)) <= np.asarray(getattr(params, high))):
                raise ValueError(
                    f"MountainCar-v0: {low}={getattr(params, low)!r} must be <= "
                    f"{high}={getattr(params, high)!r}"
                )

    def reset_env(
        self, key: jax.Array, params: MountainCarParams
    ) -> tuple[jax.Array, MountainCarState]:
        # dtype=float: float32, or float64 in x64 mode (then the whole step runs in float64).
        position = jax.random.uniform(
            key, (), dtype=float, minval=params.reset_low, maxval=params.reset_high
        )
        state = MountainCarState(
            position=position, velocity=jnp.zeros_like(position), time=jnp.int32(0)
        )
        return self.get_obs(state), state

    def step_env(
        self,
        key: jax.Array,
        state: MountainCarState,
        action: jax.Array,
        params: MountainCarParams,
    ) -> tuple[jax.Array, MountainCarState, jax.Array, jax.Array, dict[str, Any]]:
        dtype = jnp.result_type(state.position)
        position, velocity = state.position, state.velocity
        # Gymnasium's `velocity += a + b`: the two terms are summed first.
        velocity = velocity + (
            (action - 1) * params.force + jnp.cos(3 * position) * (-params.gravity)
        )
        velocity = jnp.clip(velocity, -params.max_speed, params.max_speed)
        position = jnp.clip(position + velocity, params.min_position, params.max_position)
        at_wall = (position == params.min_position) & (velocity < 0)
        velocity = jnp.where(at_wall, jnp.zeros((), dtype), velocity)
        state = MountainCarState(
            position=position.astype(dtype), velocity=velocity.astype(dtype), time=state.time + 1
        )
        terminated = self.is_terminated(state, params)
        return self.get_obs(state), state, jnp.float32(-1.0), terminated, {}

    def is_terminated(self, state: MountainCarState, params: MountainCarParams) -> jax.Array:
        """Gymnasium's test: at or past the goal, moving right at ``goal_velocity`` or faster."""
        return (state.position >= params.goal_position) & (state.velocity >= params.goal_velocity)

    def get_obs(
        self, state: MountainCarState, params: MountainCarParams | None = None
    ) -> jax.Array:
        """``float32 [..., 2] = [position, velocity]``: Gymnasium's ``np.array(state, np.float32)``."""
        values = (state.position, state.velocity)
        if all(jnp.ndim(v) == 0 for v in values):
            return jnp.array(values, dtype=jnp.float32)  # one fusible concatenate under vmap
        return jnp.stack(values, axis=-1).astype(jnp.float32)

    def render(self, state: MountainCarState, params: MountainCarParams | None = None) -> jax.Array:
        """Gymnasium's picture, scaled: the hill ``0.45 sin(3x) + 0.55``, a black car tilted
        by ``cos(3x)`` radians (as Gymnasium tilts it), and the yellow flag at the goal."""
        params = self.default_params if params is None else params
        height_px, width_px = self.render_size
        scale = width_px / (params.max_position - params.min_position)  # pixels per unit
        px = (jnp.arange(width_px)[None, :] + 0.5) / scale + params.min_position
        py = (height_px - jnp.arange(height_px)[:, None] - 0.5) / scale
        hill = jnp.abs(py - _height(px)) * scale < 1.0
        position = state.position.astype(jnp.float32)
        # Gymnasium's car: 40 x 20 of 600 pixels, 10 pixels of clearance, turned by cos(3x).
        unit = 1.0 / 600.0 * width_px / scale
        angle = jnp.cos(3.0 * position)
        base_x, base_y = position, _height(position) + 10.0 * unit
        along = (px - base_x) * jnp.cos(angle) + (py - base_y) * jnp.sin(angle)
        up = -(px - base_x) * jnp.sin(angle) + (py - base_y) * jnp.cos(angle)
        car = (jnp.abs(along) <= 20.0 * unit) & (up >= 0.0) & (up <= 20.0 * unit)
        flag_x, flag_y = params.goal_position, _height(params.goal_position)
        pole = (jnp.abs(px - flag_x) * scale < 0.5) & (py >= flag_y) & (py <= flag_y + 50.0 * unit)
        # The pennant: from the pole's top 10 pixels down, 25 pixels to the right.
        dx, dy = (px - flag_x) / unit, (py - flag_y) / unit - 45.0
        pennant = (dx >= 0.0) & (dx <= 25.0) & (jnp.abs(dy) <= 5.0 * (1.0 - dx / 25.0))
        frame = jnp.full((height_px, width_px, 3), 255, jnp.uint8)
        frame = jnp.where((hill | car | pole)[..., None], jnp.array([0, 0, 0], jnp.uint8), frame)
        frame = jnp.where(pennant[..., None], jnp.array([204, 204, 0], jnp.uint8), frame)
        return frame


def _height(x: Any) -> Any:
    """Gymnasium's ``_height``: the valley's profile."""
    return jnp.sin(3.0 * x) * 0.45 + 0.55
