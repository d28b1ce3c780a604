"""Every memory estimate of a run, the OS limits it is checked against, and the seed-group
size chosen from them: refused before anything is allocated."""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxdqn.config import SWEEPABLE_FIELDS
from jaxdqn.dqn.agent import Plan, init_state
from jaxdqn.dqn.update import Hyper


class StateBytes(NamedTuple):
    """Bytes of one seed's device state (``total``), of its replay buffer, and of its learner:
    the parameters, target parameters and optimizer state every update reads and writes."""

    total: int
    buffer: int
    learner: int


def seed_state_bytes(plan: Plan, env_params: Any, obs: Any = None) -> StateBytes:
    """One seed's ``StateBytes``, from shapes alone: a first observation is never allocated
    (an image env of 100,000² pixels is refused by the check, not by an out-of-memory error
    while estimating)."""
    # Shapes only, the hyperparameters too: made as arrays they are eager ops, which cost a
    # first call in a new process a tenth of a second.
    hyper = Hyper(**dict.fromkeys(SWEEPABLE_FIELDS, jax.ShapeDtypeStruct((), jnp.float32)))
    first_obs = jax.ShapeDtypeStruct((plan.config.num_envs, *plan.obs_shape), plan.obs_dtype)
    shapes = jax.eval_shape(
        lambda obs, hyper: init_state(plan, 0, hyper, obs, env_params, None, plan.num_evals),
        first_obs,
        hyper,
    )
    learner = (shapes.params, shapes.target_params, shapes.opt_state)
    return StateBytes(_nbytes(shapes), _nbytes(shapes.buffer), _nbytes(learner))


def _nbytes(tree: Any) -> int:
    return sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(tree))


