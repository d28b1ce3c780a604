"""The jitted, vmapped DQN training loop, and ``train`` / ``sweep`` / ``evaluate``.

Shape of a run (PureJaxRL's, with its seeding bug fixed):

- ``iteration(state, t)`` is one vector-environment step of one seed: act, step every copy,
  store, maybe update, maybe update the target, maybe evaluate. ``t`` is the *unbatched*
  step counter, so every schedule decision (``lax.cond`` on ``t``) stays a real branch
  under ``vmap`` instead of becoming a ``select`` that runs both sides.
- Every random draw of seed ``s`` at step ``t`` comes from ``fold_in(key(s), t)``: no key
  is carried, so neither the chunking of the run nor a resume can change a number.
- Seeds run in groups of ``config.seed_group_size``: ``vmap`` inside a group, ``lax.map``
  over the groups of a device, ``shard_map`` over devices. The per-device batch is always
  one group, so a seed's floating-point results do not depend on how many seeds or devices
  there are (measured: a vmapped result depends on the vmap batch size, not on position).
- The host loop runs one ``lax.scan`` per chunk, reads the chunk's logs, draws progress
  and checkpoints.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxdqn.agents import buffer as replay
from jaxdqn.agents.dqn import Hyper, dqn_loss, epsilon, make_optimizer, select_actions
from jaxdqn.agents.networks import QNetwork, q_network
from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
from jaxdqn.envs import make as make_env
from jaxdqn.results import TrainResult

_PRNG_IMPLS = {"threefry": "threefry2x32", "rbg": "rbg", "unsafe_rbg": "unsafe_rbg"}
# Independent random streams derived from a seed's key.
_STREAM_INIT, _STREAM_STEP, _STREAM_EVAL = 0, 1, 2


@struct.dataclass
class RunnerState:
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
    """What one iteration reports to the host (``nan`` where nothing happened)."""

    done: jax.Array  # [E] bool: an episode ended at this step
    episode_return: jax.Array  # [E] its return (valid where done)
    episode_length: jax.Array  # [E]
    loss: jax.Array  # mean loss of this step's updates, nan if none
    q_mean: jax.Array
    epsilon: jax.Array


# --------------------------------------------------------------------------------------------
# Resolving inputs
# --------------------------------------------------------------------------------------------


def resolve_env(env: Any) -> tuple[str, Any, Any]:
    """``(env_id, env, params)`` from an id, an ``(env, params)`` pair or a gymnax-style env."""
    if isinstance(env, str):
        environment, params = make_env(env)
        return env, environment, params
    if isinstance(env, tuple) and len(env) == 2:
        environment, params = env
    elif hasattr(env, "step") and hasattr(env, "reset") and hasattr(env, "default_params"):
        environment, params = env, env.default_params
    else:
        raise ValueError(
            f"env must be an environment id, an (env, params) pair or an environment, got {env!r}"
        )
    for method in ("reset", "step", "num_actions", "observation_space"):
        if not hasattr(environment, method):
            raise ValueError(f"env {environment!r} lacks {method!r}: not a gymnax-protocol env")
    name = getattr(environment, "id", "") or getattr(
        environment, "name", type(environment).__name__
    )
    return str(name), environment, params


def resolve_seeds(seeds: int | Sequence[int]) -> np.ndarray:
    if isinstance(seeds, bool):
        raise ValueError(f"seeds must be a positive count or a list of ints, got {seeds!r}")
    if isinstance(seeds, int | np.integer):
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {seeds}")
        return np.arange(int(seeds), dtype=np.int64)
    values = list(seeds)
    if not values or not all(
        isinstance(s, int | np.integer) and not isinstance(s, bool) for s in values
    ):
        raise ValueError(
            f"seeds must be a positive count or a non-empty list of ints, got {seeds!r}"
        )
    if any(s < 0 or s >= 2**31 for s in values):
        raise ValueError(f"seeds must lie in [0, 2**31), got {values}")
    if len(set(values)) != len(values):
        raise ValueError(f"seeds must be distinct (a repeated seed is the same run), got {values}")
    return np.asarray(values, dtype=np.int64)


def _time_limit(env_params: Any) -> int | None:
    limit = getattr(env_params, "max_steps_in_episode", None)
    if limit is None:
        return None
    return int(np.min(np.asarray(limit)))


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

    @property
    def network(self) -> QNetwork:
        c = self.config
        return q_network(c, self.num_actions, image=len(self.obs_shape) == 3)


def make_plan(config: DQNConfig, env: Any, env_params: Any) -> Plan:
    space = env.observation_space(env_params)
    obs_shape = tuple(int(s) for s in space.shape)
    if len(obs_shape) not in (1, 3):
        raise ValueError(
            f"observation shape {obs_shape}: jaxdqn takes vectors [D] or images [H, W, C]"
        )
    num_actions = int(env.num_actions)
    iterations = config.num_iterations
    time_limit = _time_limit(env_params)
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
    if eval_every and time_limit is None:
        raise ValueError("in-loop evaluation needs an environment with max_steps_in_episode")
    return Plan(
        config=config,
        env=env,
        obs_shape=obs_shape,
        obs_dtype=jnp.dtype(space.dtype),
        num_actions=num_actions,
        rows=rows,
        slots=replay.final_slots(rows, time_limit),
        batch_size=batch_size,
        train_every=max(config.train_freq, 1),
        target_every=max(config.target_update_interval // config.num_envs, 1),
        eval_every=eval_every,
        num_evals=iterations // eval_every if eval_every else 0,
        eval_steps=time_limit or 0,
    )


# --------------------------------------------------------------------------------------------
# One seed
# --------------------------------------------------------------------------------------------


def _seed_key(plan: Plan, seed: jax.Array, stream: int) -> jax.Array:
    key = jax.random.key(seed, impl=_PRNG_IMPLS[plan.config.prng_impl])
    return jax.random.fold_in(key, stream)


def init_seed(plan: Plan, seed: jax.Array, hyper: Hyper, env_params: Any) -> RunnerState:
    """A seed's initial state: its network, optimizer, environments and empty buffer."""
    _, key_env = jax.random.split(_seed_key(plan, seed, _STREAM_INIT))
    obs, env_state = jax.vmap(plan.env.reset, in_axes=(0, None))(
        jax.random.split(key_env, plan.config.num_envs), env_params
    )
    return fresh_state(plan, seed, hyper, obs, env_params, env_state, plan.num_evals)


