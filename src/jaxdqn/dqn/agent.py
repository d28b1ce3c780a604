"""One seed's DQN learner: pure functions of a per-seed state, written once for every driver.

A step ``t`` of a seed is ``act`` (ε-greedy or Boltzmann actions), the environment (stepped
by the driver: on the device, or on the host), then ``train_step``: ``store`` the transition,
``learn`` when ``should_learn(t)``, ``update_target`` when ``should_update_target(t)``. Every
random draw of step ``t`` comes from ``step_keys(plan, seed, t)``; ``t`` is unbatched, so the
schedule decisions stay real branches under ``vmap``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxdqn.config import DQNConfig
from jaxdqn.dqn import buffer as replay
from jaxdqn.dqn.evaluate import greedy_returns
from jaxdqn.dqn.networks import QNetwork, draw_noise, q_network
from jaxdqn.dqn.update import (
    Hyper,
    Noise,
    epsilon,
    importance_exponent,
    loss_and_errors,
    make_optimizer,
    noise_rngs,
    select_actions,
)
from jaxdqn.envs.core import time_limit, truncated_only

PRNG_IMPLS = {"threefry": "threefry2x32", "rbg": "rbg", "unsafe_rbg": "unsafe_rbg"}
# Independent random streams derived from a seed's key.
STREAM_INIT, STREAM_STEP, STREAM_EVAL = 0, 1, 2


@struct.dataclass
class SeedState:
    """Everything one seed carries from step to step (a leading seed axis when batched)."""

    seed: jax.Array  # int32
    hyper: Hyper
    env_params: Any
    params: Any
    target_params: Any
    opt_state: Any
    env_state: Any  # [E]
    obs: jax.Array  # [E, *obs_shape]
    buffer: replay.ReplayBuffer
    episode_return: jax.Array  # [E] return of the running episode
    episode_length: jax.Array  # [E]
    episodes_done: jax.Array  # int32, summed over copies (for ε decay)
    num_updates: jax.Array  # int32
    diverged: jax.Array  # bool
    diverged_step: jax.Array  # int32 environment step, -1 while finite
    eval_returns: jax.Array  # [num_evals, eval_episodes]


@struct.dataclass
class StepLog:
    """What one step reports to the host (``nan`` where nothing happened)."""

    done: jax.Array  # [E] bool: an episode ended at this step
    episode_return: jax.Array  # [E] its return (valid where done)
    episode_length: jax.Array  # [E]
    loss: jax.Array  # mean loss of this step's updates, nan if none
    q_mean: jax.Array
    epsilon: jax.Array


@struct.dataclass
class Transition:
    """One environment step of one seed's ``E`` copies."""

    next_obs: jax.Array  # [E, ...] observation the next action is taken in (after a reset)
    final_obs: jax.Array  # [E, ...] observation the step reached (before a reset)
    reward: jax.Array  # [E] float32
    terminated: jax.Array  # [E] bool
    truncated: jax.Array  # [E] bool


class StepKeys(NamedTuple):
    act: jax.Array
    env: jax.Array
    learn: jax.Array


# --------------------------------------------------------------------------------------------
# The plan: everything static about a run
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Plan:
    config: DQNConfig
    env: Any
    obs_shape: tuple[int, ...]
    obs_dtype: Any
    num_actions: int
    rows: int  # replay ring rows per copy
    slots: int  # final-observation slots per copy
    batch_size: int  # transitions per update
    train_every: int  # iterations
    target_every: int  # iterations
    eval_every: int  # iterations (0: never inside the loop)
    num_evals: int
    eval_steps: int  # steps per evaluation episode
    #: The replay buffer's observation dtype: bool where the environment declares 0/1
    #: observations (``binary_observations``: MinAtar's grids), else ``obs_dtype``.
    obs_store_dtype: Any = None

    @property
    def network(self) -> QNetwork:
        return q_network(self.config, self.num_actions, image=len(self.obs_shape) == 3)


