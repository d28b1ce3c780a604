"""Configs users already know, as data: each a ``DQNConfig`` whose every value a test pins
to its source (``tests/test_presets.py``, ``tests/test_rainbow_presets.py``). Start from one
and ``replace`` what a run changes, e.g. ``presets.CLEANRL.replace(total_timesteps=100_000)``."""

from __future__ import annotations

import math

from jaxdqn.config import DQNConfig

#: CleanRL's ``cleanrl/dqn_jax.py`` (``Args`` and the script): an MLP 120-84 with flax's
#: default initialisation, Adam 2.5e-4 without gradient clipping, buffer 10,000, batch 128,
#: γ 0.99, the target copied (τ 1) every 500 steps, an update every 10 steps after 10,000,
#: ε 1 → 0.05 over half the run, the mean squared TD error; 500,000 steps.
CLEANRL = DQNConfig(
    total_timesteps=500_000,
    learning_rate=2.5e-4,
    num_envs=1,
    buffer_size=10_000,
    gamma=0.99,
    tau=1.0,
    target_update_interval=500,
    batch_size=128,
    exploration_initial_eps=1.0,
    exploration_final_eps=0.05,
    exploration_fraction=0.5,
    learning_starts=10_000,
    train_freq=10,
    loss="mse",
    optimizer="adam",
    adam_eps=1e-8,
    max_grad_norm=math.inf,
    net_arch=(120, 84),
    net_init="lecun",
    random_warmup=False,  # ε-greedy (linear_schedule) from the first step
)

#: The MinAtar paper's DQN, ``examples/dqn.py`` of kenjyoung/MinAtar (4241f24): one
#: 16-filter 3×3 stride-1 VALID conv and a 128-unit layer (PyTorch's initialisation),
#: centered RMSProp without momentum (lr 2.5e-4, squared-gradient decay 0.95, ε 0.01 added to
#: the root), no gradient clipping, replay 100,000, batch 32, an update every frame, the
#: target copied every 1,000 updates (every 1,000 steps once learning has started), γ 0.99,
#: the Huber loss, uniform-random actions for the first 5,000 frames, then ε 1 → 0.1 over the
#: next 100,000; 5,000,000 frames. For another budget, keep ``exploration_fraction *
#: total_timesteps`` at 100,000.
MINATAR = DQNConfig(
    total_timesteps=5_000_000,
    buffer_size=100_000,
    batch_size=32,
    train_freq=1,
    target_update_interval=1_000,
    learning_starts=5_000,
    random_warmup=True,
    exploration_after_warmup=True,
    exploration_initial_eps=1.0,
    exploration_final_eps=0.1,
    exploration_fraction=100_000 / 5_000_000,
    gamma=0.99,
    loss="huber",
    optimizer="rmsprop",
    learning_rate=2.5e-4,
    rmsprop_decay=0.95,
    rmsprop_centered=True,
    rmsprop_eps_in_sqrt=False,
    adam_eps=0.01,
    max_grad_norm=math.inf,
    net_arch=(128,),
    cnn_channels=(16,),
    cnn_kernels=(3,),
    cnn_strides=(1,),
    cnn_padding="valid",
    net_init="torch",
)

# --------------------------------------------------------------------------------------------
# The Rainbow family on MinAtar and Atari (docs/algorithms/rainbow.md has the long story)
# --------------------------------------------------------------------------------------------