def fresh_state(
    plan: Plan,
    seed: jax.Array,
    hyper: Hyper,
    obs: jax.Array,
    env_params: Any,
    env_state: Any,
    num_evals: int,
) -> RunnerState:
    """A seed's state before its first step, given its environments' first observations
    ``obs`` ``[E, ...]``: the network from the seed's init key, the optimizer, an empty
    buffer. Shared by ``init_seed`` and the host trainer (whose environments live on the
    host: ``env_params``/``env_state`` None there)."""
    c = plan.config
    key_net, _ = jax.random.split(_seed_key(plan, seed, _STREAM_INIT))
    params = plan.network.init(key_net, jnp.zeros((1, *plan.obs_shape), plan.obs_dtype))
    optimizer = make_optimizer(c, hyper.learning_rate, hyper.max_grad_norm)
    return RunnerState(
        seed=jnp.asarray(seed, jnp.int32),
        hyper=hyper,
        env_params=env_params,
        params=params,
        target_params=params,
        opt_state=optimizer.init(params),
        env_state=env_state,
        obs=obs,
        buffer=replay.init(obs, plan.rows, plan.slots),
        episode_return=jnp.zeros((c.num_envs,), jnp.float32),
        episode_length=jnp.zeros((c.num_envs,), jnp.int32),
        episodes_done=jnp.int32(0),
        num_updates=jnp.int32(0),
        diverged=jnp.bool_(False),
        diverged_step=jnp.int32(-1),
        eval_returns=jnp.full((num_evals, c.eval_episodes), jnp.nan, jnp.float32),
    )


def _all_finite(tree: Any) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves))


def _select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


def _learn(
    plan: Plan, state: RunnerState, key: jax.Array, t: jax.Array
) -> tuple[RunnerState, jax.Array, jax.Array]:
    """``gradient_steps`` updates; a non-finite update freezes the seed and marks it diverged."""
    c = plan.config
    apply_fn = plan.network.apply
    optimizer = make_optimizer(c)

    def gradient_step(carry, step_key):
        params, opt_state, diverged, diverged_step = carry
        if c.replay:
            batch = replay.sample(
                state.buffer, step_key, t, plan.batch_size, c.n_steps, state.hyper.gamma
            )
        else:
            batch = replay.latest(state.buffer, t, c.n_steps, state.hyper.gamma)
        target_params = state.target_params if c.target_network else params
        (loss, q_mean), grads = jax.value_and_grad(dqn_loss, has_aux=True)(
            params, target_params, batch, apply_fn, c
        )
        updates, new_opt_state = optimizer.update(grads, opt_state, params)
        new_params = jax.tree.map(lambda p, u: p + u, params, updates)
        finite = jnp.isfinite(loss) & _all_finite(new_params)
        keep = finite & ~diverged
        params = _select(keep, new_params, params)
        opt_state = _select(keep, new_opt_state, opt_state)
        newly = ~finite & ~diverged
        diverged_step = jnp.where(newly, (t + 1) * c.num_envs, diverged_step)
        return (params, opt_state, diverged | ~finite, diverged_step), (loss, q_mean)

    keys = jax.random.split(key, c.gradient_steps)
    carry = (state.params, state.opt_state, state.diverged, state.diverged_step)
    (params, opt_state, diverged, diverged_step), (loss, q_mean) = jax.lax.scan(
        gradient_step, carry, keys
    )
    state = state.replace(
        params=params,
        opt_state=opt_state,
        diverged=diverged,
        diverged_step=diverged_step,
        num_updates=state.num_updates + c.gradient_steps,
    )
    return state, loss.mean(), q_mean.mean()


def greedy_returns(
    plan: Plan, params: Any, env_params: Any, key: jax.Array, episodes: int
) -> jax.Array:
    """Undiscounted returns ``[episodes]`` of the greedy policy, one episode per copy."""
    apply_fn = plan.network.apply
    env = plan.env
    key_reset, key_steps = jax.random.split(key)
    obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(key_reset, episodes), env_params
    )

    def step(carry, step_key):
        obs, env_state, total, running = carry
        action = apply_fn(params, obs).argmax(axis=-1)
        obs, env_state, reward, terminated, truncated, _ = jax.vmap(
            env.step, in_axes=(0, 0, 0, None)
        )(jax.random.split(step_key, episodes), env_state, action, env_params)
        total = total + jnp.where(running, reward, 0.0)
        running = running & ~(terminated | truncated)
        return (obs, env_state, total, running), None

    init = (obs, env_state, jnp.zeros((episodes,)), jnp.ones((episodes,), bool))
    (_, _, total, _), _ = jax.lax.scan(step, init, jax.random.split(key_steps, plan.eval_steps))
    return total


