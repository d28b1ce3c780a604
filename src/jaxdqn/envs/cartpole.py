"""``CartPole-v1``: a pure-JAX port of Gymnasium's CartPole: a pole hinged on a cart that a
force of ±10 N pushes left or right along a track, +1 for every step of an episode of at most
500 that ends when the pole leans past 12° or the cart leaves ±2.4; the transition is
Gymnasium's, term by term (``CartPole`` gives it, its precision, and what gymnax's port does
differently)."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState, frame_size

#: Gymnasium's ``theta_threshold_radians``, written as it writes it: 12°.
_THETA_THRESHOLD_RADIANS = 12 * 2 * math.pi / 360
_INTEGRATORS = ("euler", "semi-implicit")


@struct.dataclass
class CartPoleState(EnvState):
    """Cart position (m) and velocity (m/s), pole angle (rad, 0 upright) and angular velocity."""

    x: jax.Array
    x_dot: jax.Array
    theta: jax.Array
    theta_dot: jax.Array
    time: jax.Array

    @classmethod
    def from_raw(cls, raw: Any, time: Any = 0) -> CartPoleState:
        """A state from Gymnasium's layout ``raw[..., 4] = [x, ẋ, θ, θ̇]`` (float64 becomes
        float32 unless JAX's x64 mode is on)."""
        raw = jnp.asarray(raw)
        if raw.shape[-1:] != (4,):
            raise ValueError(f"CartPoleState.from_raw: raw must end in 4 values, got {raw.shape}")
        return cls(
            x=raw[..., 0],
            x_dot=raw[..., 1],
            theta=raw[..., 2],
            theta_dot=raw[..., 3],
            time=jnp.broadcast_to(jnp.asarray(time, jnp.int32), raw.shape[:-1]),
        )

    def raw(self) -> jax.Array:
        """Gymnasium's layout ``[..., 4] = [x, ẋ, θ, θ̇]`` (its ``env.unwrapped.state``)."""
        return jnp.stack([self.x, self.x_dot, self.theta, self.theta_dot], axis=-1)


