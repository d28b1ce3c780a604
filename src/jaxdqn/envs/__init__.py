"""Pure-JAX environments and ``make``, the one way to build them by id."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from typing import Any

from jaxdqn.envs.core import Box, Discrete, Environment, EnvParams, EnvState, Space

# id -> (module, class name, constructor keyword arguments fixed by the id)
_REGISTRY: dict[str, tuple[str, str, dict[str, Any]]] = {
    "Maze-v0": ("jaxdqn.envs.maze", "Maze", {}),
    "Tank-v0": ("jaxdqn.envs.tank", "Tank", {}),
    "Reach-v0": ("jaxdqn.envs.reach", "Reach", {"image_observation": False}),
    "ReachImage-v0": ("jaxdqn.envs.reach", "Reach", {"image_observation": True}),
    "Acrobot-v1": ("jaxdqn.envs.acrobot", "Acrobot", {}),
    "BraxReacher-v0": ("jaxdqn.envs.brax_adapter", "BraxReacher", {}),
    "BraxReach-v0": ("jaxdqn.envs.brax_adapter", "BraxReach", {}),
}

ENV_IDS: tuple[str, ...] = tuple(_REGISTRY)
#: The ids that need no optional extra (the Brax ones need ``pip install jaxdqn[brax]``).
CORE_ENV_IDS: tuple[str, ...] = tuple(i for i in ENV_IDS if not i.startswith("Brax"))


def make(env_id: str, **overrides: Any) -> tuple[Environment, EnvParams]:
    """Build the environment ``env_id`` and its parameters.

    ``overrides`` may name any constructor option of the environment (static: it changes
    shapes, such as ``layout`` or ``image_size``) or any field of its ``EnvParams`` (array
    leaves that may differ across a vmapped sweep, such as ``set_point``). An unknown id, an
    unknown override or a value out of range raises ``ValueError`` naming it, before anything
    is compiled.
    """
    if env_id not in _REGISTRY:
        raise ValueError(f"unknown env_id {env_id!r}; valid ids: {', '.join(ENV_IDS)}")
    module_name, class_name, fixed = _REGISTRY[env_id]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name and error.name.split(".")[0] == "brax":
            raise ValueError(f"{env_id} needs Brax: pip install 'jaxdqn[brax]'") from error
        raise
    cls = getattr(module, class_name)
    ctor_names = [
        name
        for name, p in inspect.signature(cls.__init__).parameters.items()
        if name != "self"
        and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
        and name not in fixed
    ]
    ctor_kwargs = {k: v for k, v in overrides.items() if k in ctor_names}
    env = cls(**fixed, **ctor_kwargs)
    params = env.default_params
    param_names = [f.name for f in dataclasses.fields(params)]
    param_kwargs = {k: v for k, v in overrides.items() if k not in ctor_kwargs}
    unknown = sorted(k for k in param_kwargs if k not in param_names)
    if unknown:
        raise ValueError(
            f"{env_id}: unknown override(s) {', '.join(repr(k) for k in unknown)}; "
            f"constructor options: {', '.join(ctor_names) or '(none)'}; "
            f"parameters: {', '.join(param_names)}"
        )
    if param_kwargs:
        params = params.replace(**param_kwargs)
    env.check_params(params)
    return env, params


__all__ = [
    "CORE_ENV_IDS",
    "ENV_IDS",
    "Box",
    "Discrete",
    "EnvParams",
    "EnvState",
    "Environment",
    "Space",
    "make",
]
