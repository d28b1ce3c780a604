"""Brax environments with discrete actions: ``BraxDiscrete`` wraps a raw Brax environment as a
jaxdqn ``Environment`` whose actions index a table of continuous controls, with jaxdqn's own
episodes, time limit and lazy auto-reset. The tasks built on it are in ``brax_reach.py``."""

from __future__ import annotations

import contextlib
import itertools
import math
import warnings
from collections.abc import Sequence
from typing import Any

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env as BraxEnv
from brax.envs.base import State as BraxState
from brax.envs.base import Wrapper as BraxWrapper
from flax import struct

from jaxdqn.envs.core import Box, Environment, EnvParams, EnvState

#: The declared observation bound: finite (see ``BraxDiscrete``), far beyond physics.
OBSERVATION_BOUND = 1e30
#: The most actions ``mode="product"`` may make.
MAX_PRODUCT_ACTIONS = 4096
MODES: tuple[str, ...] = ("product", "one_at_a_time")
BACKENDS: tuple[str, ...] = ("spring", "positional", "generalized", "mjx")
#: Spring: the fastest to step and compile on CPU (``BraxDiscrete`` says why).
DEFAULT_BACKEND = "spring"
#: Brax wrappers that own episodes, resets or batching: jaxdqn's protocol does these itself.
REFUSED_WRAPPERS: tuple[str, ...] = (
    "EpisodeWrapper",
    "AutoResetWrapper",
    "VmapWrapper",
    "EvalWrapper",
    "DomainRandomizationVmapWrapper",
)
_UNMAINTAINED_WARNING = r"Brax System, piplines and environments are not actively"