def observe(
    plan: Plan,
    state: RunnerState,
    t: jax.Array,
    action: jax.Array,
    next_obs: jax.Array,
    final_obs: jax.Array,
    reward: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
) -> tuple[RunnerState, jax.Array, jax.Array]:
    """Everything after the environment step ``t`` of one seed: store the transition, count
    the episodes, maybe learn, maybe update the target. ``iteration`` and the host trainer
    (``host.py``, whose environments step on the host) both call it.

    Leaves ``[E, ...]``: ``next_obs`` is the observation the next action is taken in (after a
    reset), ``final_obs`` the one the step reached (before it). Returns the state, the loss
    and the mean Q (``nan`` where no update ran).
    """
    c = plan.config
    key = jax.random.fold_in(_seed_key(plan, state.seed, _STREAM_STEP), t)
    _, _, key_learn = jax.random.split(key, 3)  # iteration's (act, env, learn) split
    terminated = jnp.asarray(terminated, bool)
    truncated = jnp.asarray(truncated, bool) & ~terminated
    buffer = replay.add(state.buffer, t, action, reward, terminated, truncated, next_obs, final_obs)
    done = terminated | truncated
    episode_return = state.episode_return + reward
    episode_length = state.episode_length + 1
    state = state.replace(
        obs=next_obs,
        buffer=buffer,
        episode_return=jnp.where(done, 0.0, episode_return),
        episode_length=jnp.where(done, 0, episode_length),
        episodes_done=state.episodes_done + done.sum(dtype=jnp.int32),
    )

    # Schedule decisions depend on t alone: real branches under vmap.
    enough = replay.num_sampleable(t, plan.rows, c.n_steps) >= (
        1 if c.replay else plan.rows - c.n_steps
    )
    learn_now = (
        ((t + 1) * c.num_envs > c.learning_starts) & ((t + 1) % plan.train_every == 0) & enough
    )
    state, loss, q_mean = jax.lax.cond(
        learn_now,
        lambda s: _learn(plan, s, key_learn, t),
        lambda s: (s, jnp.float32(jnp.nan), jnp.float32(jnp.nan)),
        state,
    )

    if c.target_network:

        def update_target(s):
            tau = s.hyper.tau
            target = jax.tree.map(
                lambda p, q_: tau * p + (1.0 - tau) * q_, s.params, s.target_params
            )
            return s.replace(target_params=target)

        state = jax.lax.cond((t + 1) % plan.target_every == 0, update_target, lambda s: s, state)
    return state, loss, q_mean