@struct.dataclass
class CartPoleParams(EnvParams):
    """Gymnasium 1.3.0's constants under its names (``CartPoleEnv.__init__`` in
    ``gymnasium/envs/classic_control/cartpole.py``, unless said); every field is an array leaf
    and may vary across a sweep. ``total_mass`` and ``polemass_length`` are derived in the
    step, as Gymnasium derives them, so changing a mass or the length changes them too."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5  # half the pole's length, as in Gymnasium
    force_mag: float = 10.0
    tau: float = 0.02  # seconds between state updates
    theta_threshold_radians: float = _THETA_THRESHOLD_RADIANS
    x_threshold: float = 2.4
    #: ``CartPoleEnv(sutton_barto_reward=True)``: 0 per step, -1 on the terminating one.
    sutton_barto_reward: bool = False
    reset_low: float = -0.05  # reset(): uniform in [low, high] on all four variables
    reset_high: float = 0.05
    max_steps_in_episode: int = 500  # gymnasium/envs/__init__.py: max_episode_steps=500


class CartPole(Environment[CartPoleState, CartPoleParams]):
    """Gymnasium's ``CartPole-v1`` in pure JAX; action 0 pushes the cart left, 1 right.

    The transition is Gymnasium's ``CartPoleEnv.step``, term by term and in its order of
    operations: the force ``±force_mag``, ``temp``, ``thetaacc`` and ``xacc`` of Florian's
    equations, then one explicit Euler step over ``tau = 0.02`` (Gymnasium's default
    ``kinematics_integrator="euler"``: positions move by the old velocities), or the
    semi-implicit one with ``kinematics_integrator="semi-implicit"`` (Gymnasium's ``else``
    branch). The episode terminates when the new state has ``|x| > 2.4`` or ``|θ| > 12°``; the
    reward is 1 on every step, the terminating one included (``sutton_barto_reward``: 0, and -1
    on the terminating step). Episodes are truncated after 500 steps; the reset draws all four
    variables uniformly from ``[-0.05, 0.05]``. The observation is ``float32 [x, ẋ, θ, θ̇]``,
    bounded by ``±4.8`` and ``±24°`` (twice the thresholds) and unbounded in the velocities, as
    Gymnasium's ``observation_space``.

    Gymnasium's ``steps_beyond_terminated`` has no counterpart: ``step`` resets when the
    episode terminates, so no episode steps on from a terminal state. ``step_env`` from a
    terminal state built by hand pays what Gymnasium's first step from it pays (1; with
    ``sutton_barto_reward``, -1 or 0), not what it pays for the undefined steps after a
    termination (0, or -1).

    Precision. The step runs in the dtype of the state: float32 by default, float64 in JAX's
    x64 mode (``with jax.enable_x64(True):``, where the reset draws a float64 state; the
    observation is float32 either way). ``tests/envs/test_classic_control.py`` measures it:

    - in float64 the next state is Gymnasium's to 1e-12 (measured: 9e-16, the last bit of
      the terms summed; not bitwise: under ``vmap`` XLA turns the division by an unbatched
      mass into a multiplication by its reciprocal, and fuses multiply-adds into FMAs), and
      the observation, reward and ``terminated`` are equal;
    - in float32 each variable is within ``4·ε₃₂·(1 + |value|)`` of Gymnasium's float64
      result (measured: 0.75 of ``ε₃₂·(1 + |value|)``, a few float32 roundings of the same
      arithmetic), and the reward and ``terminated`` are Gymnasium's except where its float64
      state lies within that distance of a threshold.

    gymnax's ``CartPole-v1`` (gymnax 1.1.0) computes the same dynamics, but pays 0 for a step
    from a terminal state, declares the velocities' bounds as ``±3.4e38`` instead of ``±inf``,
    returns float64 observations in x64 mode, has no semi-implicit integrator or
    ``sutton_barto_reward``, and keeps ``total_mass`` and ``polemass_length`` as separate
    parameters that do not follow the masses.

    The raw state ``[x, ẋ, θ, θ̇]`` is Gymnasium's ``env.unwrapped.state``:
    ``CartPoleState.from_raw(raw)`` builds a state from it and ``state.raw()`` returns it; the
    field names are gymnax's. Static options: ``kinematics_integrator`` and ``render_size``
    (frame height and width in pixels).
    """

    id = "CartPole-v1"
    render_fps = 50  # Gymnasium's metadata

    def __init__(
        self, kinematics_integrator: str = "euler", render_size: tuple[int, int] = (128, 192)
    ):
        if kinematics_integrator not in _INTEGRATORS:
            raise ValueError(
                f"kinematics_integrator must be 'euler' or 'semi-implicit', "
                f"got {kinematics_integrator!r}"
            )
        self.kinematics_integrator = kinematics_integrator
        self.render_size = frame_size(render_size)

    @property
    def default_params(self) -> CartPoleParams:
        return CartPoleParams()

    @property
    def num_actions(self) -> int:
        return 2

    def observation_space(self, params: CartPoleParams | None = None) -> Box:
        """Gymnasium's bounds; for swept parameters, the widest bounds of the sweep."""
        params = self.default_params if params is None else params
        x_high = np.max(np.asarray(params.x_threshold)) * 2
        theta_high = np.max(np.asarray(params.theta_threshold_radians)) * 2
        high = np.array([x_high, np.inf, theta_high, np.inf], np.float32)
        return Box(-high, high, (4,), jnp.float32)

    def check_params(self, params: CartPoleParams) -> None:
        super().check_params(params)
        positive = (
            "masscart",
            "masspole",
            "length",
            "tau",
            "theta_threshold_radians",
            "x_threshold",
        )
        for field in positive:
            if not np.all(np.asarray(getattr(params, field)) > 0):
                raise ValueError(
                    f"CartPole-v1: {field} must be > 0, got {getattr(params, field)!r}"
                )
        if not np.all(np.asarray(params.reset_low) <= np.asarray(params.reset_high)):
            raise ValueError(
                f"CartPole-v1: reset_low={params.reset_low!r} must be <= "
                f"reset_high={params.reset_high!r}"
            )

    def reset_env(self, key: jax.Array, params: CartPoleParams) -> tuple[jax.Array, CartPoleState]:
        # dtype=float: float32, or float64 in x64 mode (then the whole step runs in float64).
        raw = jax.random.uniform(
            key, (4,), dtype=float, minval=params.reset_low, maxval=params.reset_high
        )
        state = CartPoleState.from_raw(raw)
        return self.get_obs(state), state

    def step_env(
        self, key: jax.Array, state: CartPoleState, action: jax.Array, params: CartPoleParams
    ) -> tuple[jax.Array, CartPoleState, jax.Array, jax.Array, dict[str, Any]]:
        dtype = jnp.result_type(state.x)
        x, x_dot, theta, theta_dot = state.x, state.x_dot, state.theta, state.theta_dot
        force = jnp.where(action == 1, params.force_mag, -params.force_mag)
        costheta, sintheta = jnp.cos(theta), jnp.sin(theta)
        total_mass = params.masspole + params.masscart
        polemass_length = params.masspole * params.length
        temp = (force + polemass_length * jnp.square(theta_dot) * sintheta) / total_mass
        thetaacc = (params.gravity * sintheta - costheta * temp) / (
            params.length * (4.0 / 3.0 - params.masspole * jnp.square(costheta) / total_mass)
        )
        xacc = temp - polemass_length * thetaacc * costheta / total_mass
        tau = params.tau
        if self.kinematics_integrator == "euler":
            x = x + tau * x_dot
            x_dot = x_dot + tau * xacc
            theta = theta + tau * theta_dot
            theta_dot = theta_dot + tau * thetaacc
        else:
            x_dot = x_dot + tau * xacc
            x = x + tau * x_dot
            theta_dot = theta_dot + tau * thetaacc
            theta = theta + tau * theta_dot
        state = CartPoleState(
            x=x.astype(dtype),
            x_dot=x_dot.astype(dtype),
            theta=theta.astype(dtype),
            theta_dot=theta_dot.astype(dtype),
            time=state.time + 1,
        )
        terminated = self.is_terminated(state, params)
        reward = jnp.where(
            params.sutton_barto_reward, jnp.where(terminated, -1.0, 0.0), jnp.float32(1.0)
        )
        return self.get_obs(state), state, reward, terminated, {}

    def is_terminated(self, state: CartPoleState, params: CartPoleParams) -> jax.Array:
        """Gymnasium's test: the cart beyond ``±x_threshold`` or the pole beyond ``±12°``."""
        x_out = (state.x < -params.x_threshold) | (state.x > params.x_threshold)
        theta_limit = params.theta_threshold_radians
        return x_out | (state.theta < -theta_limit) | (state.theta > theta_limit)

    def get_obs(self, state: CartPoleState, params: CartPoleParams | None = None) -> jax.Array:
        """``float32 [..., 4] = [x, ẋ, θ, θ̇]``: Gymnasium's ``np.array(state, np.float32)``."""
        values = (state.x, state.x_dot, state.theta, state.theta_dot)
        if all(jnp.ndim(v) == 0 for v in values):
            return jnp.array(values, dtype=jnp.float32)  # one fusible concatenate under vmap
        return jnp.stack(values, axis=-1).astype(jnp.float32)

    def render(self, state: CartPoleState, params: CartPoleParams | None = None) -> jax.Array:
        """Gymnasium's picture, scaled: a black cart on a black track, a brown pole, a blue axle."""
        params = self.default_params if params is None else params
        height_px, width_px = self.render_size
        scale = width_px / (2.0 * params.x_threshold)  # pixels per metre: the track spans ±4.8
        # Pixel centres in metres, y up from the bottom edge; Gymnasium's cart top is 100 of 400.
        px = (jnp.arange(width_px)[None, :] + 0.5) / scale - params.x_threshold
        py = (height_px - jnp.arange(height_px)[:, None] - 0.5) / scale
        track_y = 0.25 * height_px / scale
        cart_half_w, cart_half_h = 25.0 / 600.0 * width_px / scale, 15.0 / 600.0 * width_px / scale
        cart_x = state.x.astype(jnp.float32)
        cart = (jnp.abs(px - cart_x) <= cart_half_w) & (jnp.abs(py - track_y) <= cart_half_h)
        axle_y = track_y + cart_half_h / 2.0
        theta = state.theta.astype(jnp.float32)
        along = (px - cart_x) * jnp.sin(theta) + (py - axle_y) * jnp.cos(theta)
        across = (px - cart_x) * jnp.cos(theta) - (py - axle_y) * jnp.sin(theta)
        half_pole_w = 5.0 / 600.0 * width_px / scale
        pole = (
            (along >= -half_pole_w)
            & (along <= 2.0 * params.length)
            & (jnp.abs(across) <= half_pole_w)
        )
        axle = (px - cart_x) ** 2 + (py - axle_y) ** 2 <= half_pole_w**2
        track = jnp.abs(py - track_y) * scale < 0.5
        frame = jnp.full((height_px, width_px, 3), 255, jnp.uint8)
        frame = jnp.where((track | cart)[..., None], jnp.array([0, 0, 0], jnp.uint8), frame)
        frame = jnp.where(pole[..., None], jnp.array([202, 152, 101], jnp.uint8), frame)
        frame = jnp.where(axle[..., None], jnp.array([129, 132, 203], jnp.uint8), frame)
        return frame