def make_plan(config: DQNConfig, env: Any, env_params: Any) -> Plan:
    space = env.observation_space(env_params)
    obs_shape = tuple(int(s) for s in space.shape)
    if len(obs_shape) not in (1, 3):
        raise ValueError(
            f"observation shape {obs_shape}: jaxdqn takes vectors [D] or images [H, W, C]"
        )
    iterations = config.num_iterations
    limit = time_limit(env_params)
    if config.replay:
        capacity = min(config.buffer_size, config.total_timesteps)
        batch_size = config.batch_size
    else:
        # "ER off": a buffer the size of one batch, trained on whole.
        capacity = config.batch_size
        batch_size = -(-config.batch_size // config.num_envs) * config.num_envs
    rows = replay.buffer_rows(capacity, config.num_envs, config.n_steps)
    eval_every = config.eval_freq // config.num_envs if config.eval_freq else 0
    if config.eval_freq and eval_every < 1:
        raise ValueError(
            f"DQNConfig.eval_freq={config.eval_freq} is below num_envs={config.num_envs}"
        )
    if eval_every and limit is None:
        raise ValueError("in-loop evaluation needs an environment with max_steps_in_episode")
    return Plan(
        config=config,
        env=env,
        obs_shape=obs_shape,
        obs_dtype=jnp.dtype(space.dtype),
        num_actions=int(env.num_actions),
        rows=rows,
        slots=replay.final_slots(rows, limit),
        batch_size=batch_size,
        train_every=max(config.train_freq, 1),
        target_every=max(config.target_update_interval // config.num_envs, 1),
        eval_every=eval_every,
        num_evals=iterations // eval_every if eval_every else 0,
        eval_steps=limit or 0,
        obs_store_dtype=jnp.bool_ if getattr(env, "binary_observations", False) else None,
    )


# --------------------------------------------------------------------------------------------
# Keys and the initial state
# --------------------------------------------------------------------------------------------


def seed_key(plan: Plan, seed: jax.Array, stream: int) -> jax.Array:
    """The key of one of a seed's independent streams (``STREAM_*``)."""
    key = jax.random.key(seed, impl=PRNG_IMPLS[plan.config.prng_impl])
    return jax.random.fold_in(key, stream)


def step_keys(plan: Plan, seed: jax.Array, t: jax.Array) -> StepKeys:
    """The act / environment / learn keys of step ``t``: ``fold_in(key(seed), t)``, so
    neither the chunking of a run nor a resume can change a number."""
    key = jax.random.fold_in(seed_key(plan, seed, STREAM_STEP), t)
    return StepKeys(*jax.random.split(key, 3))


def init_keys(plan: Plan, seed: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The network-init and environment-reset keys of a seed."""
    key_net, key_env = jax.random.split(seed_key(plan, seed, STREAM_INIT))
    return key_net, key_env


def init_state(
    plan: Plan,
    seed: jax.Array,
    hyper: Hyper,
    obs: jax.Array,
    env_params: Any,
    env_state: Any,
    num_evals: int,
) -> SeedState:
    """A seed's state before its first step, given its environments' first observations
    ``obs [E, ...]``: the network from the seed's init key, the optimizer, an empty buffer.
    A host driver's environments live on the host: ``env_params``/``env_state`` are None."""
    c = plan.config
    key_net, _ = init_keys(plan, seed)
    params = plan.network.init(key_net, jnp.zeros((1, *plan.obs_shape), plan.obs_dtype))
    optimizer = make_optimizer(c, hyper.learning_rate, hyper.max_grad_norm)
    return SeedState(
        seed=jnp.asarray(seed, jnp.int32),
        hyper=hyper,
        env_params=env_params,
        params=params,
        target_params=params,
        opt_state=optimizer.init(params),
        env_state=env_state,
        obs=obs,
        buffer=replay.init(
            obs, plan.rows, plan.slots, c.prioritized_replay, store_dtype=plan.obs_store_dtype
        ),
        episode_return=jnp.zeros((c.num_envs,), jnp.float32),
        episode_length=jnp.zeros((c.num_envs,), jnp.int32),
        episodes_done=jnp.int32(0),
        num_updates=jnp.int32(0),
        diverged=jnp.bool_(False),
        diverged_step=jnp.int32(-1),
        eval_returns=jnp.full((num_evals, c.eval_episodes), jnp.nan, jnp.float32),
    )


# --------------------------------------------------------------------------------------------
# The step
# --------------------------------------------------------------------------------------------


def act(plan: Plan, state: SeedState, t: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The actions ``[E]`` of step ``t`` and the ε (float32) they were chosen with."""
    c = plan.config
    eps = epsilon(c, state.hyper, t, state.episodes_done)
    key = step_keys(plan, state.seed, t).act
    # A noisy network's noise: the act key's own stream 2 (fold_in(key, 1) is the warm-up's).
    q = plan.network.apply(state.params, state.obs, **noise_rngs(c, key, 2))
    action = select_actions(c, state.hyper, key, q, eps)
    if c.random_warmup:  # SB3: uniform actions while fewer than learning_starts steps are done
        warming_up = t * c.num_envs < c.learning_starts  # t is unbatched: no select over seeds
        uniform = jax.random.randint(jax.random.fold_in(key, 1), action.shape, 0, q.shape[-1])
        action = jnp.where(warming_up, uniform, action)
        eps = jnp.where(warming_up, 1.0, eps)
    return action, jnp.asarray(eps, jnp.float32)


def store(plan: Plan, state: SeedState, t: jax.Array, action, step: Transition) -> SeedState:
    """Store transition ``t`` and count the episodes it ended."""
    # Checked while tracing (free at run time): a driver hands one seed's E copies. chex is
    # imported here, not with the module: its import (with toolz) took ~0.1 s of the ~1.3 s a
    # `train` needs to import (`python -X importtime -c "import jaxdqn; jaxdqn.train"`), and
    # a run whose programs come from the store traces nothing.
    import chex

    copies = plan.config.num_envs
    chex.assert_shape([action, step.reward, step.terminated, step.truncated], (copies,))
    chex.assert_shape([step.next_obs, step.final_obs], (copies, *plan.obs_shape))
    terminated = jnp.asarray(step.terminated, bool)
    truncated = truncated_only(terminated, jnp.asarray(step.truncated, bool))
    if plan.config.time_limit_as_terminal:  # static: no select in the traced step
        terminated, truncated = terminated | truncated, jnp.zeros_like(truncated)
    buffer = replay.add(
        state.buffer, t, action, step.reward, terminated, truncated, step.next_obs, step.final_obs
    )
    if plan.config.prioritized_replay:
        buffer = replay.track_priorities(buffer, t, plan.config.n_steps)
    done = terminated | truncated
    return state.replace(
        obs=step.next_obs,
        buffer=buffer,
        episode_return=jnp.where(done, 0.0, state.episode_return + step.reward),
        episode_length=jnp.where(done, 0, state.episode_length + 1),
        episodes_done=state.episodes_done + done.sum(dtype=jnp.int32),
    )


def should_learn(plan: Plan, t: jax.Array) -> jax.Array:
    """Whether step ``t`` updates the network: past ``learning_starts``, every
    ``train_freq`` steps, once the buffer can fill a batch. Depends on ``t`` alone."""
    c = plan.config
    enough = replay.num_sampleable(t, plan.rows, c.n_steps) >= (
        1 if c.replay else plan.rows - c.n_steps
    )
    return ((t + 1) * c.num_envs > c.learning_starts) & ((t + 1) % plan.train_every == 0) & enough


def gradient_update(
    plan: Plan, params: Any, target_params: Any, opt_state: Any, batch: replay.Batch
) -> tuple[Any, Any, jax.Array, jax.Array]:
    """One optimizer step on ``batch``: the new params and optimizer state, the loss and the
    mean Q."""
    new_params, new_opt_state, loss, q_mean, _ = guarded_update(
        plan, params, target_params, opt_state, batch, frozen=None
    )
    return new_params, new_opt_state, loss, q_mean


def guarded_update(
    plan: Plan,
    params: Any,
    target_params: Any,
    opt_state: Any,
    batch: replay.Batch,
    frozen: jax.Array | None,
    noise: Noise = None,
    with_errors: bool = False,
) -> tuple[Any, ...]:
    """:func:`gradient_update`, applied only where its loss and gradient norm are finite and
    the seed is not ``frozen`` (elsewhere the params and optimizer state come back as they
    went in). Returns the params, the optimizer state, the loss, the mean Q and whether the
    loss and gradient norm were finite.

    The test is on the loss and the gradients, known before the optimizer runs, so the
    select fuses into the update's own loop. Testing the new parameters instead costs a
    second pass over them and the optimizer state, which made a MinAtar training frame 1.17×
    slower (docs/benchmarks.md#minatar). A parameter that
    overflows to ±inf from finite gradients (|θ| near 3.4e38) makes the next update's loss
    non-finite, so that seed stops there, holding the overflowed value.

    ``noise``: the update's noise (noisy networks: its key, or its draws); ``with_errors``:
    also return the per-transition errors priorities are made from (prioritized replay)."""
    c = plan.config
    (loss, (q_mean, errors)), grads = jax.value_and_grad(loss_and_errors, has_aux=True)(
        params, target_params, batch, plan.network.apply, c, noise
    )
    extra = (errors,) if with_errors else ()
    # The squared norm clip_by_global_norm computes too: XLA computes it once.
    finite = jnp.isfinite(loss) & jnp.isfinite(optax.tree.norm(grads, squared=True))
    updates, new_opt_state = make_optimizer(c).update(grads, opt_state, params)
    new_params = jax.tree.map(lambda p, u: p + u, params, updates)
    if frozen is None:
        return new_params, new_opt_state, loss, q_mean, finite, *extra
    keep = finite & ~frozen
    # A frozen seed never applies its optimizer state again, and keeping the old one makes XLA
    # copy the moments on every update; but without this select XLA fuses the update another
    # way in each program, so train and make_train differ in the last bits
    # (docs/benchmarks.md#training-throughput).
    return (
        _select(keep, new_params, params),
        _select(keep, new_opt_state, opt_state),
        loss,
        q_mean,
        finite,
        *extra,
    )


def draw_update_noise(plan: Plan, state: SeedState, key: jax.Array) -> tuple[Any, Any]:
    """The noise ``learn(plan, state, key, t)`` draws, drawn ahead: both streams of each
    gradient step (leading axis ``gradient_steps``), as each noisy layer's ``f(p)``,
    ``f(q)``."""
    c = plan.config

    def draw(step_key: jax.Array) -> tuple[Any, Any]:
        return tuple(
            draw_noise(plan.network, state.params, state.obs[:1], **noise_rngs(c, step_key, s))
            for s in (1, 2)
        )

    return jax.vmap(draw)(jax.random.split(key, c.gradient_steps))


def learn(
    plan: Plan,
    state: SeedState,
    key: jax.Array,
    t: jax.Array,
    noise: tuple[Any, Any] | None = None,
) -> tuple[SeedState, jax.Array, jax.Array]:
    """``gradient_steps`` updates; an update whose loss or gradient norm is not finite is not
    applied, and freezes the seed and marks it diverged (:func:`guarded_update`).
    ``noise``: :func:`draw_update_noise`'s, else each update draws its own from ``key`` (the
    same draws, to the last bits XLA's compilation may change). Returns the state, the mean
    loss and the mean Q."""
    c = plan.config

    def gradient_step(carry, xs):
        params, opt_state, diverged, diverged_step, *tree = carry
        step_key, drawn = xs
        step_noise = (step_key if drawn is None else drawn) if c.noisy else None
        target_params = state.target_params if c.target_network else params
        if c.prioritized_replay:
            buffer = state.buffer.replace(priorities=tree[0])
            beta = importance_exponent(c, state.hyper, t)
            batch, entry = replay.sample_prioritized(
                buffer, step_key, plan.batch_size, c.n_steps, state.hyper.gamma, beta
            )
            params, opt_state, loss, q_mean, finite, errors = guarded_update(
                plan, params, target_params, opt_state, batch, diverged, step_noise, True
            )
            # (error + ε)^α where the update was applied; elsewhere the old priorities.
            fresh = (errors + c.priority_epsilon) ** state.hyper.priority_exponent
            applied = finite & ~diverged
            priority = jnp.where(applied, fresh, replay.sum_tree.get(tree[0], entry))
            tree = [replay.set_priorities(buffer, entry, priority).priorities]
        else:
            if c.replay:
                batch = replay.sample(
                    state.buffer, step_key, t, plan.batch_size, c.n_steps, state.hyper.gamma
                )
            else:
                batch = replay.latest(state.buffer, t, c.n_steps, state.hyper.gamma)
            params, opt_state, loss, q_mean, finite = guarded_update(
                plan, params, target_params, opt_state, batch, diverged, step_noise
            )
        newly = ~finite & ~diverged
        diverged_step = jnp.where(newly, (t + 1) * c.num_envs, diverged_step)
        return (params, opt_state, diverged | ~finite, diverged_step, *tree), (loss, q_mean)

    keys = jax.random.split(key, c.gradient_steps)
    carry = (state.params, state.opt_state, state.diverged, state.diverged_step)
    if c.prioritized_replay:  # the tree is written by every gradient step
        carry = (*carry, state.buffer.priorities)
    (params, opt_state, diverged, diverged_step, *tree), (loss, q_mean) = jax.lax.scan(
        gradient_step, carry, (keys, noise)
    )
    if tree:
        state = state.replace(buffer=state.buffer.replace(priorities=tree[0]))
    state = state.replace(
        params=params,
        opt_state=opt_state,
        diverged=diverged,
        diverged_step=diverged_step,
        num_updates=state.num_updates + c.gradient_steps,
    )
    return state, loss.mean(), q_mean.mean()


def should_update_target(plan: Plan, t: jax.Array) -> jax.Array:
    return (t + 1) % plan.target_every == 0


def update_target(state: SeedState) -> SeedState:
    """``θ⁻ ← τθ + (1−τ)θ⁻`` (``τ = 1``: a hard copy)."""
    tau = state.hyper.tau
    target = jax.tree.map(
        lambda p, q_: tau * p + (1.0 - tau) * q_, state.params, state.target_params
    )
    return state.replace(target_params=target)


def train_step(
    plan: Plan, state: SeedState, t: jax.Array, action: jax.Array, step: Transition
) -> tuple[SeedState, jax.Array, jax.Array]:
    """Everything after the environment step ``t``: store it, maybe learn, maybe update the
    target. Returns the state, the loss and the mean Q (``nan`` where no update ran)."""
    state = store(plan, state, t, action, step)
    # Schedule decisions depend on t alone: real branches under vmap.
    learning, key = should_learn(plan, t), step_keys(plan, state.seed, t).learn
    noise = None
    if plan.config.noisy:
        # Drawn in a loop of its own, the same draws: drawn inside learn's, XLA fuses the
        # draw into the loops that form each noisy kernel and computes it again for every
        # element of the kernel (docs/benchmarks.md#op-by-op).
        def draw(_):
            return draw_update_noise(plan, state, key)

        none = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), jax.eval_shape(draw, None))
        noise = _when(learning, draw, none)
    state, loss, q_mean = _when(
        learning,
        lambda carry: learn(plan, carry[0], key, t, noise),
        (state, jnp.float32(jnp.nan), jnp.float32(jnp.nan)),
    )
    if plan.config.target_network:
        state = _when(should_update_target(plan, t), update_target, state)
    return state, loss, q_mean


def _when(pred: jax.Array, fn: Callable[[Any], Any], operand: Any) -> Any:
    """``fn(operand)`` where the unbatched ``pred`` holds, else ``operand``. A zero-or-one-trip
    ``while_loop``: its carry is updated in place, where a ``lax.cond`` copies what passes
    through the untaken branch (docs/design.md#an-unbatched-step-counter)."""

    def body(carry):
        return jnp.bool_(False), fn(carry[1])

    return jax.lax.while_loop(lambda carry: carry[0], body, (pred, operand))[1]


def _select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


def init_seed(plan: Plan, seed: jax.Array, hyper: Hyper, env_params: Any) -> SeedState:
    """A seed's initial state: its network, optimizer, environments and empty buffer."""
    _, key_env = init_keys(plan, seed)
    obs, env_state = jax.vmap(plan.env.reset, in_axes=(0, None))(
        jax.random.split(key_env, plan.config.num_envs), env_params
    )
    return init_state(plan, seed, hyper, obs, env_params, env_state, plan.num_evals)


def iteration(plan: Plan, state: SeedState, t: jax.Array) -> tuple[SeedState, StepLog]:
    """One vector-environment step of one seed; ``t`` is unbatched."""
    c = plan.config
    # ACT
    action, eps = act(plan, state, t)
    # STEP THE ENVIRONMENTS
    next_obs, env_state, reward, terminated, truncated, info = jax.vmap(
        plan.env.step, in_axes=(0, 0, 0, None)
    )(
        jax.random.split(step_keys(plan, state.seed, t).env, c.num_envs),
        state.env_state,
        action,
        state.env_params,
    )
    terminated = jnp.asarray(terminated, bool)
    truncated = truncated_only(terminated, jnp.asarray(truncated, bool))
    log_return = state.episode_return + reward
    log_length = state.episode_length + 1
    # STORE, LEARN, UPDATE THE TARGET
    step = Transition(next_obs, info["final_observation"], reward, terminated, truncated)
    state, loss, q_mean = train_step(plan, state.replace(env_state=env_state), t, action, step)
    log = StepLog(terminated | truncated, log_return, log_length, loss, q_mean, eps)
    # EVALUATE
    if plan.eval_every:

        def evaluate_now(s):
            index = (t + 1) // plan.eval_every - 1
            key_eval = jax.random.fold_in(seed_key(plan, s.seed, STREAM_EVAL), index)
            returns = greedy_returns(plan, s.params, s.env_params, key_eval, c.eval_episodes)
            return s.replace(eval_returns=s.eval_returns.at[index].set(returns))

        state = _when((t + 1) % plan.eval_every == 0, evaluate_now, state)
    return state, log
