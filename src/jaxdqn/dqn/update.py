"""The DQN update: targets, loss, optimizer, exploration — pure functions of one seed."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
from jaxdqn.dqn import distributional
from jaxdqn.dqn.buffer import Batch


def _from_config(cls, config: DQNConfig, **overrides: Any) -> Hyper:
    """The config's sweepable values (``overrides`` replacing some) as float32 scalars."""
    values = {name: getattr(config, name) for name in SWEEPABLE_FIELDS}
    values.update(overrides)
    return cls(**{k: jnp.asarray(v, jnp.float32) for k, v in values.items()})


#: The sweepable hyperparameters of one seed (float32 scalars; vmapped across a sweep): one
#: field per ``config.SWEEPABLE_FIELDS`` entry, made from that tuple so the two cannot differ.
Hyper = struct.dataclass(
    type(
        "Hyper",
        (),
        {
            "__annotations__": dict.fromkeys(SWEEPABLE_FIELDS, jax.Array),
            "__module__": __name__,
            "__doc__": "The sweepable hyperparameters of one seed: ``config.SWEEPABLE_FIELDS``.",
            "from_config": classmethod(_from_config),
        },
    )
)


def make_optimizer(
    config: DQNConfig, learning_rate: Any = None, max_grad_norm: Any = None
) -> optax.GradientTransformation:
    """Gradient-norm clipping then the optimizer.

    Learning rate and clip norm are injected hyperparameters: ``init`` stores the values it
    is built with in the optimizer state and ``update`` reads them from there, so each seed
    of a sweep (built with its own traced values) carries its own.
    """
    learning_rate = config.learning_rate if learning_rate is None else learning_rate
    max_grad_norm = config.max_grad_norm if max_grad_norm is None else max_grad_norm

    def build(learning_rate: jax.Array, max_grad_norm: jax.Array) -> optax.GradientTransformation:
        if config.optimizer == "adam":
            inner = optax.adam(learning_rate, eps=config.adam_eps)
        elif config.optimizer == "rmsprop":
            inner = optax.rmsprop(
                learning_rate,
                decay=config.rmsprop_decay,
                eps=config.adam_eps,
                eps_in_sqrt=config.rmsprop_eps_in_sqrt,
                centered=config.rmsprop_centered,
                momentum=config.rmsprop_momentum or None,  # 0: no trace (the default chain)
            )
        else:
            inner = optax.sgd(learning_rate)
        return optax.chain(optax.clip_by_global_norm(max_grad_norm), inner)

    return optax.inject_hyperparams(build)(learning_rate=learning_rate, max_grad_norm=max_grad_norm)


def td_target(
    batch: Batch,
    next_q_target: jax.Array,
    next_q_online: jax.Array | None,
) -> jax.Array:
    """``R + γ^k max_a Q⁻(s', a)``; double DQN evaluates the online argmax with ``Q⁻``.

    ``batch.discount`` is 0 for terminated transitions (no bootstrap) and ``γ^k`` otherwise:
    a truncated transition bootstraps from its final observation.
    """
    if next_q_online is None:
        next_value = next_q_target.max(axis=-1)
    else:
        best = next_q_online.argmax(axis=-1)
        next_value = jnp.take_along_axis(next_q_target, best[:, None], axis=-1)[:, 0]
    return batch.returns + batch.discount * next_value


def dqn_loss(
    params: Any,
    target_params: Any,
    batch: Batch,
    apply_fn: Callable[..., jax.Array],
    config: DQNConfig,
    noise: Noise = None,
) -> tuple[jax.Array, jax.Array]:
    """Loss of one batch and the mean Q of the taken actions (for logging); ``noise``: a
    noisy network's (:func:`noisy_apply`)."""
    loss, (q_mean, _) = loss_and_errors(params, target_params, batch, apply_fn, config, noise)
    return loss, q_mean


def noise_rngs(config: DQNConfig, key: jax.Array | None, stream: int) -> dict[str, Any]:
    """``apply``'s keyword for one of an update's noise draws: stream 1 for the online network
    at ``s``, stream 2 for the networks at ``s'`` (target, and online for double DQN; one draw
    for both, as Dopamine's full Rainbow); nothing without noisy layers."""
    if not config.noisy or key is None:
        return {}
    return {"rngs": {"noise": jax.random.fold_in(key, stream)}}


#: An update's noise: ``None`` (no noisy layers), its key (each network call draws from it),
#: or both streams' draws made ahead (``agent.draw_update_noise``: each noisy layer's ``p``
#: and ``q``, the ``"noise"`` collection ``NoisyDense`` reads). The same draws either way, to
#: float32 rounding (XLA compiles them into other loops).
Noise = jax.Array | tuple[Any, Any] | None


def noisy_apply(
    apply_fn: Callable[..., jax.Array], config: DQNConfig, noise: Noise, stream: int
) -> Callable[..., jax.Array]:
    """``apply_fn`` with stream ``stream`` of the update's ``noise`` (:func:`noise_rngs`)."""
    if not config.noisy or noise is None:
        return apply_fn
    if isinstance(noise, tuple):
        drawn = noise[stream - 1]
        return lambda params, obs, **kw: apply_fn({**params, "noise": drawn}, obs, **kw)
    rngs = noise_rngs(config, noise, stream)
    return lambda params, obs, **kw: apply_fn(params, obs, **rngs, **kw)


