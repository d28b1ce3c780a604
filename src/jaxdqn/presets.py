"""Configs users already know, as data: each a ``DQNConfig`` whose every value a test pins
to its source (``tests/training/test_presets.py``). Start from one and ``replace`` what a
run changes, e.g. ``presets.CLEANRL.replace(total_timesteps=100_000)``."""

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

__all__ = ["CLEANRL", "MINATAR"]