def batch_bytes(plan: Plan) -> int:
    """Bytes one update of a seed touches: the sampled batch (observations and next
    observations) and the network's activations over it (online forward and backward,
    target forward), float32."""
    c = plan.config
    obs = math.prod(plan.obs_shape)
    store_dtype = plan.obs_store_dtype or plan.obs_dtype
    stored = 2 * obs * jnp.dtype(store_dtype).itemsize + 2 * 4 * obs
    units = sum(c.net_arch) + plan.num_actions
    if len(plan.obs_shape) == 3:
        height, width, channels = plan.obs_shape
        for out_channels in c.cnn_channels:
            height, width = -(-height // 2), -(-width // 2)
            units += height * width * (out_channels + 9 * channels)  # output and patches
            channels = out_channels
    return plan.batch_size * (stored + 4 * 4 * units)


def available_memory(device: jax.Device) -> tuple[int | None, str]:
    """Bytes this process can still allocate on ``device``, and what limits it."""
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        limit = stats.get("bytes_limit")
        if not limit:
            return None, ""
        return int(limit - stats.get("bytes_in_use", 0)), f"{device.platform} memory"
    limits = _available_ram() + _process_limits()
    return min(limits) if limits else (None, "")


def _available_ram() -> list[tuple[int, str]]:
    """Linux's estimate of the memory a process can take without swapping (``MemAvailable``:
    the free pages and the page cache it can drop), else the free pages alone."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return [(int(line.split()[1]) * 1024, "available RAM")]
    except (OSError, ValueError, IndexError):
        pass
    try:
        return [(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "free RAM")]
    except (ValueError, OSError):
        return []


def _process_limits() -> list[tuple[int, str]]:
    import resource

    out = []
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        out.append((max(0, soft - _resident_bytes()), "the address-space limit (ulimit -v)"))
    for path, used_path in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        (
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
            "/sys/fs/cgroup/memory/memory.usage_in_bytes",
        ),
    ):
        try:
            with open(path) as handle:
                limit_text = handle.read().strip()
            with open(used_path) as handle:
                used = int(handle.read().strip())
        except (OSError, ValueError):
            continue
        if limit_text.isdigit() and int(limit_text) < 2**60:
            out.append((max(0, int(limit_text) - used), "the cgroup memory limit"))
        break
    return out


def _resident_bytes() -> int:
    """The process's current virtual size (what RLIMIT_AS counts)."""
    try:
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


#: The CPU's largest seed group: 8 seeds vmapped together measured fastest per core for the
#: MLPs (``benchmarks/train_throughput.py``, its group-size section).
CPU_GROUP_SIZE = 8
#: On the CPU a group is halved while its seeds' learners (``StateBytes.learner``: what each
#: update reads and writes) take more than this. ``benchmarks/group_size.py``, 16 seeds on
#: 2 cores: MinAtar's 2.0 MiB learner ran fastest in groups of 4 (1.26× groups of 8),
#: ``presets.DOPAMINE_MINATAR_RAINBOW``'s 7.5 MiB in 2 (1.54× 8), ``REVISITING_RAINBOW``'s
#: 17.4 MiB alone (1.11× 8); the reach CNN's 0.65 MiB and the MLPs keep 8. The group
#: depends on the config alone, never on the number of seeds or devices, so a seed's
#: numbers do not either.
CPU_GROUP_LEARNER_BYTES = 16 * 2**20


def choose_group_size(
    platform: str,
    num_seeds: int,
    num_devices: int,
    per_seed_bytes: int,
    batch_bytes_per_seed: int,
    available: int | None,
    learner_bytes: int = 0,
) -> int:
    """``seed_group_size`` for a config that leaves it ``None``. On the CPU the largest power
    of two up to ``CPU_GROUP_SIZE`` whose learners fit in ``CPU_GROUP_LEARNER_BYTES``
    (``learner_bytes`` per seed). On a GPU or TPU all of a device's seeds in one group (one
    vmapped batch fills the device far better than groups run one after another), halved
    until the state of the device's seeds and one group's batches fit in ``available`` bytes
    (a quarter kept free)."""
    if platform == "cpu":
        group = CPU_GROUP_SIZE
        while group > 1 and group * learner_bytes > CPU_GROUP_LEARNER_BYTES:
            group //= 2
        return group
    per_device = -(-num_seeds // num_devices)
    group = per_device
    if available is None:
        return group
    state = per_seed_bytes * per_device
    while group > 1 and (state + batch_bytes_per_seed * group) * 1.25 > available:
        group = -(-group // 2)
    return group


def with_group_size(plan: Plan, num_seeds: int, state: StateBytes, devices: list) -> Plan:
    """``plan`` with ``seed_group_size`` chosen (``choose_group_size``) if its config leaves
    it ``None``; ``state``: one seed's ``seed_state_bytes``."""
    config = plan.config
    if config.seed_group_size is not None:
        return plan
    device = devices[0]
    available, _ = available_memory(device)
    group = choose_group_size(
        device.platform,
        num_seeds,
        len(devices),
        state.total,
        batch_bytes(plan),
        available,
        state.learner,
    )
    return dataclasses.replace(plan, config=config.replace(seed_group_size=group))


def padded_count(count: int, multiple: int) -> int:
    """How many rows ``pad_index(count, multiple)`` holds, without making it."""
    return -(-count // multiple) * multiple


def check_padding(num_seeds: int, group: int, bytes_per_seed: int, device: jax.Device) -> None:
    """Refuse a ``seed_group_size`` (a saved run's, say) whose padding cannot fit in memory,
    before the padded copies are made."""
    padded = padded_count(num_seeds, group)
    needed = 2 * padded * (bytes_per_seed + 8)  # the padded copies and their row index
    available, what = available_memory(device)
    if available is not None and needed > available // 2:
        raise MemoryError(
            f"seed_group_size={group:,} pads {num_seeds} seeds to {padded:,} copies, about "
            f"{needed / 2**30:.1f} GiB; {what} has {available / 2**30:.1f} GiB: lower "
            "seed_group_size"
        )


#: Host memory a checkpoint takes while it is written, in copies of the device state: the
#: host copy that the next chunk, already running, cannot overwrite, and orbax's own buffers
#: while it writes. Measured: the peak RSS of 8 MinAtar seeds (1.25 GiB of state, 2 devices)
#: rose by 2.07 times the state with a checkpoint after every chunk (orbax-checkpoint 0.12.13).
CHECKPOINT_COPIES = 2.1


def check_mesh_memory(
    plan: Plan,
    num_seeds: int,
    env_params: Any,
    devices: list[jax.Device],
    *,
    checkpoints: bool,
    state_bytes: StateBytes | None = None,
) -> None:
    """``check_memory`` for seeds spread over ``devices`` in whole groups (``run.device``).

    CPU devices share the host's memory; a GPU's or TPU's are their own. A device running
    more than one group copies the one it trains (``device.map_groups``)."""
    places = 1 if devices[0].platform == "cpu" else len(devices)
    multiple = plan.config.seed_group_size * len(devices)
    several = padded_count(num_seeds, multiple) > multiple
    copies = (1 if places > 1 else len(devices)) if several else 0
    check_memory(
        plan,
        num_seeds,
        env_params,
        devices[0],
        places,
        multiple,
        group_copies=copies,
        checkpoints=checkpoints,
        state_bytes=state_bytes,
    )


def check_memory(
    plan: Plan,
    num_seeds: int,
    env_params: Any,
    device: jax.Device,
    num_places: int = 1,
    multiple: int = 1,
    *,
    group_copies: int = 0,
    checkpoints: bool = False,
    state_bytes: StateBytes | None = None,
) -> None:
    """Refuse a run whose device state would not fit, naming the setting to lower; called
    before anything is allocated, padding included.

    ``multiple``: the seeds are padded to a multiple of it (whole seed groups on every
    device). ``num_places``: how many devices with their own memory share the seeds (CPU
    devices share the host's memory: 1). ``group_copies``: copies of one seed group that
    the programs hold at once beside the state in each place (a device running several
    groups copies the one it trains). ``checkpoints``: the run writes checkpoints, whose
    host copies (``CHECKPOINT_COPIES``) count against the host's memory. ``state_bytes``:
    ``seed_state_bytes`` when the caller has it (traced once per run)."""
    per_seed, buffer, _ = state_bytes or seed_state_bytes(plan, env_params)
    padded = padded_count(num_seeds, multiple)
    group = min(plan.config.seed_group_size, padded)
    needed = per_seed * padded / num_places + (batch_bytes(plan) + group_copies * per_seed) * group
    host = CHECKPOINT_COPIES * per_seed * padded if checkpoints else 0
    if device.platform == "cpu":
        needed, host = needed + host, 0
    available, what = available_memory(device)
    if host:
        host_available, host_what = available_memory(jax.devices("cpu")[0])
        if host_available is not None and host * 1.25 > host_available:
            raise MemoryError(
                f"this run's checkpoints need about {host / 2**30:.2f} GiB of host memory "
                f"({CHECKPOINT_COPIES:g} times {padded:,} seeds × {per_seed / 2**20:.1f} MiB while "
                f"one is written) but {host_available / 2**30:.2f} GiB is available ({host_what}): "
                "lower buffer_size or the number of seeds, or run without checkpoint_dir"
            )
    if available is None or needed * 1.25 <= available:
        return
    seeds = f"{num_seeds} seeds" + (
        f" padded to {padded:,} by seed_group_size={plan.config.seed_group_size:,}"
        if padded != num_seeds
        else ""
    )
    copies = (
        f", plus {CHECKPOINT_COPIES:g} times the state while a checkpoint is written"
        if checkpoints
        else ""
    )
    raise MemoryError(
        f"this run needs about {needed / 2**30:.2f} GiB per device ({seeds} × "
        f"{per_seed / 2**20:.1f} MiB, of which the replay buffer is {buffer / 2**20:.1f} MiB "
        f"per seed, plus batches of {plan.batch_size}{copies}) but "
        f"{available / 2**30:.2f} GiB is available ({what}): lower buffer_size, batch_size, "
        "seed_group_size, the number of seeds or num_envs"
        + (", or run without checkpoint_dir" if checkpoints else "")
    )


def check_evaluation_memory(plan: Plan, num_seeds: int, episodes: int) -> None:
    """Each seed's evaluation draws one key per step up to the time limit: refuse, naming the
    limit, a saved or given ``max_steps_in_episode`` whose keys cannot fit in memory."""
    key_bytes = 2 * 4  # a threefry key of two uint32; rbg's are larger still
    needed = 2 * num_seeds * plan.eval_steps * key_bytes + num_seeds * episodes * 64
    available, what = available_memory(jax.devices()[0])
    if available is not None and needed > available // 2:
        raise MemoryError(
            f"evaluating {num_seeds} seeds to max_steps_in_episode={plan.eval_steps:,} needs "
            f"about {needed / 2**30:.1f} GiB for its step keys; {what} has "
            f"{available / 2**30:.1f} GiB: evaluate with a smaller time limit (env=...)"
        )
