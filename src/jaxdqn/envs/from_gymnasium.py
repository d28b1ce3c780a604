"""Gymnasium environments as the host driver steps them: ``"gymnasium:<id>"`` specs, one
probe of their spaces (``HostEnv``) and their vector envs.

A spec is ``"gymnasium:<id>"``, optionally followed by JSON ``gymnasium.make`` kwargs, or
``("gymnasium:<id>", {kwargs})``. The vector env uses ``AutoresetMode.SAME_STEP``: the step
that ends an episode returns the next episode's reset observation, and the observation the
episode ended in as ``info["final_obs"]``, so a truncated transition bootstraps from its
final observation and no step is spent on a reset.

Gymnasium itself is imported where an environment is made, not with this module: the specs'
parsing is on every ``train``'s path, and ``import gymnasium`` took ~0.05 s of the import a
``train`` on a pure-JAX environment needs (``python -X importtime``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import types
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from jaxdqn import deps

if TYPE_CHECKING:
    import gymnasium

PREFIX = "gymnasium:"


def is_gymnasium_spec(env: Any) -> bool:
    """``"gymnasium:<id>"`` (optionally followed by JSON kwargs) or ``("gymnasium:<id>", {...})``."""
    if isinstance(env, str):
        return env.startswith(PREFIX)
    return (
        isinstance(env, tuple)
        and len(env) == 2
        and isinstance(env[0], str)
        and env[0].startswith(PREFIX)
        and isinstance(env[1], dict)
    )


def parse_spec(env: Any) -> tuple[str, dict[str, Any]]:
    """``(gymnasium id, make kwargs)`` of a spec; see ``is_gymnasium_spec``."""
    if not is_gymnasium_spec(env):
        raise ValueError(
            f"env must be 'gymnasium:<id>' or ('gymnasium:<id>', {{kwargs}}), got {env!r}"
        )
    if isinstance(env, tuple):
        name, kwargs = env[0][len(PREFIX) :], dict(env[1])
    else:
        name, _, rest = env[len(PREFIX) :].partition(" ")
        try:
            kwargs = json.loads(rest) if rest.strip() else {}
        except json.JSONDecodeError as error:
            raise ValueError(f"{env!r}: the text after the id must be JSON kwargs") from error
    if not name:
        raise ValueError(f"{env!r}: no Gymnasium id after {PREFIX!r}")
    return name, kwargs


def spec_id(name: str, kwargs: dict[str, Any]) -> str:
    """The ``TrainResult.env_id`` of a spec: the id, then its kwargs as JSON when they have any.

    Kwargs that JSON cannot hold are left out; pass ``env=`` to ``evaluate`` then.
    """
    if not kwargs:
        return PREFIX + name
    try:
        return f"{PREFIX}{name} {json.dumps(kwargs, sort_keys=True)}"
    except TypeError:
        return PREFIX + name


@dataclasses.dataclass(frozen=True)
class HostEnv:
    """What the learner needs to know about a Gymnasium environment, read from one copy."""

    name: str
    kwargs: dict[str, Any]
    obs_shape: tuple[int, ...]
    obs_dtype: Any  # numpy dtype the device stores observations in
    num_actions: int
    action_start: int  # Discrete(n, start): actions sent to the env are start + index
    time_limit: int | None  # spec.max_episode_steps

    @property
    def env_id(self) -> str:
        return spec_id(self.name, self.kwargs)

    # The two members ``learner.make_plan`` reads from an environment.
    def observation_space(self, params: Any = None) -> Any:
        return types.SimpleNamespace(shape=self.obs_shape, dtype=self.obs_dtype)

    @property
    def params(self) -> Any:
        """Stand-in env params: ``make_plan`` reads the time limit from them."""
        if self.time_limit is None:
            return types.SimpleNamespace()
        return types.SimpleNamespace(max_steps_in_episode=self.time_limit)

    def factory(self) -> Callable[[], gymnasium.Env]:
        import gymnasium

        return functools.partial(gymnasium.make, self.name, **self.kwargs)

    def vector(self, count: int) -> gymnasium.vector.VectorEnv:
        """``count`` copies in one ``SyncVectorEnv``: no worker processes, so environments
        registered only in this process run too (worker processes measured slower on a
        2-core CPU: docs/benchmarks.md)."""
        from gymnasium.vector import AutoresetMode, SyncVectorEnv

        return SyncVectorEnv([self.factory()] * count, autoreset_mode=AutoresetMode.SAME_STEP)


def inspect_env(env: Any) -> HostEnv:
    """Make one copy, check its spaces, close it. Refuses (``ValueError``) what DQN cannot run."""
    import gymnasium
    from gymnasium import spaces

    name, kwargs = parse_spec(env)
    if name.startswith("jaxdqn/"):  # jaxdqn's own environments, asked for by name
        from jaxdqn.envs.to_gymnasium import register_gymnasium_envs

        register_gymnasium_envs()
    try:
        probe = gymnasium.make(name, **kwargs)
    except gymnasium.error.DependencyNotInstalled as error:
        raise deps.DependencyError(_missing_dependency(name, error)) from error
    except Exception as error:  # an unknown id or keyword, a module that does not import, ...
        shown = "".join(f", {k}={v!r}" for k, v in kwargs.items())
        raise ValueError(
            f"gymnasium.make({name!r}{shown}) failed: {type(error).__name__}: {error}"
        ) from error
    try:
        action_space, obs_space = probe.action_space, probe.observation_space
        limit = probe.spec.max_episode_steps if probe.spec is not None else None
    finally:
        probe.close()
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(
            f"{name}: DQN needs a Discrete action space, got {action_space!r} "
            f"({type(action_space).__name__})"
        )
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1 or not obs_space.shape[0]:
        raise ValueError(
            f"{name}: the host trainer needs a flat Box observation space (shape [D], D > 0), got "
            f"{obs_space!r} ({type(obs_space).__name__})"
        )
    dtype = np.dtype(np.uint8) if obs_space.dtype == np.uint8 else np.dtype(np.float32)
    return HostEnv(
        name=name,
        kwargs=kwargs,
        obs_shape=tuple(int(d) for d in obs_space.shape),
        obs_dtype=dtype,
        num_actions=int(action_space.n),
        action_start=int(action_space.start),
        time_limit=int(limit) if limit else None,
    )


def _missing_dependency(name: str, error: BaseException) -> str:
    """Names the package and the extra that brings it (Box2D: ``jaxdqn[box2d]``)."""
    text = f"gymnasium.make({name!r}) needs a package that is missing or broken: {error}"
    if "box2d" in str(error).lower():
        found = deps.problems("box2d")
        version = deps.installed_version("box2d")
        text += f" (installed: box2d {version or 'none'}{'; ' if found else ''}{'; '.join(found)})"
        text += "; pip install 'jaxdqn[box2d]'"
    return text


def reset_seed(*parts: int) -> int:
    """A 32-bit reset seed that depends on ``parts`` alone."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint32)[0])


def final_observations(next_obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """The observation each sub-env's step reached (``SAME_STEP``: before its reset)."""
    final = np.array(next_obs, copy=True)
    mask = info.get("_final_obs")
    if mask is not None and mask.any():
        final[mask] = np.stack([info["final_obs"][i] for i in np.flatnonzero(mask)])
    return final
