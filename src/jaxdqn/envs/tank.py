"""``Tank-v0``: the CHEG305 report's water-tank level controller (``docs/seed-systems.md``
§3): the level of a tank with a constant inflow and an on/off outlet valve, one step a minute,
a reward of 1 for every minute within ±2 m of a set point (``Tank`` gives the dynamics and the
choices the report leaves open)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState


@struct.dataclass
class TankState(EnvState):
    height: jax.Array
    set_point: jax.Array
    time: jax.Array


@struct.dataclass
class TankParams(EnvParams):
    area: float = 10.0
    inflow: float = 10.0
    outflow: float = 20.0
    band: float = 2.0
    height_max: float = 100.0
    init_low: int = 20
    init_high: int = 80
    set_point: float = -1.0  # < 0: drawn each episode from [init_low, init_high]
    torricelli: bool = False
    outlet_area: float = 1.0
    gravity: float = 9.8
    setpoint_change_step: int = -1  # < 0: no change
    setpoint_change_value: float = 55.0
    max_steps_in_episode: int = 1000


class Tank(Environment[TankState, TankParams]):
    """Water-tank level control; actions 0 = outlet closed, 1 = outlet open.

    Dynamics: ``dh/dt = (F_in - a * F_out) / A`` with ``A = 10 m²``, ``F_in = 10 m³/min``,
    ``F_out = 20 m³/min`` and the outlet valve ``a ∈ {0 closed, 1 open}`` (the action). One step
    is one minute. The right-hand side is constant over a step, so the report's ``odeint`` over
    ``[0, 1]`` is exactly ``h += (F_in - a F_out) / A``: +1 m closed, -1 m open.

    Choices the report leaves open, made here:

    - Set point and initial height are drawn uniformly from the integers ``[20, 80]`` (the
      report's ``random.randint(20, 80)``), independently, from the reset key of every episode.
      ``set_point`` >= 0 in the parameters fixes the set point instead.
    - Reward is +1 when ``set_point - band <= h <= set_point + band`` (``band = 2``) after the
      step, else 0. It is paid on every step including the 1000th; the report's code paid 0 on
      its last step (its time-limit branch skips the band test), so its maximum is 999.
    - The episode terminates when ``h <= 0`` or ``h >= 100`` and is truncated after
      ``max_steps_in_episode = 1000`` steps.
    - ``torricelli=True`` replaces the constant outflow by the report's commented-out
      ``a * A_out * sqrt(2 g h)`` (``A_out = 1``, ``g = 9.8``), integrated with RK4 over
      ``torricelli_substeps`` substeps per minute (the right-hand side is no longer constant).
    - ``setpoint_change_step = t`` (>= 0) changes the set point to ``setpoint_change_value`` when
      the episode's step counter reaches ``t``: the report's test uses ``t = 500``, value 55.

    All parameters are array leaves, so a sweep may vary any of them.

    Static options: ``torricelli_substeps`` (RK4 substeps per step for the Torricelli
    outflow) and ``render_size`` (frame height and width in pixels).
    """

    id = "Tank-v0"

    def __init__(self, torricelli_substeps: int = 10, render_size: tuple[int, int] = (96, 64)):
        if (
            isinstance(torricelli_substeps, bool)
            or not isinstance(torricelli_substeps, int | np.integer)
            or torricelli_substeps < 1
        ):
            raise ValueError(
                f"torricelli_substeps must be an int >= 1, got {torricelli_substeps!r}"
            )
        self.torricelli_substeps = int(torricelli_substeps)
        self.render_size = tuple(int(s) for s in render_size)

    @property
    def default_params(self) -> TankParams:
        return TankParams()

    @property
    def num_actions(self) -> int:
        return 2

    def observation_space(self, params: TankParams | None = None) -> Box:
        return Box(0.0, 100.0, (2,), jnp.float32)

    def check_params(self, params: TankParams) -> None:
        super().check_params(params)
        checks = {
            "area": np.all(np.asarray(params.area) > 0),
            "band": np.all(np.asarray(params.band) >= 0),
            "init_low": np.all(np.asarray(params.init_low) > 0),
            "init_high": np.all(
                (np.asarray(params.init_high) >= np.asarray(params.init_low))
                & (np.asarray(params.init_high) < np.asarray(params.height_max))
            ),
            "set_point": np.all(np.asarray(params.set_point) < np.asarray(params.height_max)),
            "outlet_area": np.all(np.asarray(params.outlet_area) >= 0),
            "gravity": np.all(np.asarray(params.gravity) >= 0),
        }
        for field, ok in checks.items():
            if not ok:
                raise ValueError(f"Tank-v0: {field}={getattr(params, field)!r} is out of range")

    def _flow_rate(self, height: jax.Array, valve: jax.Array, params: TankParams) -> jax.Array:
        outflow = jnp.where(
            params.torricelli,
            valve * params.outlet_area * jnp.sqrt(2.0 * params.gravity * jnp.maximum(height, 0.0)),
            valve * params.outflow,
        )
        return (params.inflow - outflow) / params.area

    def next_height(self, height: jax.Array, action: jax.Array, params: TankParams) -> jax.Array:
        """The level one minute later: exact for constant outflow, RK4 for Torricelli."""
        valve = jnp.asarray(action, jnp.float32)
        exact = height + (params.inflow - valve * params.outflow) / params.area
        dt = 1.0 / self.torricelli_substeps

        def rk4(h, _):
            k1 = self._flow_rate(h, valve, params)
            k2 = self._flow_rate(h + 0.5 * dt * k1, valve, params)
            k3 = self._flow_rate(h + 0.5 * dt * k2, valve, params)
            k4 = self._flow_rate(h + dt * k3, valve, params)
            return h + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

        torricelli, _ = jax.lax.scan(rk4, height, None, length=self.torricelli_substeps)
        return jnp.where(params.torricelli, torricelli, exact)

    def reset_env(self, key: jax.Array, params: TankParams) -> tuple[jax.Array, TankState]:
        key_height, key_set = jax.random.split(key)
        height = jax.random.randint(key_height, (), params.init_low, params.init_high + 1)
        drawn = jax.random.randint(key_set, (), params.init_low, params.init_high + 1)
        set_point = jnp.where(params.set_point >= 0, params.set_point, drawn)
        state = TankState(
            height=height.astype(jnp.float32),
            set_point=jnp.asarray(set_point, jnp.float32),
            time=jnp.int32(0),
        )
        return self.get_obs(state), state

    def step_env(
        self, key: jax.Array, state: TankState, action: jax.Array, params: TankParams
    ) -> tuple[jax.Array, TankState, jax.Array, jax.Array, dict[str, Any]]:
        height = self.next_height(state.height, action, params)
        time = state.time + 1
        set_point = jnp.where(
            time == params.setpoint_change_step,
            jnp.asarray(params.setpoint_change_value, jnp.float32),
            state.set_point,
        )
        terminated = jnp.logical_or(height <= 0.0, height >= params.height_max)
        in_band = jnp.abs(height - state.set_point) <= params.band
        reward = jnp.where(in_band & ~terminated, 1.0, 0.0)
        state = TankState(height=height, set_point=set_point, time=time)
        return self.get_obs(state), state, reward, terminated, {}

    def get_obs(self, state: TankState, params: TankParams | None = None) -> jax.Array:
        # Observations stay inside the declared Box even on the terminating step.
        return jnp.clip(jnp.stack([state.height, state.set_point]), 0.0, 100.0)

    def render(self, state: TankState, params: TankParams | None = None) -> jax.Array:
        """The tank in section: water up to the level, the set point and its band as lines."""
        params = self.default_params if params is None else params
        height_px, width_px = self.render_size
        rows = jnp.arange(height_px)[:, None]
        cols = jnp.arange(width_px)[None, :]
        scale = height_px / params.height_max
        level_row = height_px - state.height * scale
        water = (rows >= level_row) & (cols > 2) & (cols < width_px - 3)
        wall = (cols <= 2) | (cols >= width_px - 3) | (rows >= height_px - 2)

        def line(value):
            return jnp.abs(rows - (height_px - value * scale)) < 0.75

        set_line = line(state.set_point)
        band_line = line(state.set_point + params.band) | line(state.set_point - params.band)
        frame = jnp.full((height_px, width_px, 3), 255, jnp.uint8)
        frame = jnp.where(water[..., None], jnp.array([70, 130, 220], jnp.uint8), frame)
        frame = jnp.where(band_line[..., None], jnp.array([220, 40, 40], jnp.uint8), frame)
        frame = jnp.where(set_line[..., None], jnp.array([40, 200, 60], jnp.uint8), frame)
        frame = jnp.where(wall[..., None], jnp.array([60, 60, 60], jnp.uint8), frame)
        return frame
