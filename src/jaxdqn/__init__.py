"""jaxdqn: whole DQN training runs, jitted and vmapped over many seeds."""

from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
from jaxdqn.envs import ENV_IDS, make
from jaxdqn.results import TrainResult
from jaxdqn.train import evaluate, sweep, train

__version__ = "0.1.0"

__all__ = [
    "ENV_IDS",
    "SWEEPABLE_FIELDS",
    "DQNConfig",
    "TrainResult",
    "__version__",
    "evaluate",
    "make",
    "sweep",
    "train",
]
