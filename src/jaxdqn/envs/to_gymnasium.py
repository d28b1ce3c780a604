"""Gymnasium adapters: any jaxdqn (or gymnax) environment as a ``gymnasium.Env``
(``GymnasiumEnv``, no auto-reset) or a ``gymnasium.vector.VectorEnv`` (``JaxVectorEnv``, one
jitted ``vmap``, ``SAME_STEP`` autoreset), numpy in and out, with every jaxdqn id registered as
``jaxdqn/<id>`` (``register_gymnasium_envs``); reset, step and render are each compiled once
per environment object (adapters made from the same id and overrides share one)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache, partial
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from jaxdqn.envs import ENV_IDS, make
from jaxdqn.envs.core import Environment, EnvParams

#: Frames per second declared for ``render()`` when the environment names none.
DEFAULT_RENDER_FPS = 30

_NAMESPACE = "jaxdqn"


@lru_cache(maxsize=64)
def _make_shared(env_id: str, overrides: tuple[tuple[str, Any], ...]):
    return make(env_id, **dict(overrides))


def _build(env: Environment | str, params: EnvParams | None, overrides: dict[str, Any]):
    """``(env, params)`` from an environment object or an id plus ``jaxdqn.make`` overrides.

    Adapters made from the same id and overrides share one (immutable) environment object,
    and so its compiled functions: ``SyncVectorEnv`` over ``gymnasium.make`` compiles once.
    """
    if isinstance(env, str):
        if params is not None:
            raise ValueError("pass either an env id with overrides or (env, params), not both")
        try:
            return _make_shared(env, tuple(sorted(overrides.items())))
        except TypeError:  # an unhashable override (a list, an array): not shared
            return make(env, **overrides)
    if overrides:
        raise ValueError(
            f"overrides {sorted(overrides)} need an env id; pass params= for an env object"
        )
    return env, env.default_params if params is None else params


def _key_from_seed(seed: int) -> jax.Array:
    """A key for a non-negative integer seed of any size (JAX alone keeps only 32 bits)."""
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    key = jax.random.key(seed % 2**32)
    high = seed // 2**32
    while high:
        key = jax.random.fold_in(key, high % 2**32)
        high //= 2**32
    return key


def to_gymnasium_space(space: Any) -> spaces.Space:
    """A jaxdqn (or gymnax) ``Discrete``/``Box`` as the Gymnasium space with the same bounds and dtype."""
    if hasattr(space, "n"):
        return spaces.Discrete(int(space.n))
    dtype = np.dtype(space.dtype)
    low = np.broadcast_to(np.asarray(space.low, dtype=dtype), space.shape)
    high = np.broadcast_to(np.asarray(space.high, dtype=dtype), space.shape)
    return spaces.Box(low=low, high=high, shape=tuple(space.shape), dtype=dtype)


def _supports_render(env: Any) -> bool:
    render = getattr(type(env), "render", None)
    return render is not None and render is not Environment.render


def _render_metadata(env: Any) -> dict[str, Any]:
    return {
        "render_modes": ["rgb_array"] if _supports_render(env) else [],
        "render_fps": getattr(env, "render_fps", DEFAULT_RENDER_FPS),
    }


def _check_render_mode(render_mode: str | None, metadata: dict[str, Any], name: str) -> None:
    if render_mode is not None and render_mode not in metadata["render_modes"]:
        raise ValueError(
            f"{name}: render_mode={render_mode!r} is not supported; "
            f"supported: {metadata['render_modes']} (or None)"
        )


def _masked(value: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``value [num_envs, ...]`` with the unmasked rows zeroed, as ``SyncVectorEnv`` batches infos."""
    mask = mask.reshape(mask.shape + (1,) * (value.ndim - 1))
    return np.where(mask, value, np.zeros_like(value))


def _info_to_numpy(info: dict[str, Any]) -> dict[str, Any]:
    """The environment's own info entries as numpy; ``final_observation`` is reported apart."""
    return {k: jax.tree.map(np.asarray, v) for k, v in info.items() if k != "final_observation"}


# The jitted transitions take the environment as a static argument (as gymnax's own methods
# do), so they compile once per environment object and its shapes: adapters built from the
# same (env, params) share the compiled code, and params stay traced (a sweep reuses it).


def _reset_once(env: Any, key: jax.Array, params: EnvParams):
    """``(next_key, obs, state)``: reset with a key split off the adapter's key."""
    key, reset_key = jax.random.split(key)
    obs, state = env.reset(reset_key, params)
    return key, obs, state