#: What Dopamine's MinAtar configs (dopamine/labs/environments/minatar/*.gin) and Revisiting
#: Rainbow's (revisiting_rainbow/Configs/*.gin) share: 10 iterations of 1,000,000 training
#: steps, replay 100,000, batch 32, γ 0.99, an update every 4 steps after 1,000, the target
#: copied every 1,000, Adam (ε 3.125e-4) without clipping, and the MinAtar network: one
#: 16-filter 3×3 stride-1 SAME conv (flax's ``nn.Conv`` default), no hidden layer, Glorot-
#: uniform weights (``xavier_uniform``; Revisiting Rainbow's ``variance_scaling(1, fan_avg,
#: uniform)``, the same) and zero biases.
_MINATAR_SHARED = {
    "total_timesteps": 10 * 1_000_000,
    "buffer_size": 100_000,
    "batch_size": 32,
    "gamma": 0.99,
    "learning_starts": 1_000,
    "train_freq": 4,
    "target_update_interval": 1_000,
    "optimizer": "adam",
    "adam_eps": 3.125e-4,
    "max_grad_norm": math.inf,
    "net_arch": (),
    "cnn_channels": (16,),
    "cnn_kernels": (3,),
    "cnn_strides": (1,),
    "cnn_padding": "same",
    "net_init": "glorot",
}
#: Dopamine's ``linearly_decaying_epsilon`` with ``JaxDQNAgent``'s defaults: ε = 1 through
#: the 1,000 warm-up steps, then linear to 0.01 over 250,000 steps.
_DOPAMINE_EPSILON = {
    "random_warmup": True,
    "exploration_after_warmup": True,
    "exploration_initial_eps": 1.0,
    "exploration_final_eps": 0.01,
    "exploration_fraction": 250_000 / 10_000_000,
}
#: Dopamine's prioritized replay as its Rainbow agents use it: priority √(loss + 1e-10)
#: (α 0.5, ε 1e-10), weights 1/√P normalised by the batch's largest (β 0.5, no schedule).
_DOPAMINE_PER = {
    "prioritized_replay": True,
    "priority_exponent": 0.5,
    "importance_sampling_exponent": 0.5,
    "beta_annealing": False,
    "priority_epsilon": 1e-10,
}

#: Dopamine's MinAtar DQN (``dopamine/labs/environments/minatar/dqn_<game>.gin``, the same
#: for every game): ``_MINATAR_SHARED``, lr 2.5e-4, ``JaxDQNAgent``'s default ``loss_type``
#: "mse" and ε schedule. No jaxdqn field: ``epsilon_eval`` 0.001 (jaxdqn evaluates greedily,
#: or with ``evaluate(..., epsilon=0.001)``); Dopamine's warm-up counts ``add_count > 1000``
#: (jaxdqn: ``steps > learning_starts``, the same step).
DOPAMINE_MINATAR_DQN = DQNConfig(
    **_MINATAR_SHARED, **_DOPAMINE_EPSILON, learning_rate=2.5e-4, loss="mse", n_steps=1
)

#: Dopamine's MinAtar Rainbow (``rainbow_<game>.gin``: ``JaxRainbowAgent``, C51 + PER +
#: 3-step, no noisy, dueling or double): 51 atoms on [-100, 100], lr 2.5e-4, Dopamine's PER
#: (``_DOPAMINE_PER``). The gin sizes the replay through ``OutOfGraphPrioritizedReplayBuffer``
#: (100,000 × 32), which today's JAX agent no longer builds; jaxdqn takes those values.
DOPAMINE_MINATAR_RAINBOW = DQNConfig(
    **_MINATAR_SHARED,
    **_DOPAMINE_EPSILON,
    **_DOPAMINE_PER,
    learning_rate=2.5e-4,
    n_steps=3,
    num_atoms=51,
    v_min=-100.0,
    v_max=100.0,
)

#: Revisiting Rainbow's MinAtar Rainbow (``revisiting_rainbow/Configs/rainbow_<game>.gin``,
#: the same for every game; ``Agents/rainbow_agent_new.py``): C51 (51 atoms, [-100, 100]),
#: Dopamine's PER, 3-step, noisy, dueling, double, Adam lr 1e-4. With ``noisy`` its agent
#: swaps the ε schedule for ``identity_epsilon``: a constant ε = ``epsilon_train`` 0.01 from
#: the first step (no random warm-up). Its noisy layers start σ at 0.1/√fan_in (σ₀ 0.1).
#: Not followed: its ``NoisyNetwork`` draws the noise once, on the first call, into a global
#: (``prn_inf``) and reuses it for ever after; jaxdqn draws fresh noise at every step.
REVISITING_RAINBOW = DQNConfig(
    **_MINATAR_SHARED,
    **_DOPAMINE_PER,
    learning_rate=1e-4,
    n_steps=3,
    num_atoms=51,
    v_min=-100.0,
    v_max=100.0,
    noisy=True,
    noisy_sigma0=0.1,
    dueling=True,
    double_dqn=True,
    random_warmup=False,
    exploration_initial_eps=0.01,
    exploration_final_eps=0.01,
)

