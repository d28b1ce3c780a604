"""The device driver: pure-JAX environments stepped inside the jitted, vmapped run.

Seeds run in groups of ``config.seed_group_size``: ``vmap`` inside a group, ``map_groups`` over
the groups of a device, one program per device. The per-device batch is always one group, so
a seed's floating-point results do not depend on how many seeds or devices there are. The
host runs one ``lax.scan`` chunk after another, reading each chunk's logs, drawing progress
and checkpointing while the device already runs the next.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxdqn.config import DQNConfig
from jaxdqn.devices import on_each_device, pad_index
from jaxdqn.dqn.agent import (
    STREAM_EVAL,
    Plan,
    SeedState,
    StepLog,
    init_seed,
    iteration,
    make_plan,
    seed_key,
)
from jaxdqn.dqn.evaluate import greedy_returns
from jaxdqn.dqn.update import Hyper
from jaxdqn.envs import record as env_record
from jaxdqn.envs.resolve import ResolvedEnv
from jaxdqn.io.checkpoint import RunIdentity
from jaxdqn.io.results import TrainResult
from jaxdqn.options import RunOptions
from jaxdqn.run import common, loop, memory, programs


def map_groups(fn: Callable, block: Any) -> tuple[Any, Any]:
    """``fn(group) -> (group, out)`` over the leading (groups) axis of ``block``, one group
    after another, each written back into ``block`` in place; returns ``(block, outs)`` with
    the outs stacked. ``lax.map`` would stack the new groups in a second buffer: a copy of
    every replay buffer in the program's temporaries (XLA's memory analysis of a MinAtar
    chunk: 618 MiB of temporaries beside a 624 MiB state, against one group's here, and
    none for one group per device)."""
    count = jax.tree.leaves(block)[0].shape[0]
    if count == 1:
        group, out = fn(jax.tree.map(lambda x: x[0], block))
        return jax.tree.map(lambda x: x[None], (group, out))

    def body(block, i):
        group, out = fn(jax.tree.map(lambda x: jax.lax.dynamic_index_in_dim(x, i, 0, False), block))
        block = jax.tree.map(
            lambda x, g: jax.lax.dynamic_update_index_in_dim(x, g, i, 0), block, group
        )
        return block, out

    return jax.lax.scan(body, block, jnp.arange(count))


def device_chunk(step: Callable, length: int) -> Callable:
    """``(block [groups, G, ...], t0) -> (block, logs [groups, L, G, ...])``: ``length`` steps
    of ``step(seed_state, t) -> (seed_state, log)``, vmapped within a group, over one
    device's groups one after another (``map_groups``)."""

    def run_group(group_state, t0):
        def body(carry, _):
            t, s = carry
            s, log = jax.vmap(lambda x: step(x, t))(s)
            return (t + 1, s), log

        (_, group_state), logs = jax.lax.scan(body, (t0, group_state), None, length=length)
        return group_state, logs

    return lambda block, t0: map_groups(lambda g: run_group(g, t0), block)


# The jitted programs of a plan, kept for the runs after it (as the host driver's
# ``_group_programs``): a second ``train`` of an equal plan (the same config, and the same
# environment object, which ``resolve`` reuses for an id) traces, lowers and compiles nothing
# again. A plan's programs depend on the plan alone; the seeds, hyperparameter rows and
# environment parameters are their arguments.
@functools.lru_cache(maxsize=16)
def _init_program(plan: Plan) -> Callable:
    """``(seeds, hyper, env_params) [num_groups, G, ...] -> state``: every group's initial state."""

    def init_groups(seeds, hyper, env_params):
        per_group = jax.vmap(lambda s, h, e: init_seed(plan, s, h, e))
        return jax.lax.map(lambda args: per_group(*args), (seeds, hyper, env_params))

    return jax.jit(init_groups)


@functools.lru_cache(maxsize=32)
def _chunk_program(plan: Plan, length: int) -> Callable:
    """``(block, t0) -> (block, logs, block.diverged)``: ``length`` steps of a device's block."""
    chunk = device_chunk(lambda s, t: iteration(plan, s, t), length)

    def run_groups(block, t):
        block, logs = chunk(block, t)
        return block, logs, block.diverged

    return jax.jit(run_groups, donate_argnums=0)


@functools.lru_cache(maxsize=16)
def _init_once(plan: Plan) -> Callable:
    """``_init_program`` compiled once for all CPU devices (``programs.CompiledOnce``)."""
    return programs.CompiledOnce(_init_program(plan))


@functools.lru_cache(maxsize=32)
def _chunk_once(plan: Plan, length: int) -> Callable:
    """``_chunk_program`` compiled once for all CPU devices (``programs.CompiledOnce``)."""
    return programs.CompiledOnce(_chunk_program(plan, length))