def loss_and_errors(
    params: Any,
    target_params: Any,
    batch: Batch,
    apply_fn: Callable[..., jax.Array],
    config: DQNConfig,
    noise: Noise = None,
) -> tuple[jax.Array, tuple[jax.Array, jax.Array | None]]:
    """``(loss, (mean Q, errors [B]))``: the mean over the batch (weighted by
    ``batch.weight`` under prioritized replay) of the TD loss, or C51's cross-entropy; the
    errors a priority is made from (``|δ|``, or C51's cross-entropy as Dopamine's) under
    prioritized replay, else ``None``."""
    online = noisy_apply(apply_fn, config, noise, 1)
    following = noisy_apply(apply_fn, config, noise, 2)
    if config.num_atoms > 1:
        losses, q_taken = categorical_losses(
            params, target_params, batch, config, online, following
        )
        errors = losses
    else:
        q = online(params, batch.obs)
        q_taken = jnp.take_along_axis(q, batch.action[:, None], axis=-1)[:, 0]
        next_q_target = following(target_params, batch.next_obs)
        next_q_online = following(params, batch.next_obs) if config.double_dqn else None
        target = jax.lax.stop_gradient(td_target(batch, next_q_target, next_q_online))
        if config.loss == "huber":
            losses = optax.huber_loss(q_taken, target, delta=1.0)
        else:
            losses = jnp.square(q_taken - target)
        errors = jnp.abs(q_taken - target) if config.prioritized_replay else None
    loss = losses.mean() if batch.weight is None else (batch.weight * losses).mean()
    return loss, (q_taken.mean(), errors if config.prioritized_replay else None)


def categorical_losses(
    params: Any,
    target_params: Any,
    batch: Batch,
    config: DQNConfig,
    online: Callable[..., jax.Array],
    following: Callable[..., jax.Array],
) -> tuple[jax.Array, jax.Array]:
    """C51's per-transition cross-entropy ``[B]`` against the projected target
    ``R + γ^k z`` (``γ^k`` = ``batch.discount``: 0 on termination), under the target's
    distribution of the action its Q (double DQN: the online Q) ranks best; and the taken
    actions' Q ``[B]``. ``online``, ``following``: the network's apply at ``s`` and at
    ``s'``, each with its noise (:func:`noisy_apply`)."""
    z = distributional.support(config.num_atoms, config.v_min, config.v_max)
    logits = online(params, batch.obs, return_logits=True)  # [B, A, N]
    taken = jnp.take_along_axis(logits, batch.action[:, None, None], axis=1)[:, 0]  # [B, N]
    next_probs = jax.nn.softmax(
        following(target_params, batch.next_obs, return_logits=True), axis=-1
    )
    if config.double_dqn:
        next_q = following(params, batch.next_obs)
    else:
        next_q = jnp.sum(next_probs * z, axis=-1)
    best = next_q.argmax(axis=-1)
    next_dist = jnp.take_along_axis(next_probs, best[:, None, None], axis=1)[:, 0]  # [B, N]
    atoms = batch.returns[:, None] + batch.discount[:, None] * z
    target = jax.lax.stop_gradient(distributional.project(atoms, next_dist, z))
    losses = optax.softmax_cross_entropy(taken, target)
    q_taken = jnp.sum(jax.nn.softmax(taken, axis=-1) * z, axis=-1)
    return losses, q_taken


def importance_exponent(config: DQNConfig, hyper: Hyper, step: jax.Array) -> jax.Array:
    """β at vector step ``step``: ``β₀`` annealed linearly to 1 over the run (Schaul et al.),
    or ``β₀`` throughout (``beta_annealing=False``, as Dopamine's Rainbow)."""
    beta = hyper.importance_sampling_exponent
    if not config.beta_annealing:
        return beta
    progress = jnp.minimum(1.0, ((step + 1) * config.num_envs) / config.total_timesteps)
    return beta + (1.0 - beta) * progress.astype(jnp.float32)


def epsilon(
    config: DQNConfig, hyper: Hyper, step: jax.Array, episodes_done: jax.Array
) -> jax.Array:
    """ε at vector step ``step`` (SB3's linear schedule) or after ``episodes_done`` episodes."""
    start, end = hyper.exploration_initial_eps, hyper.exploration_final_eps
    if config.exploration == "episode_decay":
        decayed = start * hyper.epsilon_decay ** episodes_done.astype(jnp.float32)
        return jnp.maximum(end, decayed)
    done = step * config.num_envs
    if config.exploration_after_warmup:  # MinAtar's: the decay starts at learning_starts
        done = jnp.maximum(done - config.learning_starts, 0)
    progress = done.astype(jnp.float32) / config.total_timesteps
    frac = progress / hyper.exploration_fraction
    return jnp.where(frac <= 1.0, start + frac * (end - start), end)


def select_actions(
    config: DQNConfig, hyper: Hyper, key: jax.Array, q: jax.Array, eps: jax.Array
) -> jax.Array:
    """Actions for ``q [E, A]``: ε-greedy, or Boltzmann (softmax over Q / temperature)."""
    if config.exploration == "boltzmann":
        # Keras-RL's BoltzmannQPolicy clips Q / τ to [-500, 500] before the exponential.
        logits = jnp.clip(q / hyper.temperature, -500.0, 500.0)
        return jax.random.categorical(key, logits, axis=-1).astype(jnp.int32)
    return epsilon_greedy(key, q, eps)


def epsilon_greedy(key: jax.Array, q: jax.Array, eps: Any) -> jax.Array:
    """Actions ``[...]`` for ``q [..., A]``: uniform-random with probability ``eps``, else the
    greedy one (the one exploration rule, in training, evaluation and ``jaxdqn.policy``)."""
    key_explore, key_action = jax.random.split(key)
    explore = jax.random.uniform(key_explore, q.shape[:-1]) < eps
    random_action = jax.random.randint(key_action, q.shape[:-1], 0, q.shape[-1])
    return jnp.where(explore, random_action, q.argmax(axis=-1)).astype(jnp.int32)
