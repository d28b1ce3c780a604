"""``DQNConfig``: every hyperparameter of a DQN run, typed, frozen and validated when made.

Names and defaults follow Stable-Baselines3's ``DQN`` wherever it has the setting, so that
``DQNConfig(total_timesteps=400_000)`` is the tank report's run (SB3 defaults). Counts are in
environment steps summed over a seed's ``num_envs`` copies, as in SB3.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Literal, get_args

LossName = Literal["huber", "mse"]
OptimizerName = Literal["adam", "rmsprop", "sgd"]
ExplorationName = Literal["linear", "episode_decay", "boltzmann"]
PrngName = Literal["threefry", "rbg", "unsafe_rbg"]
InitName = Literal["torch", "lecun", "glorot"]
PaddingName = Literal["same", "valid"]


def sweepable(default: float) -> Any:
    """A field that changes no array shape and no step schedule: ``jaxdqn.sweep`` varies it
    inside one compilation (one float32 value per seed row, vmapped), and ``Hyper`` carries it.
    Declared here, on the field, and nowhere else."""
    return dataclasses.field(default=default, metadata={"sweepable": True})


INT32_MAX = 2**31 - 1
#: float32's smallest normal and largest finite values (``np.finfo(np.float32)``).
FLOAT32_TINY, FLOAT32_MAX = 1.1754943508222875e-38, 3.4028234663852886e38
#: The fields that hold a tuple of ints (lists from JSON and the CLI become tuples).
TUPLE_FIELDS = ("net_arch", "cnn_channels", "cnn_kernels", "cnn_strides")

#: One line per ``DQNConfig`` field: what it sets (the CLI's ``--help`` shows these).
FIELD_HELP: dict[str, str] = {
    "total_timesteps": "environment steps per seed (summed over its num_envs copies)",
    "num_envs": "parallel environment copies per seed",
    "learning_rate": "optimizer step size",
    "buffer_size": "replay transitions kept per seed (capped at total_timesteps)",
    "learning_starts": "steps collected before the first update",
    "batch_size": "transitions per gradient update",
    "tau": "target update weight: θ⁻ ← τθ + (1−τ)θ⁻ (1: hard copy; the Lunar Lander "
    "report's soft update at every learning step is tau=1e-3 with "
    "target_update_interval=train_freq)",
    "gamma": "discount factor",
    "train_freq": "update every this many vector-environment steps",
    "gradient_steps": "gradient updates each time the network is trained",
    "target_update_interval": "steps between target-network updates",
    "exploration": "linear (SB3's ε schedule), episode_decay (ε × epsilon_decay per episode) "
    "or boltzmann (softmax of Q / temperature)",
    "exploration_fraction": "fraction of the run over which linear ε decays",
    "exploration_after_warmup": "linear ε: start the decay at learning_starts (MinAtar's "
    "schedule) instead of at step 0 (SB3's)",
    "random_warmup": "act uniformly at random until learning_starts steps are done, as SB3 "
    "does (false: the ε schedule acts from the first step, as CleanRL and Keras-RL do)",
    "exploration_initial_eps": "ε at the start",
    "exploration_final_eps": "ε at the end of the decay (the floor for episode_decay)",
    "epsilon_decay": "episode_decay: ε multiplied by this after every episode",
    "temperature": "boltzmann: the softmax temperature",
    "max_grad_norm": "global gradient-norm clip (inf: no clipping)",
    "loss": "huber (SB3's smooth L1) or mse",
    "optimizer": "adam, rmsprop or sgd",
    "adam_eps": "the optimizer's ε (Adam's, or RMSProp's)",
    "rmsprop_decay": "rmsprop: decay of the squared-gradient average (PyTorch's alpha)",
    "rmsprop_centered": "rmsprop: divide by the gradient's variance, not its second moment",
    "rmsprop_momentum": "rmsprop: momentum of the scaled update (0: none)",
    "rmsprop_eps_in_sqrt": "rmsprop: ε inside the square root (optax's default); false adds "
    "it to the root, as PyTorch does",
    "double_dqn": "Double DQN targets (online network picks, target network values)",
    "dueling": "dueling head: state value plus mean-centred advantages",
    "n_steps": "n-step returns",
    "prioritized_replay": "proportional prioritized replay (Schaul et al. 2016): a per-seed sum "
    "tree, new transitions at the largest priority so far, priority (error + "
    "priority_epsilon)^priority_exponent, error |TD error| (C51: its cross-entropy)",
    "priority_exponent": "prioritized replay: α, how strongly priorities skew sampling "
    "(0: uniform)",
    "importance_sampling_exponent": "prioritized replay: β₀ of the importance weights "
    "(N·P(i))^-β, normalised by the batch's largest",
    "beta_annealing": "prioritized replay: anneal β linearly from β₀ to 1 over the run "
    "(Schaul et al.); false: β₀ throughout (Dopamine's Rainbow: 0.5)",
    "priority_epsilon": "prioritized replay: added to each error so no transition has priority 0",
    "num_atoms": "C51 (Bellemare et al. 2017): atoms of the return distribution (1: off, "
    "expected-value DQN); the loss is then the cross-entropy and `loss` is unused",
    "v_min": "C51: the support's lowest return",
    "v_max": "C51: the support's highest return",
    "noisy": "noisy networks (Fortunato et al. 2018, factorised Gaussian) for every dense "
    "layer, noise from the step's key, none in evaluation; exploration_initial_eps and "
    "exploration_final_eps must then be set (0 for noise alone)",
    "noisy_sigma0": "noisy networks: σ₀, the noise scale's initial value times √fan_in",
    "net_arch": "hidden layer sizes of the MLP, comma-separated",
    "cnn_channels": "conv layers' filters (ReLU) for image observations (rank 3, uint8 "
    "scaled to [0, 1]) before net_arch, comma-separated",
    "cnn_kernels": "conv kernel sizes, one per layer or one for all, comma-separated",
    "cnn_strides": "conv strides, one per layer or one for all, comma-separated",
    "cnn_padding": "conv padding: same (lax's SAME) or valid (none, as PyTorch's default)",
    "net_init": "weight initialisation: torch (SB3's), lecun (flax's) or glorot (Keras's)",
    "replay": "experience replay (false, the lecture's 'ER off': the buffer holds only the "
    "latest batch_size transitions and every update trains on exactly those)",
    "target_network": "a target network (false, 'TN off': targets from the online network)",
    "time_limit_as_terminal": "end an episode cut by the time limit as a termination (no "
    "bootstrap), as code without Gymnasium's truncated flag does; false: bootstrap from the "
    "final observation",
    "eval_freq": "greedy evaluation every this many steps (0: only at the end)",
    "eval_episodes": "episodes per in-loop evaluation",
    "seed_group_size": "seeds vmapped together; a seed's numbers depend on it, not on the "
    "seed or device count (none: chosen when training starts: on the CPU up to 8, halved "
    "while the group's learners exceed 16 MiB; on a GPU or TPU all of a device's seeds, "
    "halved until a group's batch fits in memory)",
    "prng_impl": "JAX PRNG implementation: threefry, rbg or unsafe_rbg",
}


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """A DQN run. Defaults are Stable-Baselines3's ``DQN`` defaults unless noted.

    Counts are environment steps summed over the ``num_envs`` copies of one seed. The fields
    are listed below from ``FIELD_HELP``, the one place their meaning is written (``jaxdqn
    train --help`` prints the same lines); a field of ``CHOICES`` takes one of its names.
    """

    total_timesteps: int = 100_000
    num_envs: int = 1
    learning_rate: float = sweepable(1e-4)
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 32
    tau: float = sweepable(1.0)
    gamma: float = sweepable(0.99)
    train_freq: int = 4
    gradient_steps: int = 1
    target_update_interval: int = 10_000
    exploration: ExplorationName = "linear"
    exploration_fraction: float = sweepable(0.1)
    exploration_after_warmup: bool = False
    random_warmup: bool = True
    exploration_initial_eps: float = sweepable(1.0)
    exploration_final_eps: float = sweepable(0.05)
    epsilon_decay: float = sweepable(0.995)
    temperature: float = sweepable(1.0)
    max_grad_norm: float = sweepable(10.0)
    loss: LossName = "huber"
    optimizer: OptimizerName = "adam"
    adam_eps: float = 1e-8
    rmsprop_decay: float = 0.9
    rmsprop_centered: bool = False
    rmsprop_momentum: float = 0.0
    rmsprop_eps_in_sqrt: bool = True
    double_dqn: bool = False
    dueling: bool = False
    n_steps: int = 1
    prioritized_replay: bool = False
    priority_exponent: float = sweepable(0.6)
    importance_sampling_exponent: float = sweepable(0.4)
    beta_annealing: bool = True
    priority_epsilon: float = 1e-6
    num_atoms: int = 1
    v_min: float = -10.0
    v_max: float = 10.0
    noisy: bool = False
    noisy_sigma0: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    cnn_channels: tuple[int, ...] = (16, 32)
    cnn_kernels: tuple[int, ...] = (3,)
    cnn_strides: tuple[int, ...] = (2,)
    cnn_padding: PaddingName = "same"
    net_init: InitName = "torch"
    replay: bool = True
    target_network: bool = True
    time_limit_as_terminal: bool = False
    eval_freq: int = 0
    eval_episodes: int = 10
    seed_group_size: int | None = None
    prng_impl: PrngName = "threefry"

    def __post_init__(self) -> None:
        # Accept lists for the tuple fields (JSON and CLI give lists).
        for name in TUPLE_FIELDS:
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
        self._validate()

    def _validate(self) -> None:
        def fail(name: str, why: str) -> None:
            raise ValueError(f"DQNConfig.{name}={getattr(self, name)!r}: {why}")

        for name, field in self.__dataclass_fields__.items():
            value = getattr(self, name)
            kind = field.type
            if kind in ("int",) and (isinstance(value, bool) or not isinstance(value, int)):
                fail(name, "must be an int")
            if kind in ("float",):
                if isinstance(value, bool) or not isinstance(value, int | float):
                    fail(name, "must be a number")
                if not math.isfinite(value) and not (name == "max_grad_norm" and value > 0):
                    fail(name, "must be finite")
                # The trainer computes in float32: a value that rounds to 0 or ±inf there is
                # not the value asked for (learning_rate=1e-50 would train nothing).
                if value != 0 and abs(value) < FLOAT32_TINY:
                    fail(name, f"underflows float32 (nonzero values must be >= {FLOAT32_TINY:.4g})")
                if math.isfinite(value) and abs(value) > FLOAT32_MAX:
                    fail(name, f"overflows float32 (at most {FLOAT32_MAX:.4g})")
            if kind in ("bool",) and not isinstance(value, bool):
                fail(name, "must be True or False")
            if kind == "int | None" and value is not None:
                if isinstance(value, bool) or not isinstance(value, int):
                    fail(name, "must be an int or None")
        positive = (
            "total_timesteps",
            "num_envs",
            "buffer_size",
            "batch_size",
            "train_freq",
            "gradient_steps",
            "target_update_interval",
            "n_steps",
            "eval_episodes",
            "seed_group_size",
        )
        for name in positive:
            if getattr(self, name) is not None and getattr(self, name) < 1:
                fail(name, "must be >= 1")
        # The trainer counts steps, updates and buffer rows in int32.
        for name, field in self.__dataclass_fields__.items():
            value = getattr(self, name)
            if field.type in ("int", "int | None") and value is not None and value > INT32_MAX:
                fail(name, f"must be <= {INT32_MAX:,} (2**31 - 1: steps are counted in int32)")
        for name in ("learning_starts", "eval_freq"):
            if getattr(self, name) < 0:
                fail(name, "must be >= 0")
        if self.learning_rate <= 0:
            fail("learning_rate", "must be > 0")
        if not 0.0 <= self.gamma <= 1.0:
            fail("gamma", "must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            fail("tau", "must be in (0, 1]")
        for name in ("exploration_initial_eps", "exploration_final_eps"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                fail(name, "must be in [0, 1]")
        if not 0.0 < self.exploration_fraction <= 1.0:
            fail("exploration_fraction", "must be in (0, 1]")
        if not 0.0 < self.epsilon_decay <= 1.0:
            fail("epsilon_decay", "must be in (0, 1]")
        if self.temperature <= 0:
            fail("temperature", "must be > 0")
        if not self.max_grad_norm > 0:
            fail("max_grad_norm", "must be > 0 (math.inf: no clipping)")
        if self.adam_eps <= 0:
            fail("adam_eps", "must be > 0")
        for name, allowed in CHOICES.items():
            if getattr(self, name) not in allowed:
                fail(name, f"must be one of {', '.join(allowed)}")
        for name in TUPLE_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 2**20 for v in value
            ):
                fail(name, "must be a tuple of positive ints (at most 2**20 each)")
        for name in ("cnn_kernels", "cnn_strides"):
            if len(getattr(self, name)) not in (1, len(self.cnn_channels)):
                fail(name, f"must hold one value or one per layer ({len(self.cnn_channels)})")
        if not 0.0 < self.rmsprop_decay < 1.0:
            fail("rmsprop_decay", "must be in (0, 1)")
        if not 0.0 <= self.rmsprop_momentum < 1.0:
            fail("rmsprop_momentum", "must be in [0, 1)")
        if self.total_timesteps < self.num_envs:
            fail("total_timesteps", f"must be >= num_envs ({self.num_envs})")
        if self.n_steps >= self.num_iterations:
            fail(
                "n_steps",
                f"must be below the run's {self.num_iterations:,} vector-environment steps "
                "(total_timesteps // num_envs): no update could sample an n-step return",
            )
        if self.total_timesteps + self.num_envs > INT32_MAX:
            fail("total_timesteps", f"plus num_envs must be <= {INT32_MAX:,} (int32 steps)")
        if self.replay and self.buffer_size < self.batch_size:
            fail("buffer_size", f"must be >= batch_size ({self.batch_size})")
        self._validate_rainbow(fail)

    def _validate_rainbow(self, fail: Any) -> None:
        """Prioritized replay, C51 and noisy networks."""
        for name in ("priority_exponent", "importance_sampling_exponent"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                fail(name, "must be in [0, 1]")
        if self.priority_epsilon <= 0:
            fail("priority_epsilon", "must be > 0 (a priority of 0 is never sampled again)")
        if self.prioritized_replay and not self.replay:
            fail("prioritized_replay", "needs replay=True (without replay nothing is sampled)")
        if self.num_atoms < 1:
            fail("num_atoms", "must be >= 1 (1: no distribution)")
        if self.num_atoms > 1 and not self.v_min < self.v_max:
            fail("v_min", f"must be < v_max ({self.v_max})")
        if self.noisy_sigma0 <= 0:
            fail("noisy_sigma0", "must be > 0")
        defaults = self.__dataclass_fields__
        eps_names = ("exploration_initial_eps", "exploration_final_eps")
        if (
            self.noisy
            and self.exploration == "linear"
            and all(getattr(self, name) == defaults[name].default for name in eps_names)
        ):
            fail(
                "noisy",
                "explores by its noise: set exploration_initial_eps and exploration_final_eps "
                "(0 and 0: noise alone, as Dopamine's full Rainbow; 0.01 and 0.01: Revisiting "
                "Rainbow's constant ε) instead of the ε-greedy defaults 1 → 0.05",
            )

    # -- derived quantities (in vector-environment steps, "iterations") ----------------------

    @property
    def num_iterations(self) -> int:
        """Vector-environment steps of the run: ``total_timesteps // num_envs``."""
        return self.total_timesteps // self.num_envs

    def replace(self, **changes: Any) -> DQNConfig:
        unknown = sorted(set(changes) - set(self.__dataclass_fields__))
        if unknown:
            raise ValueError(
                f"DQNConfig has no field(s) {', '.join(map(repr, unknown))}; "
                f"fields: {', '.join(self.__dataclass_fields__)}"
            )
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        for name in TUPLE_FIELDS:
            out[name] = list(out[name])
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DQNConfig:
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"DQNConfig has no field(s) {', '.join(map(repr, unknown))}")
        # A saved run without a field was trained before it existed: with flax's default
        # initialisation, and without the random warm-up.
        return cls(**{"net_init": "lecun", "random_warmup": False, **data})


#: The fields ``sweepable`` marks, in field order: ``jaxdqn.sweep`` vmaps them inside one
#: compilation; every other field of a grid is run as a separate compilation.
SWEEPABLE_FIELDS: tuple[str, ...] = tuple(
    field.name for field in dataclasses.fields(DQNConfig) if field.metadata.get("sweepable")
)

# The fields that take one of a fixed set of names, read from their ``Literal`` types: the
# type is the one place the names are written; validation and the CLI's choices use this.
_LITERALS = {
    "LossName": LossName,
    "OptimizerName": OptimizerName,
    "ExplorationName": ExplorationName,
    "PrngName": PrngName,
    "InitName": InitName,
    "PaddingName": PaddingName,
}
CHOICES: dict[str, tuple[str, ...]] = {
    field.name: get_args(_LITERALS[field.type])
    for field in dataclasses.fields(DQNConfig)
    if field.type in _LITERALS
}
DQNConfig.__doc__ += "\n" + "\n".join(
    f"    {name}: {FIELD_HELP[name]}" for name in DQNConfig.__dataclass_fields__
)
