"""jaxdqn: whole DQN training runs, jitted and vmapped over many seeds."""

from jaxdqn.envs import ENV_IDS, make

__version__ = "0.1.0"

__all__ = ["ENV_IDS", "__version__", "make"]
