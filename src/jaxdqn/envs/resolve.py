"""What is an environment argument: the one answer, ``resolve(env)``.

An id (``"Tank-v0"``, ``"gymnax:Breakout-MinAtar"``), an ``(env, params)`` pair, a
gymnax-protocol environment, or a Gymnasium spec (``"gymnasium:<id>"``,
``("gymnasium:<id>", {kwargs})``). Everything behind it sees a ``ResolvedEnv``: a pure-JAX
environment stepped inside the jitted run, or a Gymnasium one stepped on the host.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

from jaxdqn.envs import make as make_env
from jaxdqn.envs.from_gymnasium import HostEnv, inspect_env, is_gymnasium_spec


@dataclasses.dataclass(frozen=True)
class ResolvedEnv:
    """An environment argument, resolved: ``host`` is set for a Gymnasium environment
    (stepped on the host), ``environment``/``env_params`` for a pure-JAX one."""

    env_id: str
    environment: Any = None
    env_params: Any = None
    host: HostEnv | None = None
    argument: Any = None  # what the caller passed (a result keeps it as ``env_object``)

    @property
    def on_host(self) -> bool:
        return self.host is not None

    @property
    def stepped(self) -> Any:
        """The object ``make_plan`` reads the spaces and actions from."""
        return self.host if self.on_host else self.environment

    @property
    def plan_params(self) -> Any:
        """The parameters ``make_plan`` reads the time limit from."""
        return self.host.params if self.on_host else self.env_params


def resolve(env: Any) -> ResolvedEnv:
    """``env`` resolved (see the module docstring); a ``ValueError`` names what is wrong."""
    if is_gymnasium_spec(env):
        host = inspect_env(env)
        return ResolvedEnv(env_id=host.env_id, host=host, argument=env)
    env_id, environment, params = resolve_jax(env)
    return ResolvedEnv(env_id, environment, params, argument=(environment, params))


def resolve_jax(env: Any) -> tuple[str, Any, Any]:
    """``(env_id, env, params)`` of a pure-JAX environment argument."""
    if is_gymnasium_spec(env):
        raise ValueError(
            f"{env!r} steps on the host (Gymnasium): it has no pure-JAX step to jit; pass a "
            "jaxdqn or gymnax environment"
        )
    if isinstance(env, str):
        environment, params = _made(env)
        env_id = env
    else:
        if isinstance(env, tuple) and len(env) == 2:
            environment, params = env
        elif hasattr(env, "step") and hasattr(env, "reset") and hasattr(env, "default_params"):
            environment, params = env, env.default_params
        else:
            raise ValueError(
                "env must be an environment id, an (env, params) pair or an environment, "
                f"got {env!r}"
            )
        for method in ("reset", "step", "num_actions", "observation_space"):
            if not hasattr(environment, method):
                raise ValueError(f"env {environment!r} lacks {method!r}: not a gymnax-protocol env")
        env_id = str(
            getattr(environment, "id", "")
            or getattr(environment, "name", type(environment).__name__)
        )
    _check_discrete(env_id, environment, params)
    return env_id, environment, params


@functools.lru_cache(maxsize=32)
def _made(env_id: str) -> tuple[Any, Any]:
    """``make(env_id)``, one object per id: environments are stateless, and runs on the same
    id then have equal plans, whose compiled programs the run layer reuses."""
    return make_env(env_id)


def _check_discrete(env_id: str, environment: Any, params: Any) -> None:
    """DQN picks one of ``n`` actions: refuse a continuous action space by name."""
    space_of = getattr(environment, "action_space", None)
    if space_of is None:
        return
    try:
        space = space_of(params)
    except TypeError:
        space = space_of()
    if not hasattr(space, "n"):
        raise ValueError(
            f"env {env_id!r}: its action space is {type(space).__name__}"
            f"{tuple(getattr(space, 'shape', ()) or ())}, not discrete; DQN chooses one of n "
            "actions"
        )