@contextlib.contextmanager
def quiet_brax_trace():
    """Silence the DeprecationWarning Brax's contact code raises (MJX's ``Data.ncon``) each
    time a step or reset is traced: it is Brax's to fix and says nothing to a jaxdqn user."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message=r"Accessing `ncon` directly", category=DeprecationWarning
        )
        yield


def make_action_table(action_size: int, bins: Sequence[float], mode: str) -> np.ndarray:
    """The continuous action of every discrete action: float32 ``[num_actions, action_size]``.

    See ``BraxDiscrete`` (*Actions*) for the order of each ``mode``.
    """
    bins = [float(b) for b in bins]
    if mode == "product":
        num_actions = len(bins) ** action_size
        if num_actions > MAX_PRODUCT_ACTIONS:
            raise ValueError(
                f"mode='product' with {len(bins)} bins and action_size={action_size} makes "
                f"{num_actions} actions, above MAX_PRODUCT_ACTIONS={MAX_PRODUCT_ACTIONS}; "
                "use mode='one_at_a_time' or fewer bins"
            )
        return np.asarray(list(itertools.product(bins, repeat=action_size)), np.float32)
    if mode == "one_at_a_time":
        moves = [b for b in bins if b != 0.0]
        rows = [np.zeros(action_size, np.float32)] if len(moves) < len(bins) else []
        for dim in range(action_size):
            for value in moves:
                row = np.zeros(action_size, np.float32)
                row[dim] = value
                rows.append(row)
        return np.stack(rows).astype(np.float32)
    raise ValueError(f"mode={mode!r} is not a mode; valid: {', '.join(MODES)}")


def _check_bins(bins: Any) -> tuple[float, ...]:
    if isinstance(bins, (str, bytes)) or not isinstance(bins, (Sequence, np.ndarray)):
        raise ValueError(f"bins must be a sequence of floats, got {bins!r}")
    try:
        values = tuple(float(b) for b in bins)
    except (TypeError, ValueError):
        raise ValueError(f"bins must be a sequence of floats, got {bins!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"bins must be a non-empty sequence of finite floats, got {bins!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"bins must be distinct, got {bins!r}")
    return values


def _raw_brax_env(brax_env_or_name: Any, backend: str | None) -> BraxEnv:
    """The raw Brax env named (made with ``backend``) or given (checked, ``backend`` must match)."""
    if backend is not None and backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not a Brax backend; valid: {', '.join(BACKENDS)}")
    if isinstance(brax_env_or_name, str):
        names = sorted(brax.envs._envs)  # Brax's registry; it has no public listing
        if brax_env_or_name not in names:
            raise ValueError(
                f"brax_env_or_name={brax_env_or_name!r} is not a Brax environment; "
                f"valid: {', '.join(names)}"
            )
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_UNMAINTAINED_WARNING)
            return brax.envs.get_environment(brax_env_or_name, backend=backend or DEFAULT_BACKEND)
    if not isinstance(brax_env_or_name, BraxEnv):
        raise ValueError(
            f"brax_env_or_name must be a Brax env name or a brax.envs.Env, got {brax_env_or_name!r}"
        )
    env = brax_env_or_name
    while isinstance(env, BraxWrapper):
        if type(env).__name__ in REFUSED_WRAPPERS:
            raise ValueError(
                f"brax_env_or_name is wrapped in Brax's {type(env).__name__}: jaxdqn does the "
                "episodes, resets and batching itself; pass the raw env "
                "(brax.envs.get_environment(name), or env.unwrapped)"
            )
        env = env.env
    if backend is not None and backend != brax_env_or_name.backend:
        raise ValueError(
            f"backend={backend!r} differs from the given Brax env's {brax_env_or_name.backend!r}; "
            "leave backend out when passing an env"
        )
    return brax_env_or_name


# ----------------------------------------------------------------- drawing


def _segment_distance(cols: jax.Array, rows: jax.Array, segments: jax.Array) -> jax.Array:
    """Distance of every pixel to the nearest of ``segments`` [S, 2, 2] (col, row): [H, W]."""
    nearest_sq = jnp.full(jnp.broadcast_shapes(cols.shape, rows.shape), jnp.inf)
    for k in range(segments.shape[0]):  # S is static and small
        start, delta = segments[k, 0], segments[k, 1] - segments[k, 0]
        length_sq = jnp.maximum(delta[0] ** 2 + delta[1] ** 2, 1e-12)
        from_col, from_row = cols - start[0], rows - start[1]
        t = jnp.clip((from_col * delta[0] + from_row * delta[1]) / length_sq, 0.0, 1.0)
        distance_sq = (from_col - t * delta[0]) ** 2 + (from_row - t * delta[1]) ** 2
        nearest_sq = jnp.minimum(nearest_sq, distance_sq)
    return jnp.sqrt(nearest_sq)


def _draw(
    size: int,
    segments: jax.Array,
    dots: Sequence[tuple[jax.Array, float, tuple[int, int, int]]],
) -> jax.Array:
    """White frame, blue ``segments`` [S, 2, 2] and ``dots`` (points [P, 2], radius, colour),
    all in pixels (col, row), anti-aliased over one pixel: uint8 [size, size, 3]."""
    axis = jnp.arange(size, dtype=jnp.float32)
    cols, rows = axis[None, :], axis[:, None]
    px = size / 128.0
    layers = []
    if segments.shape[0]:
        layers.append((_segment_distance(cols, rows, segments), 2.0 * px, (40, 80, 200)))
    for points, radius, color in dots:
        distance = jnp.full((size, size), jnp.inf)
        for p in range(points.shape[0]):
            distance = jnp.minimum(
                distance, jnp.sqrt((cols - points[p, 0]) ** 2 + (rows - points[p, 1]) ** 2)
            )
        layers.append((distance, radius * px, color))
    frame = jnp.full((size, size, 3), 255.0, jnp.float32)
    for distance, radius, color in layers:
        alpha = jnp.clip(radius + 0.5 - distance, 0.0, 1.0)[..., None]
        frame = frame + alpha * (jnp.asarray(color, jnp.float32) - frame)
    return jnp.round(frame).astype(jnp.uint8)


# ----------------------------------------------------------------- the adapter


@struct.dataclass
class BraxEnvState(EnvState):
    """``brax_state``: Brax's ``State`` pytree; ``time`` int32 [] steps in this episode."""

    brax_state: BraxState
    time: jax.Array


@struct.dataclass
class BraxParams(EnvParams):
    """Only the time limit: a Brax env's own parameters live in its ``sys`` (static here)."""

    max_steps_in_episode: int = 1000


