"""Q-networks: an MLP for vector observations, a small CNN torso for images, dueling heads."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class QNetwork(nn.Module):
    """``obs [..., *obs_shape] -> Q [..., num_actions]``.

    Rank-3 observations (``H, W, C``) are images: ``uint8`` pixels are scaled to [0, 1] and
    pass through ``cnn_channels`` 3×3 stride-2 convolutions before the MLP. ``dueling``
    splits the last layer into a state value and mean-centred advantages (Wang et al., 2016).
    """

    num_actions: int
    net_arch: Sequence[int] = (64, 64)
    cnn_channels: Sequence[int] = (16, 32)
    dueling: bool = False
    image: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs.astype(jnp.float32)
        if self.image:
            if obs.dtype == jnp.uint8:
                x = x / 255.0
            batch_shape = x.shape[:-3]
            x = x.reshape((-1, *x.shape[-3:]))
            for channels in self.cnn_channels:
                x = nn.relu(nn.Conv(channels, (3, 3), strides=(2, 2), padding="SAME")(x))
            x = x.reshape((*batch_shape, -1))
        for width in self.net_arch:
            x = nn.relu(nn.Dense(width)(x))
        if not self.dueling:
            return nn.Dense(self.num_actions)(x)
        value = nn.Dense(1)(x)
        advantage = nn.Dense(self.num_actions)(x)
        return value + advantage - advantage.mean(axis=-1, keepdims=True)
