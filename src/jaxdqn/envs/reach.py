"""``Reach-v0`` / ``ReachImage-v0``: the lecture's multi-joint reaching task
(``docs/seed-systems.md`` §2): a planar arm on a grid of joint angles, moved one joint at a
time, must bring its end point to a reachable target within 30 steps, seeing either a vector
state or an image (``Reach`` gives the choices the lecture leaves open)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState

#: Reward functions by index (``ReachParams.reward_fn``); ``Reach`` defines them.
REWARD_FUNCTIONS: tuple[str, ...] = ("negative_distance", "distance_improvement", "sparse")

#: The world square drawn in an image is ``[-VIEW_MARGIN R, VIEW_MARGIN R]²``, ``R`` the reach.
VIEW_MARGIN = 1.1


def reward_fn_index(name: str) -> int:
    """The index of the reward function called ``name`` in ``REWARD_FUNCTIONS``."""
    if name not in REWARD_FUNCTIONS:
        raise ValueError(
            f"reward_fn={name!r} is not a reward function; valid: {', '.join(REWARD_FUNCTIONS)}"
        )
    return REWARD_FUNCTIONS.index(name)


def reward_fn_indices(value: Any) -> Any:
    """A ``reward_fn`` parameter as indices: a name or a list of names (and indices) is
    converted; anything else (an index, an array, a tracer JAX rebuilds a dataclass from)
    passes through untouched."""
    if isinstance(value, str):
        return reward_fn_index(value)
    if isinstance(value, (list, tuple)):
        return np.asarray([reward_fn_index(r) if isinstance(r, str) else r for r in value])
    return value


@struct.dataclass
class ReachState(EnvState):
    """``joints`` int32 [n] grid indices; ``target_joints`` int32 [n], the configuration the
    target was drawn from; ``target`` and ``end_point`` float32 [2]; ``time`` int32 []."""

    joints: jax.Array
    target_joints: jax.Array
    target: jax.Array
    end_point: jax.Array
    time: jax.Array


@struct.dataclass
class ReachParams(EnvParams):
    """Sweepable parameters (array leaves). ``Reach.default_params`` sizes the arrays.

    For convenience at construction, ``reward_fn`` may be a name, and a list or tuple (of
    names or indices, for a sweep); ``link_lengths`` / ``initial_joints`` a list or tuple.
    They are converted to arrays; ``Reach.check_params`` validates the values.
    """

    link_lengths: jax.Array = struct.field(
        default_factory=lambda: np.full((2,), 0.5, np.float32)
    )  # float32 [num_joints], > 0
    reward_fn: int = 0  # index into REWARD_FUNCTIONS
    success_radius: float = 0.1
    terminate_on_success: bool = False
    random_initial_joints: bool = True
    initial_joints: jax.Array = struct.field(
        default_factory=lambda: np.zeros((2,), np.int32)
    )  # int32 [num_joints], used when random_initial_joints is False
    max_steps_in_episode: int = 30

    def __post_init__(self) -> None:
        # Only Python containers and strings are converted: this also runs when JAX rebuilds
        # the dataclass from leaves (tracers, sentinels), which must pass through untouched.
        object.__setattr__(self, "reward_fn", reward_fn_indices(self.reward_fn))
        if isinstance(self.link_lengths, (list, tuple)):
            object.__setattr__(self, "link_lengths", np.asarray(self.link_lengths, np.float32))
        if isinstance(self.initial_joints, (list, tuple)):
            object.__setattr__(self, "initial_joints", np.asarray(self.initial_joints, np.int32))


def forward_kinematics(joint_angles: jax.Array, link_lengths: jax.Array) -> jax.Array:
    """Positions of the base, every joint and the end point: float32 ``[n + 1, 2]``.

    ``joint_angles`` [n] in radians, each relative to the previous link (the first relative
    to the x axis); ``link_lengths`` [n]. Row 0 is the base (the origin), row n the end point.
    """
    absolute = jnp.cumsum(jnp.asarray(joint_angles, jnp.float32))
    return _chain(jnp.cos(absolute), jnp.sin(absolute), link_lengths)


def _chain(cos_absolute: jax.Array, sin_absolute: jax.Array, link_lengths: jax.Array) -> jax.Array:
    """Link directions (cos, sin of the absolute angles) [n] -> positions [n + 1, 2]."""
    lengths = jnp.asarray(link_lengths, jnp.float32)
    steps = lengths[:, None] * jnp.stack([cos_absolute, sin_absolute], axis=-1)
    origin = jnp.zeros((1, 2), jnp.float32)
    return jnp.concatenate([origin, jnp.cumsum(steps, axis=0)], axis=0)


def _pixel_axes(size: int) -> tuple[jax.Array, jax.Array]:
    """Pixel-centre coordinates: ``cols`` float32 [1, size] and ``rows`` [size, 1]."""
    axis = jnp.arange(size, dtype=jnp.float32)
    return axis[None, :], axis[:, None]


def _point_distance(cols: jax.Array, rows: jax.Array, point: jax.Array) -> jax.Array:
    """Distance of every pixel to ``point`` (col, row): float32 [size, size]."""
    return jnp.sqrt((cols - point[0]) ** 2 + (rows - point[1]) ** 2)


def _polyline_distance(cols: jax.Array, rows: jax.Array, vertices: jax.Array) -> jax.Array:
    """Distance of every pixel to the polyline through ``vertices`` [k + 1, 2]: [size, size].

    Elementwise over the pixels, one pass per segment (``k`` is static and small): no
    reductions over tiny axes, which XLA vectorizes badly.
    """
    nearest_sq = None
    for k in range(vertices.shape[0] - 1):
        start, delta = vertices[k], vertices[k + 1] - vertices[k]
        length_sq = jnp.maximum(delta[0] ** 2 + delta[1] ** 2, 1e-12)
        from_col, from_row = cols - start[0], rows - start[1]
        t = jnp.clip((from_col * delta[0] + from_row * delta[1]) / length_sq, 0.0, 1.0)
        distance_sq = (from_col - t * delta[0]) ** 2 + (from_row - t * delta[1]) ** 2
        nearest_sq = distance_sq if nearest_sq is None else jnp.minimum(nearest_sq, distance_sq)
    return jnp.sqrt(nearest_sq)


def _coverage(distance: jax.Array, radius: float) -> jax.Array:
    """Anti-aliased fill in [0, 1]: 1 inside ``radius``, falling linearly over one pixel."""
    return jnp.clip(radius + 0.5 - distance, 0.0, 1.0)


class Reach(Environment[ReachState, ReachParams]):
    """Planar ``num_joints``-link reaching arm.

    A planar arm of ``num_joints`` revolute joints, its base at the origin, must bring its end
    point to a target. The lecture fixes: the objective (minimize the target–end-point
    distance), discrete joint states, "which joint to move and by how much" with 5 increments ×
    2 joints = 10 actions, a vector or an image state (``use_image_state``), several reward
    functions to compare, and 30 steps per episode. Everything else it leaves open; the choices
    made here:

    - **Kinematics.** Link ``k`` (length ``link_lengths[k]``) is rotated by joint ``k`` relative
      to link ``k-1``; link 0 relative to the x axis. ``forward_kinematics`` returns the base, the
      joint positions and the end point. Default: 2 links of 0.5, so the reach is 1.0.
    - **Discrete joints.** A joint's state is an integer index on a grid of ``angle_resolution``
      steps per full turn (default 72 = 5°); angle = ``2π · index / angle_resolution``.
    - **Wrap-around, no joint limits.** Angles wrap modulo a full turn: the joint space is a
      torus, there are no boundary states where an action silently does nothing, and the
      cos/sin observation is continuous across the wrap.
    - **Actions** are joint × increment: action ``a`` adds ``increments[a % len(increments)]``
      grid steps to joint ``a // len(increments)``; ``num_actions = num_joints *
      len(increments)``. Default increments ``(-4, -1, 0, +1, +4)`` (±20°, ±5°, hold): the
      coarse ±4 crosses half a turn in 9 moves and ±1 finishes, so any configuration of a
      2-joint arm is at most 20 moves from any other, inside the 30-step episode; one ±1 move
      of the base joint shifts the end point by at most ``2 R sin 2.5° ≈ 0.087 <
      success_radius`` (``R`` the reach), so fine moves can settle inside the success
      radius; ``0`` lets an arm that has arrived stay there (the negative-distance reward is
      paid every step). Keeping the ``0`` in every joint's block gives ``num_joints``
      identical no-op actions; that keeps the lecture's uniform joint × increment table.
      Actions outside ``[0, num_actions)`` are undefined.
    - **Targets are always reachable.** Every reset draws a joint configuration uniformly from
      the grid (``state.target_joints``) and takes its end point as the target. The target is
      therefore exactly reachable (distance 0) and its distribution is that of the end point
      of a uniformly random arm, not uniform over the disc. Grid indices are drawn as 32
      random bits modulo ``angle_resolution`` (relative bias below ``angle_resolution /
      2^32``): one threefry call, cheaper than ``jax.random.randint``, which matters because
      the auto-reset evaluates ``reset_env`` on every step.
    - **Initial configuration.** ``random_initial_joints=True`` (default) draws it uniformly from
      the grid, independently of the target, every episode; ``False`` starts from
      ``initial_joints`` (default all 0: the arm stretched along +x). A start already within
      ``success_radius`` is not redrawn.
    - **Rewards** (``reward_fn``, an index into ``REWARD_FUNCTIONS``; the name is accepted too),
      with ``d`` the distance after the step and ``d_prev`` before it, in the units of
      ``link_lengths``: ``0 "negative_distance"`` = ``-d``; ``1 "distance_improvement"`` =
      ``d_prev - d``; ``2 "sparse"`` = ``1.0`` if ``d <= success_radius`` else ``0.0``.
      All are computed and one is selected with ``jnp`` so ``reward_fn`` can vary in a sweep.
    - **Termination.** ``terminate_on_success=False`` (default): every episode runs the 30
      steps, as in the lecture. ``True`` terminates on the step that ends within
      ``success_radius``. Truncation after ``max_steps_in_episode = 30`` steps.
    - **Vector observation** (``Reach-v0``), float32 ``[2 * num_joints + 4]``:
      ``[cos θ_1 .. cos θ_n, sin θ_1 .. sin θ_n, target_x, target_y, end_x, end_y]`` with
      ``θ_k`` the joint angles (relative, as in the state) and positions divided by the reach
      ``sum(link_lengths)``, so every entry lies in ``[-1, 1]`` whatever the link lengths. The
      end point is redundant with the angles but saves the network learning the kinematics.
    - **Image observation** (``ReachImage-v0``), uint8 ``[image_size, image_size, 2]``:
      channel 0 the links as segments ``1.5 · image_size / 32`` pixels wide, channel 1 the
      target as a disc of radius ``1.5 · image_size / 32`` pixels; edges anti-aliased
      (coverage falls linearly over one pixel) so sub-pixel motion is visible. The square
      ``[-1.1 R, 1.1 R]²`` (``R`` the reach) fills the image; +y is up: pixel ``(row, col)``
      has its centre at ``x = ((col + 0.5) / S · 2 - 1) · 1.1 R``,
      ``y = (1 - (row + 0.5) / S · 2) · 1.1 R``. Rendered in pure JAX from per-pixel distances
      to the segments: elementwise ``S² · num_joints`` work, no loops over pixels.
    - cos and sin of grid angles come from tables computed once in float64, so the end point
      agrees with ``forward_kinematics`` to float32 rounding and a step evaluates no
      transcendental functions.
    - ``info`` carries ``"distance"`` (after the step) and ``"success"`` (``d <=
      success_radius``) besides the protocol's ``"final_observation"``.

    Static options (they change shapes): ``image_observation`` (set by the id),
    ``num_joints``, ``angle_resolution`` (grid steps per full turn), ``increments`` (grid
    steps per action, per joint), ``image_size`` (side of the image observation) and
    ``render_size`` (side of ``render``'s frame).
    """

    def __init__(
        self,
        image_observation: bool = False,
        num_joints: int = 2,
        angle_resolution: int = 72,
        increments: Sequence[int] = (-4, -1, 0, 1, 4),
        image_size: int = 32,
        render_size: int = 128,
    ):
        def is_int(x: Any) -> bool:
            return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))

        if not is_int(num_joints) or num_joints < 1:
            raise ValueError(f"Reach: num_joints must be an int >= 1, got {num_joints!r}")
        if not is_int(angle_resolution) or angle_resolution < 4:
            raise ValueError(
                f"Reach: angle_resolution must be an int >= 4, got {angle_resolution!r}"
            )
        if isinstance(increments, (str, bytes)) or not isinstance(
            increments, (Sequence, np.ndarray)
        ):
            raise ValueError(f"Reach: increments must be a sequence of ints, got {increments!r}")
        increments = tuple(increments)
        if not increments or not all(is_int(i) for i in increments):
            raise ValueError(
                f"Reach: increments must be a non-empty sequence of ints, got {increments!r}"
            )
        if any(abs(int(i)) >= angle_resolution for i in increments):
            raise ValueError(
                f"Reach: increments must be smaller than angle_resolution={angle_resolution} "
                f"in magnitude, got {increments!r}"
            )
        if len(set(increments)) != len(increments):
            raise ValueError(f"Reach: increments must be distinct, got {increments!r}")
        if not is_int(image_size) or image_size < 8:
            raise ValueError(f"Reach: image_size must be an int >= 8, got {image_size!r}")
        if not is_int(render_size) or render_size < 16:
            raise ValueError(f"Reach: render_size must be an int >= 16, got {render_size!r}")
        self.image_observation = bool(image_observation)
        self.num_joints = int(num_joints)
        self.angle_resolution = int(angle_resolution)
        self.increments = tuple(int(i) for i in increments)
        self.image_size = int(image_size)
        self.render_size = int(render_size)
        self.id = "ReachImage-v0" if self.image_observation else "Reach-v0"
        grid = 2.0 * np.pi * np.arange(self.angle_resolution) / self.angle_resolution
        self._cos_table = np.cos(grid).astype(np.float32)  # float64, then rounded once
        self._sin_table = np.sin(grid).astype(np.float32)

    # ----------------------------------------------------------------- protocol

    @property
    def default_params(self) -> ReachParams:
        n = self.num_joints
        return ReachParams(
            link_lengths=np.full((n,), 1.0 / n, np.float32),
            initial_joints=np.zeros((n,), np.int32),
        )

    @property
    def num_actions(self) -> int:
        return self.num_joints * len(self.increments)

    def observation_space(self, params: ReachParams | None = None) -> Box:
        if self.image_observation:
            return Box(0, 255, (self.image_size, self.image_size, 2), jnp.uint8)
        return Box(-1.0, 1.0, (2 * self.num_joints + 4,), jnp.float32)

    def check_params(self, params: ReachParams) -> None:
        super().check_params(params)
        n, res = self.num_joints, self.angle_resolution
        link_lengths = np.asarray(params.link_lengths)
        initial_joints = np.asarray(params.initial_joints)
        reward_fn = np.asarray(params.reward_fn)
        checks = {
            "link_lengths": link_lengths.ndim >= 1
            and link_lengths.shape[-1] == n
            and bool(np.all(link_lengths > 0)),
            "success_radius": bool(np.all(np.asarray(params.success_radius) > 0)),
            "reward_fn": np.issubdtype(reward_fn.dtype, np.integer)
            and bool(np.all((reward_fn >= 0) & (reward_fn < len(REWARD_FUNCTIONS)))),
            "initial_joints": initial_joints.ndim >= 1
            and initial_joints.shape[-1] == n
            and np.issubdtype(initial_joints.dtype, np.integer)
            and bool(np.all((initial_joints >= 0) & (initial_joints < res))),
        }
        expected = {
            "link_lengths": f"{n} lengths > 0",
            "success_radius": "> 0",
            "reward_fn": f"an int in [0, {len(REWARD_FUNCTIONS)}) or one of {REWARD_FUNCTIONS}",
            "initial_joints": f"{n} ints in [0, {res})",
        }
        for field, ok in checks.items():
            if not ok:
                raise ValueError(
                    f"{self.name}: {field}={getattr(params, field)!r} is out of range "
                    f"(expected {expected[field]})"
                )

    def reset_env(self, key: jax.Array, params: ReachParams) -> tuple[jax.Array, ReachState]:
        # Raw bits modulo the grid: one threefry call (the class docstring, *Targets*).
        bits = jax.random.bits(key, (2, self.num_joints), jnp.uint32)
        target_joints, drawn = (bits % self.angle_resolution).astype(jnp.int32)
        fixed = jnp.asarray(params.initial_joints, jnp.int32)
        joints = jnp.where(params.random_initial_joints, drawn, fixed)
        state = ReachState(
            joints=joints,
            target_joints=target_joints,
            target=self.end_point(target_joints, params),
            end_point=self.end_point(joints, params),
            time=jnp.int32(0),
        )
        return self.get_obs(state, params), state

    def step_env(
        self, key: jax.Array, state: ReachState, action: jax.Array, params: ReachParams
    ) -> tuple[jax.Array, ReachState, jax.Array, jax.Array, dict[str, Any]]:
        joints = self.apply_action(state.joints, action)
        end_point = self.end_point(joints, params)
        distance_before = jnp.sqrt(jnp.sum((state.end_point - state.target) ** 2))
        distance = jnp.sqrt(jnp.sum((end_point - state.target) ** 2))
        success = distance <= params.success_radius
        rewards = jnp.stack(
            [
                -distance,
                distance_before - distance,
                success.astype(jnp.float32),
            ]
        )
        reward = rewards[jnp.asarray(params.reward_fn, jnp.int32)]
        terminated = jnp.logical_and(params.terminate_on_success, success)
        state = state.replace(joints=joints, end_point=end_point, time=state.time + 1)
        info = {"distance": distance, "success": success}
        return self.get_obs(state, params), state, reward, terminated, info

    # ----------------------------------------------------------------- the arm

    def joint_angles(self, joints: jax.Array) -> jax.Array:
        """Grid indices [n] -> angles in radians [n]."""
        return jnp.asarray(joints, jnp.float32) * jnp.float32(2.0 * math.pi / self.angle_resolution)

    def _cos_sin(self, indices: jax.Array) -> tuple[jax.Array, jax.Array]:
        """cos and sin of grid angles [n], looked up in tables computed once in float64.

        The angles are on a grid, so a lookup is exact to float32 rounding and costs no
        transcendental functions per step.
        """
        indices = jnp.mod(indices, self.angle_resolution)
        return jnp.asarray(self._cos_table)[indices], jnp.asarray(self._sin_table)[indices]

    def apply_action(self, joints: jax.Array, action: jax.Array) -> jax.Array:
        """Joint ``action // len(increments)`` moves by ``increments[action % len(increments)]``,
        wrapping modulo ``angle_resolution``."""
        num_increments = len(self.increments)
        action = jnp.asarray(action, jnp.int32)
        increment = jnp.asarray(self.increments, jnp.int32)[action % num_increments]
        moved = jnp.arange(self.num_joints) == action // num_increments
        return jnp.mod(joints + jnp.where(moved, increment, 0), self.angle_resolution)

    def positions(self, joints: jax.Array, params: ReachParams) -> jax.Array:
        """Base, joints and end point of the arm at grid indices ``joints``: [n + 1, 2].

        ``forward_kinematics(self.joint_angles(joints), link_lengths)`` to float32 rounding.
        """
        cos_absolute, sin_absolute = self._cos_sin(jnp.cumsum(joints))
        return _chain(cos_absolute, sin_absolute, params.link_lengths)

    def end_point(self, joints: jax.Array, params: ReachParams) -> jax.Array:
        return self.positions(joints, params)[-1]

    # ----------------------------------------------------------------- observations

    def get_obs(self, state: ReachState, params: ReachParams | None = None) -> jax.Array:
        params = self.default_params if params is None else params
        if self.image_observation:
            return self.image(state, params)
        cos, sin = self._cos_sin(state.joints)
        reach = jnp.sum(jnp.asarray(params.link_lengths, jnp.float32))
        obs = jnp.concatenate([cos, sin, state.target / reach, state.end_point / reach])
        # Rounding may put |end_point| a hair beyond the reach; the declared Box stays true.
        return jnp.clip(obs, -1.0, 1.0)

    def _to_pixels(self, xy: jax.Array, params: ReachParams, size: int) -> jax.Array:
        """World (x, y) [..., 2] -> image (col, row) [..., 2]; see *Image observation* above."""
        extent = VIEW_MARGIN * jnp.sum(jnp.asarray(params.link_lengths, jnp.float32))
        scale = size / (2.0 * extent)
        col = (xy[..., 0] + extent) * scale - 0.5
        row = (extent - xy[..., 1]) * scale - 0.5
        return jnp.stack([col, row], axis=-1)

    def image(self, state: ReachState, params: ReachParams) -> jax.Array:
        """The image observation: uint8 [image_size, image_size, 2] (links, target)."""
        size = self.image_size
        width_scale = size / 32.0
        cols, rows = _pixel_axes(size)
        vertices = self._to_pixels(self.positions(state.joints, params), params, size)
        target = self._to_pixels(state.target, params, size)
        channels = jnp.stack(
            [
                _coverage(_polyline_distance(cols, rows, vertices), 0.75 * width_scale),
                _coverage(_point_distance(cols, rows, target), 1.5 * width_scale),
            ],
            axis=-1,
        )
        return jnp.round(channels * 255.0).astype(jnp.uint8)

    def render(self, state: ReachState, params: ReachParams | None = None) -> jax.Array:
        """A frame: uint8 [render_size, render_size, 3].

        Light grey: the reachable disc's edge; green ring: the success radius; red disc: the
        target; blue: the links; dark grey: base and joints; orange: the end point.
        """
        params = self.default_params if params is None else params
        size = self.render_size
        px = size / 128.0  # line widths scale with the frame
        cols, rows = _pixel_axes(size)
        reach = jnp.sum(jnp.asarray(params.link_lengths, jnp.float32))
        px_per_unit = size / (2.0 * VIEW_MARGIN * reach)
        vertices = self._to_pixels(self.positions(state.joints, params), params, size)
        target = self._to_pixels(state.target, params, size)

        def distance_to(point: jax.Array) -> jax.Array:
            return _point_distance(cols, rows, point)

        joint_distance = distance_to(vertices[0])
        for k in range(1, self.num_joints):
            joint_distance = jnp.minimum(joint_distance, distance_to(vertices[k]))
        reach_ring = jnp.abs(distance_to(vertices[0]) - reach * px_per_unit)
        success_ring = jnp.abs(distance_to(target) - params.success_radius * px_per_unit)
        layers = [
            (_coverage(reach_ring, 0.5 * px), (200, 200, 200)),
            (_coverage(success_ring, 0.75 * px), (40, 170, 60)),
            (_coverage(distance_to(target), 3.0 * px), (220, 40, 40)),
            (_coverage(_polyline_distance(cols, rows, vertices), 2.5 * px), (40, 80, 200)),
            (_coverage(joint_distance, 4.0 * px), (60, 60, 60)),
            (_coverage(distance_to(vertices[-1]), 3.5 * px), (255, 150, 0)),
        ]
        frame = jnp.full((size, size, 3), 255.0, jnp.float32)
        for alpha, color in layers:
            frame = frame + alpha[..., None] * (jnp.asarray(color, jnp.float32) - frame)
        return jnp.round(frame).astype(jnp.uint8)
