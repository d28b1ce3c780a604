"""jaxdqn: whole DQN training runs, jitted and vmapped over many seeds.

Importing jaxdqn changes nothing in the process: no JAX setting, no flag, no signal handler,
no registry. The first ``train``, ``sweep``, ``evaluate`` or ``make_train`` applies the
process settings that speed needs (``jaxdqn.configure`` chooses them; ``process.py``). The
names below are loaded when first used, so ``import jaxdqn`` is quick.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_EXPORTS: dict[str, str] = {
    "ENV_IDS": "jaxdqn.envs",
    "make": "jaxdqn.envs",
    "SWEEPABLE_FIELDS": "jaxdqn.config",
    "DQNConfig": "jaxdqn.config",
    "GymnasiumEnv": "jaxdqn.envs.to_gymnasium",
    "JaxVectorEnv": "jaxdqn.envs.to_gymnasium",
    "register_gymnasium_envs": "jaxdqn.envs.to_gymnasium",
    "Hyper": "jaxdqn.dqn.update",
    "make_train": "jaxdqn.dqn.train",
    "QLearningConfig": "jaxdqn.tabular.qlearning",
    "TabularResult": "jaxdqn.tabular.qlearning",
    "train_tabular": "jaxdqn.tabular.qlearning",
    "greedy_success": "jaxdqn.tabular.analysis",
    "RunOptions": "jaxdqn.options",
    "TrainResult": "jaxdqn.io.results",
    "configure": "jaxdqn.process",
    "configure_cpu_devices": "jaxdqn.devices",
    "device_status": "jaxdqn.devices",
    "evaluate": "jaxdqn.api",
    "gymnasium_reset_seed": "jaxdqn.run.host",
    "network": "jaxdqn.api",
    "policy": "jaxdqn.api",
    "q_values": "jaxdqn.api",
    "seed_params": "jaxdqn.api",
    "sweep": "jaxdqn.api",
    "train": "jaxdqn.api",
    "trained_env": "jaxdqn.api",
    "presets": "jaxdqn.presets",
}

__all__ = [
    "ENV_IDS",
    "SWEEPABLE_FIELDS",
    "DQNConfig",
    "GymnasiumEnv",
    "Hyper",
    "JaxVectorEnv",
    "QLearningConfig",
    "RunOptions",
    "TabularResult",
    "TrainResult",
    "__version__",
    "configure",
    "configure_cpu_devices",
    "device_status",
    "evaluate",
    "greedy_success",
    "gymnasium_reset_seed",
    "make",
    "make_train",
    "network",
    "policy",
    "presets",
    "q_values",
    "register_gymnasium_envs",
    "seed_params",
    "sweep",
    "train",
    "train_tabular",
    "trained_env",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'jaxdqn' has no attribute {name!r}")
    loaded = importlib.import_module(module)
    value = loaded if name == "presets" else getattr(loaded, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # what a type checker and an editor see
    from jaxdqn import presets
    from jaxdqn.api import evaluate, policy, q_values, seed_params, sweep, train, trained_env
    from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
    from jaxdqn.devices import configure_cpu_devices, device_status
    from jaxdqn.dqn.train import make_train
    from jaxdqn.dqn.update import Hyper
    from jaxdqn.envs import ENV_IDS, make
    from jaxdqn.envs.to_gymnasium import GymnasiumEnv, JaxVectorEnv, register_gymnasium_envs
    from jaxdqn.io.results import TrainResult
    from jaxdqn.options import RunOptions
    from jaxdqn.process import configure
    from jaxdqn.tabular.analysis import greedy_success
    from jaxdqn.tabular.qlearning import QLearningConfig, TabularResult, train_tabular