def act(plan: Plan, state: RunnerState, t: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The actions ``[E]`` of one seed in step ``t`` and the ε (float32) they were chosen with."""
    c = plan.config
    key = jax.random.fold_in(_seed_key(plan, state.seed, _STREAM_STEP), t)
    key_act, _, _ = jax.random.split(key, 3)  # iteration's (act, env, learn) split
    eps = epsilon(c, state.hyper, t, state.episodes_done)
    q = plan.network.apply(state.params, state.obs)
    return select_actions(c, state.hyper, key_act, q, eps), jnp.asarray(eps, jnp.float32)


def iteration(plan: Plan, state: RunnerState, t: jax.Array) -> tuple[RunnerState, StepLog]:
    """One vector-environment step of one seed (``act``, the environments, ``observe``);
    ``t`` is unbatched."""
    c = plan.config
    env = plan.env
    key = jax.random.fold_in(_seed_key(plan, state.seed, _STREAM_STEP), t)
    _, key_env, _ = jax.random.split(key, 3)  # the act and learn keys: act's and observe's
    action, eps = act(plan, state, t)
    next_obs, env_state, reward, terminated, truncated, info = jax.vmap(
        env.step, in_axes=(0, 0, 0, None)
    )(jax.random.split(key_env, c.num_envs), state.env_state, action, state.env_params)
    terminated = jnp.asarray(terminated, bool)
    truncated = jnp.asarray(truncated, bool) & ~terminated
    episode_return = state.episode_return + reward
    episode_length = state.episode_length + 1
    state, loss, q_mean = observe(
        plan,
        state.replace(env_state=env_state),
        t,
        action,
        next_obs,
        info["final_observation"],
        reward,
        terminated,
        truncated,
    )
    log = StepLog(
        done=terminated | truncated,
        episode_return=episode_return,
        episode_length=episode_length,
        loss=loss,
        q_mean=q_mean,
        epsilon=eps,
    )

    if plan.eval_every:

        def evaluate_now(s):
            index = (t + 1) // plan.eval_every - 1
            key_eval = jax.random.fold_in(_seed_key(plan, s.seed, _STREAM_EVAL), index)
            returns = greedy_returns(plan, s.params, s.env_params, key_eval, c.eval_episodes)
            return s.replace(eval_returns=s.eval_returns.at[index].set(returns))

        state = jax.lax.cond((t + 1) % plan.eval_every == 0, evaluate_now, lambda s: s, state)
    return state, log


# --------------------------------------------------------------------------------------------
# Many seeds: groups, devices, chunks
# --------------------------------------------------------------------------------------------


def _group_chunk(plan: Plan, length: int) -> Callable:
    """``(state [G], t0) -> (state, logs [L, G, ...])``: ``length`` steps of one group."""

    def run(group_state, t0):
        def body(carry, _):
            t, s = carry
            s, log = jax.vmap(lambda x: iteration(plan, x, t))(s)
            return (t + 1, s), log

        (_, group_state), logs = jax.lax.scan(body, (t0, group_state), None, length=length)
        return group_state, logs

    return run


class Runner:
    """Compiled pieces of one run over a mesh of devices.

    State arrays carry a leading axis of groups ``[num_groups, G, ...]``, laid out as global
    arrays with ``NamedSharding(mesh, P("seeds"))``: each device holds a contiguous block of
    groups, maps over them and vmaps within each.

    Each device runs the *single-device* program on its own block (dispatched
    asynchronously from one thread per device, so the devices work at once) rather than one
    SPMD program partitioned by ``shard_map``: measured here, the partitioned program fuses
    differently from the one-device program and its results differed in the last bit, which
    would make a seed's numbers depend on the device count. One program for every device
    count keeps them bit-identical. Under ``jax.distributed`` each process drives its own
    (addressable) devices.
    """

    def __init__(self, plan: Plan, mesh: Mesh):
        self.plan = plan
        self.mesh = mesh
        self.sharding = NamedSharding(mesh, P("seeds"))
        self.devices = [
            d for d in mesh.devices.reshape(-1) if d.process_index == jax.process_index()
        ]
        self._chunks: dict[int, Callable] = {}

        def init_groups(seeds, hyper, env_params):
            per_group = jax.vmap(lambda s, h, e: init_seed(plan, s, h, e))
            return jax.lax.map(lambda args: per_group(*args), (seeds, hyper, env_params))

        self._init = jax.jit(init_groups)

    # -- moving between the global arrays and each device's block ----------------------

    def local_blocks(self, tree: Any) -> list[Any]:
        """A global (sharded) pytree as one pytree per local device."""
        leaves, treedef = jax.tree.flatten(tree)
        blocks: list[list[jax.Array]] = [[] for _ in self.devices]
        for leaf in leaves:
            shards = {shard.device: shard.data for shard in leaf.addressable_shards}
            for i, device in enumerate(self.devices):
                blocks[i].append(shards[device])
        return [jax.tree.unflatten(treedef, block) for block in blocks]

    def global_array(self, blocks: list[Any]) -> Any:
        """Per-device pytrees back into global arrays sharded over the mesh."""
        treedef = jax.tree.structure(blocks[0])
        per_device = [jax.tree.leaves(block) for block in blocks]
        num_blocks = self.mesh.devices.size
        leaves = []
        for parts in zip(*per_device, strict=True):
            shape = (parts[0].shape[0] * num_blocks, *parts[0].shape[1:])
            leaves.append(
                jax.make_array_from_single_device_arrays(shape, self.sharding, list(parts))
            )
        return jax.tree.unflatten(treedef, leaves)

    def _on_each_device(self, fn: Callable, blocks: list[tuple]) -> list[Any]:
        if len(blocks) == 1:
            return [fn(*blocks[0])]
        with ThreadPoolExecutor(len(blocks)) as pool:
            return list(pool.map(lambda args: fn(*args), blocks))

    # -- the run ------------------------------------------------------------------------

    def put(self, tree: Any) -> Any:
        """Host arrays ``[num_groups, ...]`` (the same in every process) onto the mesh."""
        if jax.process_count() == 1:
            return jax.device_put(tree, self.sharding)

        def place(x):
            x = np.asarray(x)
            return jax.make_array_from_callback(x.shape, self.sharding, lambda index: x[index])

        return jax.tree.map(place, tree)

    def init(self, seeds: np.ndarray, hyper: Hyper, env_params: Any) -> RunnerState:
        blocks = self.local_blocks(self.put((seeds, hyper, env_params)))
        return self.global_array(self._on_each_device(self._init, [tuple(b) for b in blocks]))

    def abstract_state(self, seeds: np.ndarray, hyper: Hyper, env_params: Any) -> Any:
        """Shapes and dtypes of the global state ``init`` would make."""
        per_device = len(seeds) // self.mesh.devices.size
        cut = jax.tree.map(lambda x: np.asarray(x)[:per_device], (seeds, hyper, env_params))
        shapes = jax.eval_shape(self._init, *cut)
        scale = self.mesh.devices.size
        return jax.tree.map(
            lambda x: jax.ShapeDtypeStruct((x.shape[0] * scale, *x.shape[1:]), x.dtype), shapes
        )

    def run_chunk(
        self, state: RunnerState, t0: int, length: int
    ) -> tuple[RunnerState, StepLog, jax.Array]:
        """``length`` steps from step ``t0`` on every device; the old state is donated.

        Returns at once (JAX dispatches asynchronously): the new state, the chunk's logs and
        a copy of ``state.diverged`` that the next chunk's donation leaves readable.
        """
        if length not in self._chunks:
            group_run = _group_chunk(self.plan, length)

            def run_groups(block, t):
                block, logs = jax.lax.map(lambda g: group_run(g, t), block)
                return block, logs, block.diverged

            self._chunks[length] = jax.jit(run_groups, donate_argnums=0)
        fn = self._chunks[length]
        blocks = self.local_blocks(state)
        outs = self._on_each_device(
            fn,
            [
                (block, jax.device_put(jnp.int32(t0), device))
                for block, device in zip(blocks, self.devices, strict=True)
            ],
        )
        new_state = self.global_array([o[0] for o in outs])
        logs = self.global_array([o[1] for o in outs])
        diverged = self.global_array([o[2] for o in outs])
        return new_state, logs, diverged


def to_host(tree: Any) -> Any:
    """Global arrays as numpy on this host; under ``jax.distributed`` every process gathers
    every shard (a collective: all processes call it at the same point of the loop)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return jax.tree.map(
        lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), tree
    )