def _per_device(program: Callable, once: Callable) -> Callable:
    """The plain ``jit`` where the persistent compilation cache is on: each device compiles
    its own, which the cache keeps for later processes (it keys a CPU executable on its
    device, so one loaded for another device would leave that device's entry unwritten);
    with the cache off, ``once``: one compile, loaded for every further device."""
    return program if programs.store_dir() is not None else once


@functools.lru_cache(maxsize=16)
def _stored_init(plan: Plan, key: str) -> Callable:
    """``_init_program``, lowered once into the program store (``programs``)."""
    return programs.StoredProgram(_init_program(plan), "init_groups", key, donate=False)


@functools.lru_cache(maxsize=32)
def _stored_chunk(plan: Plan, length: int, key: str) -> Callable:
    """``_chunk_program``, lowered once into the program store (``programs``)."""
    return programs.StoredProgram(_chunk_program(plan, length), f"run_groups-{length}", key, True)


def to_host(tree: Any) -> Any:
    """Global arrays as numpy on this host; under ``jax.distributed`` every process gathers
    every shard (a collective: all processes call it at the same point of the loop)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return jax.tree.map(
        lambda x: np.asarray(multihost_utils.process_allgather(x, tiled=True)), tree
    )


def _grouped(tree: Any, group: int) -> Any:
    return jax.tree.map(lambda x: np.asarray(x).reshape((-1, group, *np.shape(x)[1:])), tree)


def _ungrouped(tree: Any, count: int) -> Any:
    def flat(x):
        x = np.asarray(x)
        return x.reshape((x.shape[0] * x.shape[1], *x.shape[2:]))[:count]

    return jax.tree.map(flat, tree)


def _logs_to_seeds(logs: StepLog, num_seeds: int) -> StepLog:
    """``[groups, L, G, ...]`` device logs to ``[S, L, ...]``."""

    def reorder(x):
        x = np.asarray(x)
        x = np.moveaxis(x, 2, 1)  # [groups, G, L, ...]
        return x.reshape((-1, *x.shape[2:]))[:num_seeds]

    return jax.tree.map(reorder, logs)


def device_mesh(devices: Sequence[jax.Device] | None, num_groups: int) -> Mesh:
    """A 1-D mesh ``("seeds",)`` of ``devices`` (default: all), never more devices than
    seed groups (a device would only compute padding)."""
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must not be empty")
    if len(devices) > num_groups and jax.process_count() == 1:
        devices = devices[:num_groups]
    return Mesh(np.asarray(devices), ("seeds",))


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


def train(
    config: DQNConfig,
    env: ResolvedEnv,
    seeds: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None,
    options: RunOptions,
) -> TrainResult:
    """Train one DQN per row of ``seeds`` on the pure-JAX environment ``env``."""
    return loop.run(prepare(config, env, seeds, hyper_overrides, options), options)


def prepare(
    config: DQNConfig,
    env: ResolvedEnv,
    seeds: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None,
    options: RunOptions,
) -> DeviceRun:
    """The run, checked and ready to start: the plan made once, one seed's state traced once
    for its memory (``memory.seed_state_bytes``), the seed group chosen, memory checked."""
    plan = make_plan(config, env.environment, env.env_params)
    state_bytes = memory.seed_state_bytes(plan, env.env_params)
    devices = list(jax.devices() if options.devices is None else options.devices)
    if config.seed_group_size is None and options.resume and options.checkpoint_dir is not None:
        from jaxdqn.io.checkpoint import saved_group_size

        if (group := saved_group_size(options.checkpoint_dir)) is not None:
            plan = dataclasses.replace(plan, config=config.replace(seed_group_size=group))
    plan = memory.with_group_size(plan, len(seeds), state_bytes, devices)
    saved_env = env_record.describe(env.env_id, env.environment, env.env_params)
    hyper_values = common.hyper_rows(config, len(seeds), hyper_overrides)
    return DeviceRun(
        plan, env, seeds, hyper_values, options, state_bytes=state_bytes, saved_env=saved_env
    )


class DeviceRun:
    """One run over a mesh of devices: the chunk loop's driver (``loop.Driver``) for a
    pure-JAX environment, and the compiled programs it dispatches.

    The state carries a leading axis of groups ``[num_groups, G, ...]``, laid out as global
    arrays with ``NamedSharding(mesh, P("seeds"))``: each device holds a contiguous block of
    groups, maps over them and vmaps within each. Each device runs the single-device program
    on its own block, dispatched from one thread per device, rather than one SPMD program
    (whose fusion differs in the last bit): a seed's numbers do not depend on the device
    count. Under ``jax.distributed`` each process drives its own devices. The state stays on
    the devices, and each chunk is dispatched before the previous one's logs are read.
    """

    overlaps = True

    def __init__(
        self,
        plan: Plan,
        env: ResolvedEnv,
        seeds: np.ndarray,
        hyper_values: dict[str, np.ndarray],
        options: RunOptions,
        *,
        state_bytes: memory.StateBytes | None = None,
        saved_env: tuple[Any, Any] | None = None,
    ):
        config = plan.config
        num_seeds, group = len(seeds), config.seed_group_size
        self.plan, self.env_id, self.seeds = plan, env.env_id, seeds
        self.mesh = device_mesh(options.devices, -(-num_seeds // group))
        self.sharding = NamedSharding(self.mesh, P("seeds"))
        self.devices = [
            d for d in self.mesh.devices.reshape(-1) if d.process_index == jax.process_index()
        ]
        memory.check_mesh_memory(
            plan,
            num_seeds,
            env.env_params,
            list(self.mesh.devices.flat),
            checkpoints=options.checkpoint_dir is not None,
            state_bytes=state_bytes,
        )
        multiple = group * self.mesh.devices.size
        index = pad_index(num_seeds, multiple)
        common.say_padding(
            num_seeds, len(index), f"groups of {group} × {self.mesh.devices.size} device(s)"
        )
        self.hyper_values = hyper_values
        hyper = Hyper(**{k: v[index] for k, v in hyper_values.items()})
        per_seed_env = jax.tree.map(
            lambda x: np.broadcast_to(np.asarray(x), (len(index), *np.shape(x))), env.env_params
        )
        self.grouped_args = _grouped((seeds[index].astype(np.int32), hyper, per_seed_env), group)
        record, params_state = saved_env or (None, None)
        self.result_env = {"env": record, "env_params": params_state, "env_object": env.argument}
        env_identity = None if record is None else env_record.identity(record, params_state)
        self.identity = RunIdentity(plan.config, env.env_id, seeds, env_identity)
        self.checkpoint_dir, self.resume = options.checkpoint_dir, options.resume
        self.checkpoints = options.checkpoint_dir is not None
        self.state: SeedState | None = None
        self._pending: collections.deque = collections.deque()
        self._kept: Any = None  # the host copy of the state a checkpoint writes
        self._init = _init_program(plan)
        # Where the environment is one jaxdqn.make built, the programs run from their lowered
        # form on disk (programs.py): a later process skips tracing and lowering them.
        self.program_key = programs.plan_key(plan.config, env_identity)

    # -- the mesh ------------------------------------------------------------------------------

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

    def put(self, tree: Any) -> Any:
        """Host arrays ``[num_groups, ...]`` (the same in every process) onto the mesh."""
        if jax.process_count() == 1:
            return jax.device_put(tree, self.sharding)

        def place(x):
            x = np.asarray(x)
            return jax.make_array_from_callback(x.shape, self.sharding, lambda index: x[index])

        return jax.tree.map(place, tree)

    def block_shapes(self) -> Any:
        """Shapes and dtypes of one device's block of the initial state."""
        per_device = self.grouped_args[0].shape[0] // self.mesh.devices.size
        cut = jax.tree.map(lambda x: np.asarray(x)[:per_device], self.grouped_args)
        return jax.eval_shape(self._init, *cut)

    def abstract_state(self) -> Any:
        """Shapes and dtypes of the global initial state (what a checkpoint must match)."""
        scale = self.mesh.devices.size
        return jax.tree.map(
            lambda x: jax.ShapeDtypeStruct((x.shape[0] * scale, *x.shape[1:]), x.dtype),
            self.block_shapes(),
        )

    def chunk_program(self, length: int) -> Callable:
        """The program of ``length`` steps that each device runs on its block of groups:
        ``(block, t0) -> (block, logs, block.diverged)``, the block donated; from the program
        store where the run has a key (``programs``), else the ``jit``."""
        if self.program_key is None:
            return _per_device(_chunk_program(self.plan, length), _chunk_once(self.plan, length))
        return _stored_chunk(self.plan, length, self.program_key)

    def chunk_memory(self, length: int):
        """XLA's memory analysis of one device's chunk program, compiled from shapes alone
        (``Compiled.memory_analysis()``: its arguments, outputs, aliases and temporaries)."""
        step = jax.ShapeDtypeStruct((), jnp.int32)
        program = _chunk_program(self.plan, length).lower(self.block_shapes(), step)
        return program.compile().memory_analysis()

    # -- the chunk loop's driver ---------------------------------------------------------------

    def start(self, history: common.History) -> int:
        """The state to start from: restored from the latest checkpoint when resuming."""
        from jaxdqn.io import checkpoint as ckpt  # local: orbax is slow to import

        if self.checkpoint_dir is not None and self.resume:
            restored = ckpt.restore(
                self.checkpoint_dir,
                self.identity,
                self.abstract_state(),
                max_step=self.plan.config.num_iterations,
            )
            if restored is not None:
                state, t, history_data = restored
                history.restore(history_data)
                self.state = self.put(state)
                return t
        blocks = self.local_blocks(self.put(self.grouped_args))
        if self.program_key is None:
            init = _per_device(self._init, _init_once(self.plan))
        else:
            init = _stored_init(self.plan, self.program_key)
        self.state = self.global_array(on_each_device(init, [tuple(b) for b in blocks]))
        return 0

    def submit(self, t0: int, t1: int) -> None:
        """Dispatch steps ``t0 .. t1 - 1`` on every device; the previous state is donated.

        Returns at once (JAX dispatches asynchronously); ``collect`` reads the chunk's logs
        and a copy of ``diverged`` that the next chunk's donation leaves readable.
        """
        program = self.chunk_program(t1 - t0)
        starts = [jax.device_put(jnp.int32(t0), device) for device in self.devices]
        outs = on_each_device(
            program, list(zip(self.local_blocks(self.state), starts, strict=True))
        )
        self.state = self.global_array([o[0] for o in outs])
        logs = self.global_array([o[1] for o in outs])
        self._pending.append((logs, self.global_array([o[2] for o in outs])))

    def keep_for_checkpoint(self) -> None:
        # Under jax.distributed every process gathers (a collective) and process 0 writes:
        # the checkpoint directory must be shared.
        if self.checkpoints and self._kept is None:
            self._kept = to_host(self.state)

    def collect(self) -> tuple[StepLog, int]:
        logs, diverged = to_host(self._pending[0])
        self._pending.popleft()
        num_seeds = len(self.seeds)
        return _logs_to_seeds(logs, num_seeds), int(
            np.asarray(diverged).reshape(-1)[:num_seeds].sum()
        )

    def save(self, t: int, history: common.History) -> None:
        from jaxdqn.io import checkpoint as ckpt

        if self._kept is not None and jax.process_index() == 0:
            ckpt.save(self.checkpoint_dir, self._kept, t, history.state(), self.identity)
        self._kept = None

    def finish(self) -> dict[str, Any]:
        state = self.state
        final = {
            "params": state.params,
            "eval_returns": state.eval_returns,
            "diverged": state.diverged,
            "diverged_step": state.diverged_step,
        }
        return _ungrouped(to_host(final), len(self.seeds))

    def close(self) -> None:
        self._pending.clear()


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------


