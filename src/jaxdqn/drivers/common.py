"""What both drivers share: seed padding, hyperparameter rows, history, progress, the result."""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxdqn.agents.dqn import Hyper
from jaxdqn.config import DQNConfig
from jaxdqn.learner import Plan, StepLog, init_state
from jaxdqn.results import TrainResult

LOG_KINDS = ("loss", "q_mean", "epsilon")


def pad_index(count: int, multiple: int) -> np.ndarray:
    """Row indices ``[padded]``: ``0 .. count-1``, then the last row repeated up to a
    multiple of ``multiple`` (whole seed groups; the padding is dropped at the end)."""
    padded = -(-count // multiple) * multiple
    return np.minimum(np.arange(padded), count - 1)


def say_padding(num_seeds: int, num_padded: int, where: str) -> None:
    if num_padded != num_seeds and jax.process_index() == 0:
        print(
            f"jaxdqn: {num_seeds} seeds padded to {num_padded} ({where}); the padding is dropped",
            file=sys.stderr,
        )


def hyper_rows(
    config: DQNConfig, num_seeds: int, overrides: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """Each sweepable hyperparameter as one float32 value per seed row ``[S]``."""
    rows = {
        name: np.full(num_seeds, getattr(config, name), np.float32)
        for name in Hyper.__dataclass_fields__
    }
    rows.update({k: np.asarray(v, np.float32) for k, v in (overrides or {}).items()})
    return rows


def log_every(config: DQNConfig, log_interval: int | None) -> int:
    """Iterations per bin of the logged loss / Q / ε curves (about 500 bins by default)."""
    if log_interval:
        return max(1, log_interval // config.num_envs)
    return max(1, config.num_iterations // 500)


def log_steps(history: History, config: DQNConfig) -> np.ndarray:
    """The environment step at the end of each log bin ``[B]``."""
    return (np.arange(history.sums["loss"].shape[1]) + 1) * history.log_interval * config.num_envs


# --------------------------------------------------------------------------------------------
# Progress and history
# --------------------------------------------------------------------------------------------


class Progress:
    """A progress line on stderr: steps, env-steps/s over all seeds, recent return, ETA.

    The first line says the run is compiling; rate and ETA are those of the latest chunk, so
    that neither the compilation nor a pause of the process (a suspended job, say) counts
    in them beyond the chunk it fell in."""

    def __init__(self, total_steps: int, num_seeds: int, enabled: bool, start_step: int = 0):
        self.total = total_steps
        self.num_seeds = num_seeds
        self.enabled = enabled
        self.last: tuple[float, int] | None = None  # when the latest chunk ended, and its step
        self.start_step = start_step

    def compiling(self) -> None:
        self._print(f"step {self.start_step:,}/{self.total:,} | compiling ...")

    def update(self, step: int, recent_return: float, num_diverged: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed, done = (now - self.last[0], step - self.last[1]) if self.last else (0.0, 0)
        self.last = (now, step)
        rate = done / elapsed if elapsed > 0 and done > 0 else float("nan")
        eta = (self.total - step) / rate if rate > 0 else float("nan")
        eta_text = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--"
        rate_text = f"{rate * self.num_seeds:,.0f}" if math.isfinite(rate) else "--"
        line = (
            f"step {step:,}/{self.total:,} ({100 * step / self.total:5.1f}%) | "
            f"{rate_text} env-steps/s over {self.num_seeds} seeds | "
            f"mean recent return {recent_return:.2f} | ETA {eta_text}"
        )
        if num_diverged:
            line += f" | diverged: {num_diverged}"
        self._print(line)

    def _print(self, line: str) -> None:
        if not self.enabled:
            return
        if sys.stderr.isatty():
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and sys.stderr.isatty():
            print(file=sys.stderr, flush=True)
        self.enabled = False


class History:
    """Per-seed episode records and binned learner metrics, accumulated chunk by chunk."""

    def __init__(self, num_seeds: int, iterations: int, log_interval: int, num_envs: int):
        self.num_envs = num_envs
        self.log_interval = log_interval
        bins = -(-iterations // log_interval)
        self.sums = {k: np.zeros((num_seeds, bins)) for k in LOG_KINDS}
        self.counts = {k: np.zeros((num_seeds, bins)) for k in LOG_KINDS}
        self.returns: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.lengths: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]
        self.end_steps: list[list[np.ndarray]] = [[] for _ in range(num_seeds)]

    def add(self, logs: StepLog, t0: int) -> None:
        """``logs`` leaves ``[S, L, ...]`` for iterations ``t0 .. t0 + L - 1``."""
        length = logs.done.shape[1]
        bins = (t0 + np.arange(length)) // self.log_interval
        for name in LOG_KINDS:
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
            if np.shape(data[f"sum_{name}"]) != self.sums[name].shape:
                raise ValueError(f"checkpoint history: sum_{name} has another shape")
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


def make_result(
    *,
    env_id: str,
    plan: Plan,
    seeds: np.ndarray,
    history: History,
    final: dict[str, Any],
    eval_returns: np.ndarray,
    hyperparams: dict[str, np.ndarray],
    wall_time: float,
) -> TrainResult:
    """A ``TrainResult`` from a run's history and the final per-seed arrays ``final``
    (``params``, ``diverged``, ``diverged_step``)."""
    num_envs = plan.config.num_envs
    return TrainResult(
        env_id=env_id,
        config=plan.config,
        seeds=seeds,
        episode_returns=history.padded("returns", np.float32),
        episode_lengths=history.padded("lengths", np.int64),
        episode_end_steps=history.padded("end_steps", np.int64),
        log_steps=(np.arange(history.sums["loss"].shape[1]) + 1) * history.log_interval * num_envs,
        loss=history.means("loss"),
        q_mean=history.means("q_mean"),
        epsilon=history.means("epsilon"),
        eval_steps=(np.arange(plan.num_evals) + 1) * plan.eval_every * num_envs,
        eval_episode_returns=np.asarray(eval_returns),
        diverged=np.asarray(final["diverged"]),
        diverged_step=np.asarray(final["diverged_step"]),
        params=final["params"],
        hyperparams={k: np.asarray(v) for k, v in hyperparams.items()},
        wall_time=wall_time,
    )


# --------------------------------------------------------------------------------------------
# Memory
# --------------------------------------------------------------------------------------------


def seed_state_bytes(plan: Plan, env_params: Any, obs: Any = None) -> tuple[int, int]:
    """Bytes of one seed's device state and of its replay buffer, from shapes alone."""
    hyper = Hyper.from_config(plan.config)
    first_obs = jnp.zeros((plan.config.num_envs, *plan.obs_shape), plan.obs_dtype)
    shapes = jax.eval_shape(
        lambda: init_state(plan, jnp.int32(0), hyper, first_obs, env_params, None, plan.num_evals)
    )
    total = sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes))
    buffer = sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes.buffer))
    return total, buffer


def batch_bytes(plan: Plan) -> int:
    """Bytes one update of a seed touches: the sampled batch (observations and next
    observations) and the network's activations over it (online forward and backward,
    target forward), float32."""
    c = plan.config
    obs = math.prod(plan.obs_shape)
    stored = 2 * obs * jnp.dtype(plan.obs_dtype).itemsize + 2 * 4 * obs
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
            limit_text = open(path).read().strip()
            used = int(open(used_path).read().strip())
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


#: The CPU's seed group: 8 seeds vmapped together measured fastest per core
#: (``benchmarks/train_throughput.py``, its group-size section), and a fixed group keeps each
#: seed's numbers independent of how many seeds and devices a run has.
CPU_GROUP_SIZE = 8


def choose_group_size(
    platform: str,
    num_seeds: int,
    num_devices: int,
    per_seed_bytes: int,
    batch_bytes_per_seed: int,
    available: int | None,
) -> int:
    """``seed_group_size`` for a config that leaves it ``None``: ``CPU_GROUP_SIZE`` on the CPU;
    on a GPU or TPU, all of a device's seeds in one group (one vmapped batch fills the device
    far better than groups run one after another), halved until the state of the device's
    seeds and one group's batches fit in ``available`` bytes (a quarter kept free)."""
    if platform == "cpu":
        return CPU_GROUP_SIZE
    per_device = -(-num_seeds // num_devices)
    group = per_device
    if available is None:
        return group
    state = per_seed_bytes * per_device
    while group > 1 and (state + batch_bytes_per_seed * group) * 1.25 > available:
        group = -(-group // 2)
    return group


def with_group_size(
    config: DQNConfig, num_seeds: int, plan: Plan, env_params: Any, devices: list
) -> DQNConfig:
    """``config`` with ``seed_group_size`` chosen (``choose_group_size``) if it is ``None``."""
    if config.seed_group_size is not None:
        return config
    device = devices[0]
    available, _ = available_memory(device)
    group = choose_group_size(
        device.platform,
        num_seeds,
        len(devices),
        seed_state_bytes(plan, env_params)[0],
        batch_bytes(plan),
        available,
    )
    return config.replace(seed_group_size=group)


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
) -> None:
    """Refuse a run whose device state would not fit, naming the setting to lower; called
    before anything is allocated, padding included.

    ``multiple``: the seeds are padded to a multiple of it (whole seed groups on every
    device). ``num_places``: how many devices with their own memory share the seeds (CPU
    devices share the host's memory: 1). ``group_copies``: copies of one seed group that
    the programs hold at once beside the state in each place (a device running several
    groups copies the one it trains). ``checkpoints``: the run writes checkpoints, whose
    host copies (``CHECKPOINT_COPIES``) count against the host's memory."""
    per_seed, buffer = seed_state_bytes(plan, env_params)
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