def _chunk_length(iterations: int, target: int) -> int:
    """A chunk length near ``target`` that divides ``iterations`` (one compilation)."""
    target = max(1, min(target, iterations))
    for length in range(target, max(target // 4, 1) - 1, -1):
        if iterations % length == 0:
            return length
    return target


# --------------------------------------------------------------------------------------------
# Host-side bookkeeping
# --------------------------------------------------------------------------------------------


class _Progress:
    def __init__(self, total_steps: int, num_seeds: int, enabled: bool):
        self.total = total_steps
        self.num_seeds = num_seeds
        self.enabled = enabled
        self.start = time.perf_counter()
        self.start_step = 0

    def update(self, step: int, recent_return: float, num_diverged: int) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        done = step - self.start_step
        rate = done / elapsed if elapsed > 0 else float("nan")
        eta = (self.total - step) / rate if rate > 0 else float("nan")
        eta_text = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--"
        line = (
            f"\rstep {step:,}/{self.total:,} ({100 * step / self.total:5.1f}%) | "
            f"{rate * self.num_seeds:,.0f} env-steps/s over {self.num_seeds} seeds | "
            f"mean recent return {recent_return:.2f} | ETA {eta_text}"
        )
        if num_diverged:
            line += f" | diverged: {num_diverged}"
        if sys.stderr.isatty():
            print(line, end="", file=sys.stderr, flush=True)
        else:
            print(line[1:], file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and sys.stderr.isatty():
            print(file=sys.stderr, flush=True)


class _History:
    """Per-seed episode records and binned learner metrics, accumulated chunk by chunk."""

    def __init__(self, num_seeds: int, iterations: int, log_interval: int, num_envs: int):
        self.num_envs = num_envs
        self.log_interval = log_interval
        bins = -(-iterations // log_interval)
        self.sums = {k: np.zeros((num_seeds, bins)) for k in ("loss", "q_mean", "epsilon")}
        self.counts = {k: np.zeros((num_seeds, bins)) for k in ("loss", "q_mean", "epsilon")}
        self.returns: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.lengths: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.end_steps: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]

    def add(self, logs: StepLog, t0: int) -> None:
        """``logs`` leaves ``[S, L, ...]`` for iterations ``t0 .. t0 + L - 1``."""
        length = logs.done.shape[1]
        bins = (t0 + np.arange(length)) // self.log_interval
        for name in ("loss", "q_mean", "epsilon"):
            values = np.asarray(getattr(logs, name), np.float64)  # [S, L]
            valid = np.isfinite(values)
            for s in range(values.shape[0]):
                np.add.at(self.sums[name][s], bins[valid[s]], values[s][valid[s]])
                np.add.at(self.counts[name][s], bins[valid[s]], 1)
        done = np.asarray(logs.done)  # [S, L, E]
        for s in range(done.shape[0]):
            step_idx, _ = np.nonzero(done[s])
            self.returns[s].append(np.asarray(logs.episode_return[s])[done[s]])
            self.lengths[s].append(np.asarray(logs.episode_length[s])[done[s]])
            self.end_steps[s].append((t0 + step_idx + 1) * self.num_envs)

    def recent_return(self, window: int = 10) -> float:
        means = []
        for chunks in self.returns:
            values = np.concatenate(chunks) if chunks else np.zeros(0)
            if values.size:
                means.append(values[-window:].mean())
        return float(np.mean(means)) if means else float("nan")

    def state(self) -> dict[str, np.ndarray]:
        """Arrays that checkpoint the history exactly."""
        out: dict[str, np.ndarray] = {}
        for name in self.sums:
            out[f"sum_{name}"] = self.sums[name]
            out[f"count_{name}"] = self.counts[name]
        for kind in ("returns", "lengths", "end_steps"):
            lists = getattr(self, kind)
            flat = [np.concatenate(c) if c else np.zeros(0) for c in lists]
            out[f"{kind}_sizes"] = np.asarray([f.size for f in flat])
            out[f"{kind}_values"] = np.concatenate(flat) if flat else np.zeros(0)
        return out

    def restore(self, data: dict[str, np.ndarray]) -> None:
        for name in self.sums:
            self.sums[name] = np.array(data[f"sum_{name}"])
            self.counts[name] = np.array(data[f"count_{name}"])
        for kind in ("returns", "lengths", "end_steps"):
            sizes = data[f"{kind}_sizes"]
            values = np.split(data[f"{kind}_values"], np.cumsum(sizes)[:-1])
            setattr(self, kind, [[v] for v in values])

    def padded(self, kind: str, dtype: Any) -> np.ndarray:
        lists = [np.concatenate(c) if c else np.zeros(0) for c in getattr(self, kind)]
        width = max((x.size for x in lists), default=0)
        fill = np.nan if np.issubdtype(dtype, np.floating) else -1
        out = np.full((len(lists), width), fill, dtype=dtype)
        for i, x in enumerate(lists):
            out[i, : x.size] = x
        return out

    def means(self, name: str) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.sums[name] / self.counts[name]


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def _default_mesh(devices: Sequence[jax.Device] | None) -> Mesh:
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must not be empty")
    return Mesh(np.asarray(devices), ("seeds",))


def _pad_to_groups(values: np.ndarray, group: int, num_devices: int) -> np.ndarray:
    multiple = group * num_devices
    padded_len = -(-len(values) // multiple) * multiple
    pad = padded_len - len(values)
    return np.concatenate([values, np.repeat(values[-1:], pad, axis=0)]) if pad else values


def _grouped(tree: Any, group: int) -> Any:
    return jax.tree.map(lambda x: np.asarray(x).reshape((-1, group, *np.shape(x)[1:])), tree)


def _ungrouped(tree: Any, count: int) -> Any:
    def flat(x):
        x = np.asarray(x)
        return x.reshape((x.shape[0] * x.shape[1], *x.shape[2:]))[:count]

    return jax.tree.map(flat, tree)


def estimate_memory(plan: Plan, num_padded_seeds: int, env_params: Any) -> int:
    """Bytes of the device state of a run (buffers dominate), from shapes alone."""
    hyper = Hyper.from_config(plan.config)
    shapes = jax.eval_shape(lambda: init_seed(plan, jnp.int32(0), hyper, env_params))
    per_seed = sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes))
    return per_seed * num_padded_seeds


def _available_memory(device: jax.Device) -> int | None:
    if device.platform == "cpu":
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            return None
    stats = device.memory_stats() or {}
    limit = stats.get("bytes_limit")
    return int(limit - stats.get("bytes_in_use", 0)) if limit else None


def _check_memory(plan: Plan, num_padded: int, env_params: Any, mesh: Mesh) -> None:
    needed = estimate_memory(plan, num_padded, env_params)
    num_devices = mesh.devices.size
    device = mesh.devices.flat[0]
    available = _available_memory(device)
    if available is None:
        return
    # CPU devices share the host's memory; accelerators each hold their share of the seeds.
    per_place = needed if device.platform == "cpu" else needed / num_devices
    if per_place * 1.25 > available:
        buffer_shape = jax.eval_shape(
            lambda: replay.init(
                jnp.zeros((plan.config.num_envs, *plan.obs_shape), plan.obs_dtype),
                plan.rows,
                plan.slots,
            )
        )
        buffer_bytes = sum(
            math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(buffer_shape)
        )
        raise MemoryError(
            f"this run needs about {per_place / 2**30:.2f} GiB per device "
            f"({num_padded} seeds × {needed / num_padded / 2**20:.1f} MiB, of which the replay "
            f"buffer is {buffer_bytes / 2**20:.1f} MiB per seed) but {available / 2**30:.2f} GiB "
            "is available: lower buffer_size, the number of seeds or num_envs"
        )


def train(
    config: DQNConfig,
    env: Any,
    seeds: int | Sequence[int] = 64,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_steps: int | None = None,
    log_interval: int | None = None,
    progress: bool = True,
    checkpoint_dir: str | os.PathLike | None = None,
    resume: bool = False,
    callback: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train one DQN per seed, all seeds in one jitted computation; see the README.

    Args:
      config: the run's hyperparameters.
      env: an id (``"Tank-v0"``), an ``(env, params)`` pair from ``jaxdqn.make``, or any
        gymnax-protocol environment (its ``default_params`` are used).
      seeds: a count (seeds ``0 .. n-1``) or an explicit list of distinct ints.
      devices: devices to shard the seeds over (default: all local devices).
      chunk_steps: environment steps per jitted chunk between host updates (default: about
        a twentieth of the run). It never changes the result.
      log_interval: environment steps per bin of the logged loss / Q / ε curves.
      progress: draw a progress line on stderr.
      checkpoint_dir: save an orbax checkpoint after every chunk there; with ``resume``,
        continue from the latest one (bit-identical to an uninterrupted run).
    """
    from jaxdqn.host import is_gymnasium_spec, train_host

    if is_gymnasium_spec(env):
        # Host-stepped Gymnasium environments ("gymnasium:<id>" or ("gymnasium:<id>", kwargs)):
        # acting and learning stay jitted on the device.

        return train_host(
            config,
            env,
            resolve_seeds(seeds),
            devices=devices,
            log_interval=log_interval,
            progress=progress,
            checkpoint_dir=checkpoint_dir,
            resume=resume,
            callback=callback,
        )
    return _run(
        config,
        env,
        resolve_seeds(seeds),
        None,
        devices=devices,
        chunk_steps=chunk_steps,
        log_interval=log_interval,
        progress=progress,
        checkpoint_dir=checkpoint_dir,
        resume=resume,
        callback=callback,
    )


def _run(
    config: DQNConfig,
    env: Any,
    seed_values: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_steps: int | None = None,
    log_interval: int | None = None,
    progress: bool = True,
    checkpoint_dir: str | os.PathLike | None = None,
    resume: bool = False,
    callback: Callable[[int], None] | None = None,
) -> TrainResult:
    """``train`` for rows ``seed_values`` (a sweep repeats seeds across grid points)."""
    if not isinstance(config, DQNConfig):
        raise ValueError(f"config must be a DQNConfig, got {type(config).__name__}")
    env_id, environment, env_params = resolve_env(env)
    num_seeds = len(seed_values)
    plan = make_plan(config, environment, env_params)
    mesh = _default_mesh(devices)
    group = config.seed_group_size
    iterations = config.num_iterations

    hyper_values = {
        name: np.full(num_seeds, getattr(config, name), np.float32)
        for name in Hyper.__dataclass_fields__
    }
    if hyper_overrides:
        hyper_values.update({k: np.asarray(v, np.float32) for k, v in hyper_overrides.items()})
    per_seed_env = jax.tree.map(
        lambda x: np.broadcast_to(np.asarray(x), (num_seeds, *np.shape(x))), env_params
    )
    # Never more devices than groups: a device would only compute padding.
    num_groups = -(-num_seeds // group)
    if mesh.devices.size > num_groups and jax.process_count() == 1:
        mesh = Mesh(mesh.devices.reshape(-1)[:num_groups], ("seeds",))
    padded_seeds = _pad_to_groups(seed_values, group, mesh.devices.size)
    num_padded = len(padded_seeds)
    if num_padded != num_seeds and jax.process_index() == 0:
        print(
            f"jaxdqn: {num_seeds} seeds padded to {num_padded} "
            f"(groups of {group} × {mesh.devices.size} device(s)); the padding is dropped",
            file=sys.stderr,
        )
    pad = lambda x: _pad_to_groups(np.asarray(x), group, mesh.devices.size)  # noqa: E731
    hyper = Hyper(**{k: pad(v) for k, v in hyper_values.items()})
    env_params_padded = jax.tree.map(pad, per_seed_env)
    _check_memory(plan, num_padded, env_params, mesh)

    runner = Runner(plan, mesh)
    default_chunk = max(1, iterations // 20)
    length = _chunk_length(
        iterations, default_chunk if chunk_steps is None else max(1, chunk_steps // config.num_envs)
    )
    log_every = max(1, (log_interval // config.num_envs) if log_interval else iterations // 500)
    history = _History(num_seeds, iterations, log_every, config.num_envs)

    from jaxdqn import checkpoint as ckpt  # local: orbax is slow to import

    grouped_args = _grouped((padded_seeds.astype(np.int32), hyper, env_params_padded), group)
    t = 0
    state = None
    if checkpoint_dir is not None and resume:
        abstract = runner.abstract_state(*grouped_args)
        restored = ckpt.restore(
            checkpoint_dir, config, env_id, seed_values, abstract, max_step=iterations
        )
        if restored is not None:
            state, t, history_data = restored
            history.restore(history_data)
            state = runner.put(state)
    if state is None:
        state = runner.init(*grouped_args)

    bar = _Progress(config.total_timesteps, num_seeds, progress and jax.process_index() == 0)
    bar.start_step = t * config.num_envs
    wall_start = time.perf_counter()
    interrupted = False

    # The host's work on a chunk (its logs, the progress bar, the checkpoint) overlaps the
    # device's work on the next: that chunk is dispatched first. Its state donates the
    # current one, so a checkpoint copies the current state to the host before.
    def dispatch(state: RunnerState, t0: int) -> tuple | None:
        if t0 >= iterations:
            return None
        steps = min(length, iterations - t0)
        return (t0, t0 + steps, *runner.run_chunk(state, t0, steps))

    pending = dispatch(state, t)
    try:
        while pending is not None:
            t0, t, state, logs, diverged_now = pending
            host_state = None
            try:
                if checkpoint_dir is not None:
                    # Under jax.distributed every process gathers (a collective) and
                    # process 0 writes: the checkpoint directory must be shared.
                    host_state = to_host(state)
                pending = dispatch(state, t)
                host_logs, diverged = to_host((logs, diverged_now))
            except KeyboardInterrupt:
                interrupted = True
                if checkpoint_dir is not None and host_state is None:
                    host_state = to_host(state)  # not donated yet: the interrupt came first
                host_logs, diverged = to_host((logs, diverged_now))
            history.add(_logs_to_seeds(host_logs, num_seeds), t0)
            num_diverged = int(np.asarray(diverged).reshape(-1)[:num_seeds].sum())
            bar.update(t * config.num_envs, history.recent_return(), num_diverged)
            if host_state is not None and jax.process_index() == 0:
                ckpt.save(
                    checkpoint_dir, host_state, t, history.state(), config, env_id, seed_values
                )
            if interrupted:
                raise KeyboardInterrupt
            if callback is not None:
                callback(t * config.num_envs)
    except KeyboardInterrupt:
        bar.close()
        where = f"; resume with resume=True from {checkpoint_dir}" if checkpoint_dir else ""
        print(f"jaxdqn: interrupted at step {t * config.num_envs:,}{where}", file=sys.stderr)
        raise
    bar.close()
    wall_time = time.perf_counter() - wall_start

    final = _ungrouped(
        to_host(
            {
                "params": state.params,
                "eval_returns": state.eval_returns,
                "diverged": state.diverged,
                "diverged_step": state.diverged_step,
            }
        ),
        num_seeds,
    )
    return TrainResult(
        env_id=env_id,
        config=config,
        seeds=seed_values,
        episode_returns=history.padded("returns", np.float32),
        episode_lengths=history.padded("lengths", np.int64),
        episode_end_steps=history.padded("end_steps", np.int64),
        log_steps=(np.arange(history.sums["loss"].shape[1]) + 1) * log_every * config.num_envs,
        loss=history.means("loss"),
        q_mean=history.means("q_mean"),
        epsilon=history.means("epsilon"),
        eval_steps=(np.arange(plan.num_evals) + 1) * plan.eval_every * config.num_envs,
        eval_episode_returns=np.asarray(final["eval_returns"]),
        diverged=np.asarray(final["diverged"]),
        diverged_step=np.asarray(final["diverged_step"]),
        params=final["params"],
        hyperparams={k: np.asarray(v) for k, v in hyper_values.items()},
        wall_time=wall_time,
    )


def _logs_to_seeds(logs: StepLog, num_seeds: int) -> StepLog:
    """``[groups, L, G, ...]`` device logs to ``[S, L, ...]``."""

    def reorder(x):
        x = np.asarray(x)
        x = np.moveaxis(x, 2, 1)  # [groups, G, L, ...]
        return x.reshape((-1, *x.shape[2:]))[:num_seeds]

    return jax.tree.map(reorder, logs)


def evaluate(
    result: TrainResult, env: Any = None, episodes: int = 10, *, seed_offset: int = 0
) -> np.ndarray:
    """Greedy returns ``[seeds, episodes]`` of every seed's final network.

    ``env`` defaults to the result's own environment id. Episodes are drawn from each seed's
    evaluation stream (``seed_offset`` picks another draw), one episode per copy, run to the
    environment's time limit.
    """
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    from jaxdqn.host import evaluate_host, is_gymnasium_spec

    if is_gymnasium_spec(result.env_id if env is None else env):
        return evaluate_host(result, episodes, env=env, seed_offset=seed_offset)
    env_id, environment, env_params = resolve_env(result.env_id if env is None else env)
    plan = make_plan(result.config, environment, env_params)
    if not plan.eval_steps:
        raise ValueError(f"{env_id}: evaluation needs an environment with max_steps_in_episode")
    plan = dataclasses.replace(plan, eval_steps=plan.eval_steps)

    @jax.jit
    def run(params, seeds):
        def one(p, s):
            key = jax.random.fold_in(_seed_key(plan, s, _STREAM_EVAL), 2**30 + seed_offset)
            return greedy_returns(plan, p, env_params, key, episodes)

        return jax.vmap(one)(params, seeds)

    return np.asarray(run(result.params, jnp.asarray(result.seeds, jnp.int32)))


def q_values(result: TrainResult, obs: Any, env: Any = None) -> np.ndarray:
    """Every seed's final ``Q(obs)``: ``obs [..., *obs_shape] -> [S, ..., num_actions]``."""
    from jaxdqn.host import is_gymnasium_spec, q_values_host

    if is_gymnasium_spec(result.env_id if env is None else env):
        return q_values_host(result, obs, env)
    _, environment, env_params = resolve_env(result.env_id if env is None else env)
    plan = make_plan(result.config, environment, env_params)
    obs = jnp.asarray(obs)
    fn = jax.jit(jax.vmap(plan.network.apply, in_axes=(0, None)))
    return np.asarray(fn(result.params, obs))


def sweep(
    config: DQNConfig,
    env: Any,
    seeds: int | Sequence[int] = 16,
    grid: dict[str, Sequence[Any]] | None = None,
    **train_kwargs: Any,
) -> list[tuple[dict[str, Any], TrainResult]]:
    """Train every point of ``grid`` × ``seeds``; returns ``[(setting, result), ...]``.

    Fields in ``SWEEPABLE_FIELDS`` (learning rate, γ, τ, ε schedule, ...) are vmapped inside
    one compilation: every (value, seed) pair is one row of the batch. Any other field
    changes shapes or the step schedule and runs as a separate compilation (said on stderr).
    Every grid point uses the same seeds.
    """
    import itertools

    grid = dict(grid or {})
    for name, values in grid.items():
        if name not in DQNConfig.__dataclass_fields__:
            raise ValueError(f"grid field {name!r} is not a DQNConfig field")
        if not isinstance(values, list | tuple) or not values:
            raise ValueError(f"grid[{name!r}] must be a non-empty list, got {values!r}")
    # Validate every value before any work starts.
    for name, values in grid.items():
        for value in values:
            config.replace(**{name: value})
    seed_values = resolve_seeds(seeds)
    vmapped = [n for n in grid if n in SWEEPABLE_FIELDS]
    separate = [n for n in grid if n not in SWEEPABLE_FIELDS]
    if separate:
        print(
            f"jaxdqn.sweep: {', '.join(separate)} change shapes or the step schedule; "
            "each combination is a separate compilation",
            file=sys.stderr,
        )
    out: list[tuple[dict[str, Any], TrainResult]] = []
    for structural in itertools.product(*(grid[n] for n in separate)):
        base = config.replace(**dict(zip(separate, structural, strict=True)))
        points = list(itertools.product(*(grid[n] for n in vmapped)))
        hyper = {
            name: np.repeat(np.asarray([p[i] for p in points], np.float32), len(seed_values))
            for i, name in enumerate(vmapped)
        }
        # One row per (point, seed): rows of different points share their seeds.
        all_seeds = np.tile(seed_values, len(points))
        result = _run(base, env, all_seeds, hyper, **train_kwargs)
        for k, point in enumerate(points):
            rows = slice(k * len(seed_values), (k + 1) * len(seed_values))
            setting = dict(zip(separate, structural, strict=True)) | dict(
                zip(vmapped, point, strict=True)
            )
            out.append(
                (
                    setting,
                    result.select(
                        rows, config=base.replace(**dict(zip(vmapped, point, strict=True)))
                    ),
                )
            )
    return out