def evaluate(
    result: TrainResult,
    env: ResolvedEnv,
    plan: Plan,
    episodes: int,
    seed_offset: int,
    epsilon: float = 0.0,
) -> np.ndarray:
    """Greedy (or ε-greedy) returns ``[seeds, episodes]`` of every seed's final network."""
    if not plan.eval_steps:
        raise ValueError(f"{env.env_id}: evaluation needs an environment with max_steps_in_episode")
    memory.check_evaluation_memory(plan, len(result.seeds), episodes)
    run = _evaluation_program(plan, _ByValue(env.env_params), episodes, seed_offset, epsilon)
    return np.asarray(run(result.params, jnp.asarray(result.seeds, jnp.int32)))


class _ByValue:
    """A pytree of arrays, hashed and compared by its structure and its leaves' bytes."""

    def __init__(self, tree: Any):
        leaves, treedef = jax.tree.flatten(tree)
        arrays = [np.asarray(x) for x in leaves]
        self.tree = tree
        self.key = (treedef, tuple((a.dtype.str, a.shape, a.tobytes()) for a in arrays))

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ByValue) and self.key == other.key


@functools.lru_cache(maxsize=16)
def _evaluation_program(
    plan: Plan, env_params: _ByValue, episodes: int, seed_offset: int, epsilon: float
) -> Callable:
    """``(params, seeds) -> returns [S, episodes]``, kept per plan and environment parameters
    as the training programs are. The parameters stay constants of the program: passed as
    arguments, Acrobot's returns differed (its dynamics amplify the last bit)."""

    def run(params, seeds):
        def one(p, s):
            key = jax.random.fold_in(seed_key(plan, s, STREAM_EVAL), 2**30 + seed_offset)
            return greedy_returns(plan, p, env_params.tree, key, episodes, epsilon)

        return jax.vmap(one)(params, seeds)

    return jax.jit(run)