#: Revisiting Rainbow's MinAtar DQN per game (``Configs/dqn_<game>.gin``, ``Agents/
#: dqn_agent_new.py``): ``_MINATAR_SHARED``, lr 2.5e-4, 1-step, uniform replay, Dopamine's ε
#: schedule; ``mse_inf`` True (the squared loss) except on Asterix (False: Huber).
REVISITING_DQN = {
    game: DQNConfig(
        **_MINATAR_SHARED,
        **_DOPAMINE_EPSILON,
        learning_rate=2.5e-4,
        n_steps=1,
        loss="huber" if game == "asterix" else "mse",
    )
    for game in ("asterix", "breakout", "freeway", "space_invaders", "seaquest")
}

#: Dopamine's JAX full Rainbow on Atari (``dopamine/jax/agents/full_rainbow/configs/
#: full_rainbow.gin``, ``full_rainbow_agent.py``, ``networks.FullRainbowNetwork``): noisy
#: (σ₀ 0.1), dueling, double, C51 (51 atoms, [-10, 10]), Dopamine's PER, 3-step, Adam 6.25e-5
#: (ε 1.5e-4), replay 1,000,000 × 32, learning after 20,000 steps, an update every 4, the
#: target every 8,000, ε 0 throughout (``zero_epsilon`` when noisy), 200 × 250,000 steps; the
#: Nature torso (32, 64, 64 filters, 8/4/3 kernels, 4/2/1 strides, SAME) and a 512-unit noisy
#: layer. No jaxdqn field: the Atari preprocessing (4-frame stacks, sticky actions 0.25, 27,000
#: steps per episode: the environment's business), ``epsilon_eval`` 0.001.
DOPAMINE_FULL_RAINBOW = DQNConfig(
    **_DOPAMINE_PER,
    total_timesteps=200 * 250_000,
    gamma=0.99,
    n_steps=3,
    learning_starts=20_000,
    train_freq=4,
    target_update_interval=8_000,
    random_warmup=False,
    exploration_initial_eps=0.0,
    exploration_final_eps=0.0,
    noisy=True,
    noisy_sigma0=0.1,
    dueling=True,
    double_dqn=True,
    num_atoms=51,
    v_min=-10.0,
    v_max=10.0,
    optimizer="adam",
    learning_rate=6.25e-5,
    adam_eps=1.5e-4,
    max_grad_norm=math.inf,
    buffer_size=1_000_000,
    batch_size=32,
    net_arch=(512,),
    cnn_channels=(32, 64, 64),
    cnn_kernels=(8, 4, 3),
    cnn_strides=(4, 2, 1),
    cnn_padding="same",
    net_init="glorot",
)


def names() -> list[str]:
    """Every preset as ``by_name`` and ``jaxdqn train --preset`` spell it: the lower-case
    name, and ``name:game`` for a preset given per game."""
    found = []
    for name in __all__:
        if name in ("by_name", "names"):
            continue
        value = globals()[name]
        if isinstance(value, dict):
            found += [f"{name.lower()}:{game}" for game in value]
        else:
            found.append(name.lower())
    return found


def by_name(name: str) -> DQNConfig:
    """The preset ``name`` (one of ``names()``, case ignored), e.g. ``"minatar"`` or
    ``"revisiting_dqn:breakout"``; a ``ValueError`` lists the names otherwise."""
    key, _, game = str(name).lower().partition(":")
    value = globals().get(key.upper()) if key.upper() in __all__ else None
    if isinstance(value, dict):
        value = value.get(game)
    elif game:
        value = None
    if not isinstance(value, DQNConfig):
        raise ValueError(f"preset {name!r} is not one of {', '.join(names())}")
    return value


__all__ = [
    "CLEANRL",
    "DOPAMINE_FULL_RAINBOW",
    "DOPAMINE_MINATAR_DQN",
    "DOPAMINE_MINATAR_RAINBOW",
    "MINATAR",
    "REVISITING_DQN",
    "REVISITING_RAINBOW",
    "by_name",
    "names",
]