def _step_once(env: Any, key: jax.Array, state: Any, action: jax.Array, params: EnvParams):
    """``(next_key, *env.step(...))`` with the step key split off the adapter's key."""
    key, step_key = jax.random.split(key)
    return (key, *env.step(step_key, state, action, params)), step_key


@partial(jax.jit, static_argnames=("env",))
def _reset(env: Any, key: jax.Array, params: EnvParams):
    return _reset_once(env, key, params)


@partial(jax.jit, static_argnames=("env", "with_final_state"))
def _step(
    env: Any,
    key: jax.Array,
    state: Any,
    action: jax.Array,
    params: EnvParams,
    with_final_state: bool,
):
    """``env.step`` plus, for rendering, the state the step reached before its auto-reset."""
    (key, obs, next_state, reward, terminated, truncated, info), step_key = _step_once(
        env, key, state, action, params
    )
    final_state = next_state
    if with_final_state:
        # Recomputed with the key env.step hands step_env (the first half of its split, in
        # jaxdqn and in gymnax); the transition itself always comes from env.step.
        _, final_state, *_ = env.step_env(jax.random.split(step_key)[0], state, action, params)
    done = jnp.logical_or(terminated, truncated)
    return key, obs, next_state, final_state, reward, terminated, truncated, done, info


@partial(jax.jit, static_argnames=("env",))
def _render(env: Any, state: Any, params: EnvParams) -> jax.Array:
    return env.render(state, params)


@partial(jax.jit, static_argnames=("env",))
def _vector_reset(env: Any, keys: jax.Array, params: EnvParams):
    return jax.vmap(lambda key: _reset_once(env, key, params))(keys)


@partial(jax.jit, static_argnames=("env",))
def _vector_step(env: Any, keys: jax.Array, states: Any, actions: jax.Array, params: EnvParams):
    def step(key, state, action):
        return _step_once(env, key, state, action, params)[0]

    return jax.vmap(step)(keys, states, actions)


@partial(jax.jit, static_argnames=("env",))
def _vector_render(env: Any, states: Any, params: EnvParams) -> jax.Array:
    return jax.vmap(env.render, in_axes=(0, None))(states, params)


class GymnasiumEnv(gymnasium.Env):
    """A jaxdqn environment as a ``gymnasium.Env`` (numpy observations, no auto-reset).

    ``GymnasiumEnv("Tank-v0", max_steps_in_episode=200)`` or ``GymnasiumEnv(env, params)``.

    ``step`` runs ``env.step`` jitted, so the time limit and the ``terminated``/``truncated``
    rules are the environment's own. When the episode ends, ``env.step`` has already reset
    its state: the adapter returns ``info["final_observation"]`` (the observation reached by
    the action) as the step's observation, as Gymnasium requires, and keeps the reset for the
    next ``reset()``. ``render()`` after that last step shows the state before the reset, so
    that a recorded video ends on the episode's last frame. Stepping again without ``reset``
    continues from the reset state (with a warning); Gymnasium leaves that case undefined.

    Keys. ``reset(seed=s)`` sets the instance key to ``jax.random.key(s)``; every reset and
    step splits it (``key, subkey = jax.random.split(key)``) and hands ``subkey`` to
    ``env.reset`` or ``env.step``. After an episode ends, ``reset()`` without a seed returns
    the reset that ``env.step`` drew inside that last step, so one seeded ``GymnasiumEnv``
    walks exactly the key path, and hence the episodes, of a JAX rollout of ``env.step`` from
    the same key.

    Stable-Baselines3 (not a dependency) drives this adapter through its own vector wrapper,
    ``DummyVecEnv([lambda: gymnasium.make("jaxdqn/Tank-v0")] * n)``, which resets each env
    itself.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium reads it from the class)
        "render_modes": ["rgb_array"],
        "render_fps": DEFAULT_RENDER_FPS,
    }

    def __init__(
        self,
        env: Environment | str,
        params: EnvParams | None = None,
        *,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        self.env, self.params = _build(env, params, overrides)
        self.metadata = _render_metadata(self.env)
        _check_render_mode(render_mode, self.metadata, self.env.name)
        self.render_mode = render_mode
        self.observation_space = to_gymnasium_space(self.env.observation_space(self.params))
        self.action_space = to_gymnasium_space(self.env.action_space(self.params))
        self._action_dtype = np.dtype(getattr(self.env.action_space(self.params), "dtype", "int32"))
        self._key: jax.Array | None = None
        self._state: Any = None
        self._render_state: Any = None
        self._pending_reset: tuple[Any, Any] | None = None
        self._episode_over = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` is accepted and unused (the envs take none)."""
        super().reset(seed=seed)
        if seed is not None:
            self._key = _key_from_seed(seed)
            self._pending_reset = None
        elif self._key is None:
            self._key = _key_from_seed(int(self.np_random.integers(2**32)))
        if self._pending_reset is not None:
            obs, self._state = self._pending_reset
            self._pending_reset = None
        else:
            self._key, obs, self._state = _reset(self.env, self._key, self.params)
        self._render_state = self._state
        self._episode_over = False
        return np.array(obs), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._episode_over:
            gymnasium.logger.warn(
                "step() called after the episode ended without reset(); "
                "continuing from the environment's automatic reset"
            )
            self._pending_reset = None
        action = np.asarray(action, dtype=self._action_dtype)
        (self._key, obs, state, final_state, reward, terminated, truncated, done, info) = _step(
            self.env, self._key, self._state, action, self.params, self.render_mode is not None
        )
        self._state = state
        self._render_state = final_state
        self._episode_over = bool(done)
        if self._episode_over:
            self._pending_reset = (obs, state)
            obs = info["final_observation"]
        return (
            np.array(obs),
            float(reward),
            bool(terminated),
            bool(truncated),
            _info_to_numpy(info),
        )

    def render(self) -> np.ndarray | None:
        """The current frame, ``uint8 [H, W, 3]``, when ``render_mode="rgb_array"``."""
        if not _can_render(self.render_mode, self._render_state):
            return None
        return np.asarray(_render(self.env, self._render_state, self.params), dtype=np.uint8)


class JaxVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of a jaxdqn environment, stepped by one jitted ``vmap`` per call.

    ``JaxVectorEnv("Tank-v0", num_envs=64)`` or ``JaxVectorEnv(env, num_envs=64, params=params)``.

    Autoreset is ``SAME_STEP`` (declared in ``metadata["autoreset_mode"]``): a sub-env whose
    episode ends returns the first observation of its next episode, with the observation
    reached before the reset in ``info["final_obs"]`` (an object array, ``None`` elsewhere),
    the environment's info of that last step in ``info["final_info"]``, and the masks
    ``info["_final_obs"]``/``info["_final_info"]``; the keys are present only on steps where
    some episode ended, as in ``SyncVectorEnv``. Rewards are ``float64 [num_envs]``,
    ``terminations``/``truncations`` ``bool [num_envs]``.

    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (or ``seed[i]`` for a list);
    ``options={"reset_mask": mask}`` resets only the masked sub-envs. ``render()`` returns
    one frame per sub-env (a tuple, as ``SyncVectorEnv``); take ``[0]`` for the first.
    Sub-env ``i`` of ``reset(seed=s)`` is ``GymnasiumEnv.reset(seed=s + i)``, as in
    ``gymnasium.vector.SyncVectorEnv``.

    This is a ``gymnasium.vector.VectorEnv``, not a Stable-Baselines3 ``VecEnv``: a thin SB3
    ``VecEnv`` around it would pass ``actions`` through, return its (already reset)
    observations, and copy ``info["final_obs"][i]`` into ``infos[i]["terminal_observation"]``
    and ``truncated[i]`` into ``infos[i]["TimeLimit.truncated"]`` for the envs in
    ``info["_final_obs"]``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium reads it from the class)
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": DEFAULT_RENDER_FPS,
    }

    def __init__(
        self,
        env: Environment | str,
        num_envs: int,
        params: EnvParams | None = None,
        *,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.env, self.params = _build(env, params, overrides)
        self.num_envs = int(num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, **_render_metadata(self.env)}
        _check_render_mode(render_mode, self.metadata, self.env.name)
        self.render_mode = render_mode
        self.single_observation_space = to_gymnasium_space(self.env.observation_space(self.params))
        self.single_action_space = to_gymnasium_space(self.env.action_space(self.params))
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._action_dtype = np.dtype(getattr(self.env.action_space(self.params), "dtype", "int32"))
        self._keys: jax.Array | None = None
        self._state: Any = None

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (or those in ``options["reset_mask"]``); returns ``(obs, {})``."""
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        if self._keys is None:
            self._keys = jax.random.split(
                _key_from_seed(int(self.np_random.integers(2**32))), self.num_envs
            )
        if any(s is not None for s in seeds):
            keys = [self._keys[i] if s is None else _key_from_seed(s) for i, s in enumerate(seeds)]
            self._keys = jnp.stack(keys)
        keys, obs, state = _vector_reset(self.env, self._keys, self.params)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None and self._state is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask: expected shape ({self.num_envs},), got {mask.shape}")
            keep = jnp.asarray(mask)

            def select(new, old):
                return jnp.where(keep.reshape(keep.shape + (1,) * (new.ndim - 1)), new, old)

            keys, obs, state = jax.tree.map(
                select, (keys, obs, state), (self._keys, self._obs, self._state)
            )
        self._keys, self._obs, self._state = keys, obs, state
        return np.array(obs), {}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, dtype=self._action_dtype)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions: expected shape ({self.num_envs},), got {actions.shape}")
        keys, obs, state, reward, terminated, truncated, env_info = _vector_step(
            self.env, self._keys, self._state, actions, self.params
        )
        self._keys, self._obs, self._state = keys, obs, state
        terminated, truncated = np.array(terminated), np.array(truncated)
        done = terminated | truncated
        step_info = _info_to_numpy(env_info)
        # As in SyncVectorEnv: the top level holds the info of each sub-env's current episode
        # (none for those that just reset), final_info that of the episodes that just ended.
        info: dict[str, Any] = {}
        if not done.all():
            for key, value in step_info.items():
                info[key] = jax.tree.map(lambda v: _masked(v, ~done), value)
                info[f"_{key}"] = ~done
        if done.any():
            final_obs_batch = np.asarray(env_info["final_observation"])
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = np.array(final_obs_batch[i])
            final_info: dict[str, Any] = {}
            for key, value in step_info.items():
                final_info[key] = jax.tree.map(lambda v: _masked(v, done), value)
                final_info[f"_{key}"] = done.copy()
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return (
            np.array(obs),
            np.asarray(reward, dtype=np.float64),
            terminated,
            truncated,
            info,
        )

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``uint8 [H, W, 3]`` frame per sub-env, when ``render_mode="rgb_array"``."""
        if not _can_render(self.render_mode, self._state):
            return None
        frames = np.asarray(_vector_render(self.env, self._state, self.params), dtype=np.uint8)
        return tuple(frames)


def register_gymnasium_envs() -> None:
    """Register every id of ``jaxdqn.ENV_IDS`` as ``jaxdqn/<id>``; repeated calls do nothing.

    ``import jaxdqn`` calls it::

        import gymnasium, jaxdqn
        env = gymnasium.make("jaxdqn/Tank-v0", render_mode="rgb_array", max_steps_in_episode=200)
        envs = gymnasium.make_vec("jaxdqn/Tank-v0", num_envs=64)  # a JaxVectorEnv

    Keyword arguments other than ``render_mode`` are ``jaxdqn.make`` overrides. The time limit
    is the environment's own ``max_steps_in_episode``: the ids are registered without
    ``max_episode_steps``, so Gymnasium adds no ``TimeLimit`` (which would mark an episode that
    terminates on its last step as truncated too, and would not follow an overridden
    ``max_steps_in_episode``). Passing ``max_episode_steps`` to ``gymnasium.make`` adds one
    anyway; override ``max_steps_in_episode`` instead.

    Ids whose module does not import yet are registered too: ``gymnasium.make`` raises the
    import error when such an id is made.
    """
    for env_id in ENV_IDS:
        gym_id = f"{_NAMESPACE}/{env_id}"
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point=GymnasiumEnv,
            vector_entry_point=JaxVectorEnv,
            max_episode_steps=None,  # the environment truncates itself
            kwargs={"env": env_id},
        )


def _can_render(render_mode: str | None, state: Any) -> bool:
    """Gymnasium's rules for ``render()``: a warning and no frame without a render mode, an
    error before the first reset."""
    if render_mode is None:
        gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
        return False
    if state is None:
        raise gymnasium.error.ResetNeeded("call reset() before render()")
    return True


__all__ = [
    "DEFAULT_RENDER_FPS",
    "GymnasiumEnv",
    "JaxVectorEnv",
    "register_gymnasium_envs",
    "to_gymnasium_space",
]