class BraxDiscrete(Environment[BraxEnvState, BraxParams]):
    """A raw Brax env with discrete actions.

    ``BraxDiscrete(brax_env_or_name, backend=..., bins=..., mode=..., max_steps_in_episode=...)``
    wraps a *raw* Brax environment (``brax.envs.get_environment(name, backend=...)`` or a
    ``brax.envs.Env`` instance) as a jaxdqn ``Environment`` (gymnax v1.0 protocol, see
    ``core.py``) with a ``Discrete`` action set. The choices:

    - **Actions.** Each action dimension takes a value from ``bins`` (default ``(-1, 0, 1)``:
      Brax's actuators take controls in ``[-1, 1]`` and clip outside it). ``action_table`` (numpy
      float32 ``[num_actions, action_size]``) lists the continuous action of every discrete one;
      ``continuous_action(a)`` looks it up (jittable).

      - ``mode="product"`` (default): every combination, ``len(bins) ** action_size`` actions,
        in ``itertools.product`` order (the last dimension varies fastest). Refused with a
        ``ValueError`` above ``MAX_PRODUCT_ACTIONS = 4096`` (a Q-network head that wide is not
        what DQN is for; use ``"one_at_a_time"``).
      - ``mode="one_at_a_time"``: the lecture's "which joint and by how much"
        (``docs/seed-systems.md`` §2): one dimension takes a bin, the others are held at 0.
        When ``0`` is a bin, action 0 is the single no-op (all zeros) and action
        ``1 + j * (len(bins) - 1) + k`` sets dimension ``j`` to the ``k``-th nonzero bin:
        ``action_size * (len(bins) - 1) + 1`` actions. The ``action_size`` identical no-ops of
        a plain joint × bin table are merged into one, so no two actions are the same. Without
        a ``0`` bin, action ``j * len(bins) + k`` sets dimension ``j`` to ``bins[k]``:
        ``action_size * len(bins)`` actions.

    - **Episodes are jaxdqn's.** The adapter applies none of Brax's wrappers (``EpisodeWrapper``,
      ``AutoResetWrapper``, ``VmapWrapper``...; a Brax env wrapped in one is refused): the time
      limit is ``state.time`` against ``params.max_steps_in_episode``, and the base class resets
      from a fresh key in the step that ends an episode, returning ``info["final_observation"]``.
      The reset is computed lazily (``reset_lazily``): under ``vmap`` only in the steps where some
      episode of the batch ended, so the adapter costs nothing measurable over Brax's own step.
      Under ``jax.grad`` the adapted step does not differentiate (``custom_vmap``, which the lazy
      reset uses, has no reverse-mode rule); DQN never differentiates an environment.
    - **Done mapping.** Brax's ``state.done`` (a float, set by a raw env on a real termination
      such as a hopper falling) becomes ``terminated = done != 0``. A raw Brax env never
      truncates (truncation is ``EpisodeWrapper``'s ``info["truncation"]``, not applied), so
      ``truncated`` comes only from jaxdqn's time limit and the two are exclusive as the protocol
      requires. The step key is unused: Brax's step is deterministic.
    - **State.** ``BraxEnvState.brax_state`` is Brax's ``State`` pytree (pipeline state, obs,
      reward, done, metrics, info), ``time`` the step count. Brax's step updates
      ``state.metrics`` in place, so the adapter hands it a copy of the dict; the stepped state's
      leaves are cast to the dtypes of the state it came from, so a ``lax.scan`` carry keeps its
      type whatever the env promotes. ``info`` holds Brax's ``metrics`` (reacher:
      ``reward_dist``, ``reward_ctrl``).
    - **Observation** ``float32 [observation_size]``: Brax's ``state.obs`` cast to float32, declared
      as ``Box(-OBSERVATION_BOUND, OBSERVATION_BOUND)`` with ``OBSERVATION_BOUND = 1e30``: Brax
      declares no bounds, and the bound is finite because Gymnasium's ``check_env`` warns about
      infinite ones (and a float32 ``Box.sample`` over ``±inf`` is nan). Envs whose observation is
      a dict are refused.
    - **Reward** Brax's ``state.reward`` as float32.
    - **render** draws a top-down (``render_plane="xy"``; ``"xz"`` suits the planar walkers) frame
      in pure JAX: the bodies of ``pipeline_state.x.pos`` as dots and every body-to-parent link
      as a segment, ``uint8 [render_size, render_size, 3]``. With ``view_radius=None`` the view
      follows the bodies (centred on their mean, scaled to fit); a number fixes it around the
      origin. Every Brax pipeline has ``x``; a Brax env that runs none (``pipeline_state`` is
      ``None``) draws no frames and says so with a ``TypeError``, as ``Environment.render`` does.
    - **Default backend: ``"spring"``**, the fastest to step and to compile on a CPU, where DQN
      is paid in environment steps and compilations. Maintenance does not separate the backends: Brax warns that its
      System, pipelines *and environments* are unmaintained whatever the backend (the warning
      comes from ``brax.io.mjcf.load``; the adapter silences that one warning, said here
      once), and ``backend="mjx"`` still runs Brax's env code. Brax's own envs also raise a
      DeprecationWarning (``Data.ncon``) each time a step is traced; the adapter silences it
      around its calls into Brax. Pass ``backend="mjx"`` for MuJoCo's physics (reacher's
      dynamics differ by backend: Brax sets gear 25 and a 5 ms timestep × 4 frames for
      spring/positional, gear 200 and 10 ms × 2 frames otherwise).

    Arguments: ``brax_env_or_name``: a name for ``brax.envs.get_environment`` or a raw
    ``brax.envs.Env``. ``backend``: Brax's physics pipeline for a name (default
    ``DEFAULT_BACKEND``); leave it out with an env instance. ``bins``, ``mode``: the
    discretization. ``max_steps_in_episode``: the default time limit (Brax's ``create``
    default, 1000). ``render_size``, ``render_plane`` (``"xy"``, ``"xz"`` or ``"yz"``),
    ``view_radius`` (metres, or ``None`` to follow the bodies): ``render``'s frame.
    """

    #: A Brax reset is a physics initialisation, near a step's cost: compute it only in the
    #: steps where an episode of the batch ends (``core.reset_where``).
    reset_lazily = True

    def __init__(
        self,
        brax_env_or_name: BraxEnv | str,
        *,
        backend: str | None = None,
        bins: Sequence[float] = (-1.0, 0.0, 1.0),
        mode: str = "product",
        max_steps_in_episode: int = 1000,
        render_size: int = 128,
        render_plane: str = "xy",
        view_radius: float | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} is not a mode; valid: {', '.join(MODES)}")
        self.bins = _check_bins(bins)
        self.mode = mode
        if (
            isinstance(max_steps_in_episode, bool)
            or not isinstance(max_steps_in_episode, (int, np.integer))
            or max_steps_in_episode < 1
        ):
            raise ValueError(
                f"max_steps_in_episode must be an int >= 1, got {max_steps_in_episode!r}"
            )
        self.max_steps_in_episode = int(max_steps_in_episode)
        if isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 16:
            raise ValueError(f"render_size must be an int >= 16, got {render_size!r}")
        planes = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
        if render_plane not in planes:
            raise ValueError(f"render_plane={render_plane!r} is not one of {', '.join(planes)}")
        if view_radius is not None and not (
            isinstance(view_radius, (int, float)) and view_radius > 0
        ):
            raise ValueError(f"view_radius must be > 0 or None, got {view_radius!r}")
        self.render_size = render_size
        self.render_axes = planes[render_plane]
        self.view_radius = None if view_radius is None else float(view_radius)

        # The options are checked first: loading a Brax system takes a while.
        self.brax_env = _raw_brax_env(brax_env_or_name, backend)
        self.backend = self.brax_env.backend
        self.brax_name = (
            brax_env_or_name
            if isinstance(brax_env_or_name, str)
            else type(self.brax_env.unwrapped).__name__
        )

        self.action_size = int(self.brax_env.action_size)
        self.action_table = make_action_table(self.action_size, self.bins, mode)
        # Shapes from a trace of reset, not Brax's observation_size (an eager reset).
        with quiet_brax_trace():
            reset_shape = jax.eval_shape(self.brax_env.reset, jax.random.key(0))
        if not isinstance(reset_shape.obs, jax.ShapeDtypeStruct) or len(reset_shape.obs.shape) != 1:
            raise ValueError(
                f"{self.brax_name}: jaxdqn takes a vector observation, Brax's is "
                f"{jax.tree.map(lambda x: x.shape, reset_shape.obs)}"
            )
        self.observation_size = int(reset_shape.obs.shape[0])
        sys = getattr(self.brax_env.unwrapped, "sys", None)
        parents = () if sys is None else tuple(int(p) for p in sys.link_parents)
        self._links = tuple((child, parent) for child, parent in enumerate(parents) if parent >= 0)

    # ----------------------------------------------------------------- protocol

    @property
    def name(self) -> str:
        return self.id or f"BraxDiscrete({self.brax_name})"

    @property
    def default_params(self) -> BraxParams:
        return BraxParams(max_steps_in_episode=self.max_steps_in_episode)

    @property
    def num_actions(self) -> int:
        return int(self.action_table.shape[0])

    def observation_space(self, params: BraxParams | None = None) -> Box:
        return Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (self.observation_size,), jnp.float32)

    def continuous_action(self, action: jax.Array) -> jax.Array:
        """Discrete action(s) ``[...]`` -> Brax controls float32 ``[..., action_size]``."""
        return jnp.asarray(self.action_table)[jnp.asarray(action, jnp.int32)]

    def reset_env(self, key: jax.Array, params: BraxParams) -> tuple[jax.Array, BraxEnvState]:
        with quiet_brax_trace():
            brax_state = self.brax_env.reset(key)
        state = BraxEnvState(brax_state=brax_state, time=jnp.int32(0))
        return jnp.asarray(brax_state.obs, jnp.float32), state

    def step_env(
        self, key: jax.Array, state: BraxEnvState, action: jax.Array, params: BraxParams
    ) -> tuple[jax.Array, BraxEnvState, jax.Array, jax.Array, dict[str, Any]]:
        brax_state = self.brax_step(state.brax_state, self.continuous_action(action))
        terminated = brax_state.done != 0
        state = state.replace(brax_state=brax_state, time=state.time + 1)
        obs = jnp.asarray(brax_state.obs, jnp.float32)
        reward = jnp.asarray(brax_state.reward, jnp.float32)
        return obs, state, reward, terminated, dict(brax_state.metrics)

    def brax_step(self, brax_state: BraxState, control: jax.Array) -> BraxState:
        """Brax's own step with ``control`` [action_size], its leaves kept at their dtypes."""
        # Brax's envs update ``state.metrics`` in place: give them a dict of their own.
        with quiet_brax_trace():
            stepped = self.brax_env.step(
                brax_state.replace(metrics=dict(brax_state.metrics)), control
            )
        return jax.tree.map(lambda new, old: jnp.asarray(new, old.dtype), stepped, brax_state)

    # ----------------------------------------------------------------- rendering

    def drawn_pipeline(self, state: BraxEnvState) -> Any:
        """The pipeline state ``render`` draws from; ``TypeError`` when there is none."""
        pipeline_state = state.brax_state.pipeline_state
        # Every Brax pipeline (spring, positional, generalized, mjx) keeps link transforms in
        # ``x``; only an env that runs no Brax pipeline has no bodies to draw.
        if pipeline_state is None or not hasattr(pipeline_state, "x"):
            raise TypeError(
                f"{self.name} draws no frames: its Brax state has no pipeline state with link "
                f"positions (state.pipeline_state is {type(pipeline_state).__name__})"
            )
        return pipeline_state

    def drawing(
        self, state: BraxEnvState
    ) -> tuple[jax.Array, list[tuple[jax.Array, float, tuple[int, int, int]]]]:
        """What ``render`` draws, in world coordinates of the render plane: segments
        [S, 2, 2] and dots (points [P, 2], radius in pixels at 128 px, colour)."""
        bodies = self.drawn_pipeline(state).x.pos[:, self.render_axes]
        segments = (
            jnp.stack([bodies[jnp.asarray(link)] for link in self._links])
            if self._links
            else jnp.zeros((0, 2, 2))
        )
        return segments, [(bodies, 4.0, (60, 60, 60))]

    def render(self, state: BraxEnvState, params: BraxParams | None = None) -> jax.Array:
        """A top-down frame of the bodies: uint8 [render_size, render_size, 3]."""
        segments, dots = self.drawing(state)
        if self.view_radius is None:
            points = jnp.concatenate([p for p, _, _ in dots] + [segments.reshape(-1, 2)])
            center = jnp.mean(points, axis=0)
            radius = 1.2 * jnp.max(jnp.abs(points - center)) + 1e-3
        else:
            center, radius = jnp.zeros(2), jnp.float32(self.view_radius)
        size = self.render_size

        def to_pixels(xy: jax.Array) -> jax.Array:
            scaled = (xy - center) / radius * (size / 2.0)
            return jnp.stack([scaled[..., 0] + size / 2 - 0.5, size / 2 - 0.5 - scaled[..., 1]], -1)

        return _draw(size, to_pixels(segments), [(to_pixels(p), r, c) for p, r, c in dots])
