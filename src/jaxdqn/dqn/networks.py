"""Q-networks: an MLP for vector observations, a small CNN torso for images, dueling heads,
C51's categorical heads and noisy layers."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import flax.linen as nn
import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from jaxdqn.config import DQNConfig

#: ``DQNConfig.net_init``: how weights and biases are drawn.
#:
#: - ``"torch"``: PyTorch's ``nn.Linear`` / ``nn.Conv2d`` default, which Stable-Baselines3's DQN
#:   keeps: weights and biases uniform in ``±1/√fan_in`` (``kaiming_uniform(a=√5)``).
#: - ``"lecun"``: flax's default: weights LeCun-normal (truncated, variance ``1/fan_in``),
#:   biases zero.
#: - ``"glorot"``: Keras's default (the Acrobot paper's Keras-RL): Glorot-uniform weights,
#:   zero biases.
INITS: tuple[str, ...] = ("torch", "lecun", "glorot")


def _uniform(bound: float) -> Callable:
    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


def layer_initializers(init: str, fan_in: int) -> dict[str, Callable]:
    """``kernel_init`` and ``bias_init`` of one layer whose inputs number ``fan_in``."""
    if fan_in < 1:
        raise ValueError(f"a layer with {fan_in} inputs: the observation has no features")
    if init == "torch":
        # variance_scaling(1/3, fan_in, uniform) draws from ±sqrt(3 · (1/3) / fan_in).
        return {
            "kernel_init": nn.initializers.variance_scaling(1 / 3, "fan_in", "uniform"),
            "bias_init": _uniform(1 / math.sqrt(fan_in)),
        }
    if init == "lecun":
        return {"kernel_init": nn.initializers.lecun_normal(), "bias_init": nn.initializers.zeros}
    if init == "glorot":
        return {
            "kernel_init": nn.initializers.glorot_uniform(),
            "bias_init": nn.initializers.zeros,
        }
    raise ValueError(f"init={init!r} is not an initialisation; valid: {', '.join(INITS)}")


def _patches(x: jax.Array, kernel: int, stride: int, padding: str) -> jax.Array:
    """``[N, H, W, C] -> [N, Ho, Wo, k·k·C]``: the ``k×k`` patches at ``stride``, padded as
    ``lax`` pads ``SAME`` (or not at all, ``VALID``), features ordered ``(kh, kw, C)`` like a
    flattened ``HWIO`` kernel."""
    n, h, w, c = x.shape
    if padding == "same":
        ho, wo = -(-h // stride), -(-w // stride)
        pad_h = max((ho - 1) * stride + kernel - h, 0)
        pad_w = max((wo - 1) * stride + kernel - w, 0)
        x = jnp.pad(
            x,
            ((0, 0), (pad_h // 2, pad_h - pad_h // 2), (pad_w // 2, pad_w - pad_w // 2), (0, 0)),
        )
    else:
        ho, wo = (h - kernel) // stride + 1, (w - kernel) // stride + 1
    cols = []
    for i in range(kernel):
        for j in range(kernel):
            end = (n, i + stride * (ho - 1) + 1, j + stride * (wo - 1) + 1, c)
            cols.append(jax.lax.slice(x, (0, i, j, 0), end, (1, stride, stride, 1)))
    return jnp.concatenate(cols, axis=-1)


class ConvLayer(nn.Module):
    """``nn.Conv(features, (k, k), strides=(s, s), padding=...)`` on ``[N, H, W, C]``, with its
    parameters (``kernel [k, k, C, features]``, ``bias [features]``, drawn in its order)."""

    features: int
    kernel_init: Callable
    bias_init: Callable
    kernel: int = 3
    stride: int = 2
    padding: str = "same"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        shape = (self.kernel, self.kernel, x.shape[-1], self.features)
        kernel = self.param("kernel", self.kernel_init, shape, jnp.float32)
        bias = self.param("bias", self.bias_init, (self.features,), jnp.float32)
        # im2col: under vmap, grouped convs are slow on XLA:CPU (benchmarks/image_throughput.py).
        patches = _patches(x, self.kernel, self.stride, self.padding)
        y = patches.reshape(-1, patches.shape[-1]) @ kernel.reshape(-1, self.features) + bias
        return y.reshape((*patches.shape[:-1], self.features))


def flax_conv(features: int, *, kernel: int, stride: int, padding: str, **kwargs) -> nn.Module:
    """``nn.Conv`` (``lax.conv_general_dilated``) as a ``QNetwork.conv``: the same parameters
    as ``ConvLayer``, the same function to float32 rounding (``kwargs``: its ``name`` and
    initialisers)."""
    return nn.Conv(features, (kernel, kernel), (stride, stride), padding.upper(), **kwargs)


def conv_specs(
    channels: Sequence[int], kernels: Sequence[int], strides: Sequence[int]
) -> list[tuple[int, int, int]]:
    """``(features, kernel, stride)`` per conv layer; a one-value ``kernels`` or ``strides``
    applies to every layer."""

    def per_layer(values: Sequence[int]) -> list[int]:
        return list(values) * len(channels) if len(values) == 1 else list(values)

    return list(zip(channels, per_layer(kernels), per_layer(strides), strict=True))


#: ``NoisyDense`` applies its noise without forming the noisy kernel on at most this many
#: rows (an observation per environment, when acting), and forms it on more (a batch, when
#: learning). Rainbow's 1,600 × 357 heads on XLA:CPU: one row 0.18 ms unformed against 1.4
#: ms formed; a batch of 32 and its gradient cost more unformed (an update 16.6 ms against
#: 6.9; docs/benchmarks.md, *Rainbow*). The choice reads the shape one seed sees, so it does
#: not depend on how many seeds are vmapped.
FACTORISED_ROWS = 4


def _scaled(u: jax.Array) -> jax.Array:
    return jnp.sign(u) * jnp.sqrt(jnp.abs(u))


class NoisyDense(nn.Module):
    """A factorised-Gaussian noisy layer (Fortunato et al., 2018): ``y = x(μ_W + σ_W ⊙ f(p)
    f(q)ᵀ) + μ_b + σ_b ⊙ f(q)``, ``f(u) = sgn(u)√|u|``, ``p [in]`` and ``q [out]`` standard
    normal, drawn once per call from the ``"noise"`` rng (one draw for the whole batch); without
    that rng the layer is its mean (evaluation, as Dopamine's ``eval_mode``). ``μ`` starts
    uniform in ``±1/√in``, ``σ`` at ``sigma0/√in`` (the paper's §3.2).

    ``f(p)`` and ``f(q)`` drawn ahead can be given back as the ``"noise"`` collection
    (``noise_in``, ``noise_out``; :func:`draw_noise`), in place of the rng."""

    features: int
    sigma0: float = 0.5

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        fan_in = x.shape[-1]
        mean_init = _uniform(1 / math.sqrt(fan_in))
        sigma_init = nn.initializers.constant(self.sigma0 / math.sqrt(fan_in))
        kernel_mu = self.param("kernel_mu", mean_init, (fan_in, self.features))
        kernel_sigma = self.param("kernel_sigma", sigma_init, (fan_in, self.features))
        bias_mu = self.param("bias_mu", mean_init, (self.features,))
        bias_sigma = self.param("bias_sigma", sigma_init, (self.features,))
        if self.has_variable("noise", "noise_in"):
            noise_in = self.get_variable("noise", "noise_in")
            noise_out = self.get_variable("noise", "noise_out")
        elif not self.has_rng("noise"):
            return x @ kernel_mu + bias_mu
        else:
            key_in, key_out = jax.random.split(self.make_rng("noise"))
            noise_in = _scaled(jax.random.normal(key_in, (fan_in,)))
            noise_out = _scaled(jax.random.normal(key_out, (self.features,)))
            if self.is_mutable_collection("noise"):
                self.put_variable("noise", "noise_in", noise_in)
                self.put_variable("noise", "noise_out", noise_out)
        if math.prod(x.shape[:-1]) <= FACTORISED_ROWS:
            # x (μ + σ ⊙ p qᵀ) = x μ + ((x ⊙ p) σ) ⊙ q, the kernel never formed: on a few
            # rows (acting) forming it costs more than the product.
            noisy = ((x * noise_in) @ kernel_sigma) * noise_out
            return x @ kernel_mu + noisy + bias_mu + bias_sigma * noise_out
        kernel = kernel_mu + kernel_sigma * jnp.outer(noise_in, noise_out)
        return x @ kernel + bias_mu + bias_sigma * noise_out


class QNetwork(nn.Module):
    """``obs [..., *obs_shape] -> Q [..., num_actions]``.

    Rank-3 observations (``H, W, C``) are images: ``uint8`` pixels are scaled to [0, 1] and
    pass through the convolutions ``cnn_channels`` × ``cnn_kernels`` × ``cnn_strides``
    (``cnn_padding`` "same" or "valid"; 3×3 stride-2 "same" by default) before the MLP. ``dueling``
    splits the last layer into a state value and mean-centred advantages (Wang et al., 2016).
    ``net_init``: one of ``INITS``. ``num_atoms > 1``: C51's heads, logits ``[..., A, N]``
    over the support ``linspace(v_min, v_max, N)``, and ``Q = Σ softmax(logits) z`` (what
    the call returns unless ``return_logits``). ``noisy``: every dense layer a ``NoisyDense``
    (noise from the ``"noise"`` rng, none without it). ``conv`` makes each conv layer, called as ``ConvLayer``
    is (``conv(features, kernel=, stride=, padding=, name=, kernel_init=, bias_init=)``):
    another way to apply the same parameters (``flax_conv``; a benchmark's candidates).
    """

    num_actions: int
    net_arch: Sequence[int] = (64, 64)
    cnn_channels: Sequence[int] = (16, 32)
    dueling: bool = False
    image: bool = False
    net_init: str = "torch"
    cnn_kernels: Sequence[int] = (3,)
    cnn_strides: Sequence[int] = (2,)
    cnn_padding: str = "same"
    conv: Callable[..., nn.Module] = ConvLayer
    num_atoms: int = 1
    v_min: float = -10.0
    v_max: float = 10.0
    noisy: bool = False
    noisy_sigma0: float = 0.5

    def _dense(self, features: int, x: jax.Array) -> jax.Array:
        if self.noisy:
            return NoisyDense(features, self.noisy_sigma0)(x)
        return nn.Dense(features, **layer_initializers(self.net_init, x.shape[-1]))(x)

    @nn.compact
    def __call__(self, obs: jax.Array, return_logits: bool = False) -> jax.Array:
        x = obs.astype(jnp.float32)
        if self.image:
            if obs.dtype == jnp.uint8:
                x = x / 255.0
            batch_shape = x.shape[:-3]
            x = x.reshape((-1, *x.shape[-3:]))
            layers = conv_specs(self.cnn_channels, self.cnn_kernels, self.cnn_strides)
            for i, (channels, kernel, stride) in enumerate(layers):
                inits = layer_initializers(self.net_init, kernel * kernel * x.shape[-1])
                conv = self.conv(
                    channels,
                    kernel=kernel,
                    stride=stride,
                    padding=self.cnn_padding,
                    name=f"Conv_{i}",
                    **inits,
                )
                x = nn.relu(conv(x))
            x = x.reshape((*batch_shape, -1))
        for width in self.net_arch:
            x = nn.relu(self._dense(width, x))
        if self.num_atoms > 1:
            return self._categorical_head(x, return_logits)
        if not self.dueling:
            return self._dense(self.num_actions, x)
        value = self._dense(1, x)
        advantage = self._dense(self.num_actions, x)
        return value + advantage - advantage.mean(axis=-1, keepdims=True)

    def _categorical_head(self, x: jax.Array, return_logits: bool) -> jax.Array:
        """C51: logits ``[..., A, N]`` (dueling: a value distribution plus mean-centred
        advantages, per atom, as Dopamine's), or ``Q [..., A]``."""
        shape = (*x.shape[:-1], self.num_actions, self.num_atoms)
        if self.dueling:
            value = self._dense(self.num_atoms, x)[..., None, :]
            advantage = self._dense(self.num_actions * self.num_atoms, x).reshape(shape)
            logits = value + advantage - advantage.mean(axis=-2, keepdims=True)
        else:
            logits = self._dense(self.num_actions * self.num_atoms, x).reshape(shape)
        if return_logits:
            return logits
        z = jnp.linspace(self.v_min, self.v_max, self.num_atoms, dtype=jnp.float32)
        return jnp.sum(jax.nn.softmax(logits, axis=-1) * z, axis=-1)


def draw_noise(network: nn.Module, variables: Any, obs: jax.Array, rngs: dict) -> Any:
    """The ``"noise"`` collection ``network.apply(variables, obs, rngs=rngs)`` draws: each
    noisy layer's ``f(p)``, ``f(q)``, to give back as ``{**variables, "noise": drawn}`` for
    the same numbers. ``obs`` gives only shapes: one row is enough (the forward itself is not
    used, and XLA drops it)."""
    _, drawn = network.apply(variables, obs, rngs=rngs, mutable=["noise"])
    return drawn["noise"]


def q_network(config: DQNConfig, num_actions: int, image: bool) -> QNetwork:
    """The Q-network ``config`` describes, for ``num_actions`` actions."""
    return QNetwork(
        num_actions=num_actions,
        net_arch=config.net_arch,
        cnn_channels=config.cnn_channels,
        dueling=config.dueling,
        image=image,
        net_init=config.net_init,
        cnn_kernels=config.cnn_kernels,
        cnn_strides=config.cnn_strides,
        cnn_padding=config.cnn_padding,
        num_atoms=config.num_atoms,
        v_min=config.v_min,
        v_max=config.v_max,
        noisy=config.noisy,
        noisy_sigma0=config.noisy_sigma0,
    )
