"""What every jaxdqn benchmark prints first, its shared arguments, how it writes its
``--json``, and timed training runs.

Imported by the scripts beside it (``python benchmarks/<name>.py`` puts this folder on the
path). Importing it applies jaxdqn's process settings (``jaxdqn.configure()``) before
anything starts JAX, so every benchmark runs with one CPU device per core.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import shlex
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata
from pathlib import Path
from typing import Any

import jaxdqn

jaxdqn.configure()  # before anything below starts JAX

# ruff: noqa: E402
import jax
import jax.numpy as jnp

from jaxdqn import prng
from jaxdqn.dqn.agent import gradient_update
from jaxdqn.dqn.buffer import Batch
from jaxdqn.dqn.update import make_optimizer

PACKAGES = ("jax", "jaxlib", "jaxdqn", "flax", "optax", "numpy")


def version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_info(extra_packages: tuple[str, ...] = ()) -> dict[str, Any]:
    """CPU count, platform, JAX devices and package versions of this run."""
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu_count": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "python": sys.version.split()[0],
        "jax_backend": jax.default_backend(),
        "jax_devices": [str(d) for d in jax.devices()],
        "jaxdqn_devices": jaxdqn.device_status()["reason"],
        "threefry_on_cpu": prng.status()["reason"],
        # Other processes share the cores: the load average says how much.
        "load_average_at_start": load,
        "versions": {p: version(p) for p in (*PACKAGES, *extra_packages)},
    }


def command_line() -> str:
    return " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv])


def print_header(title: str, info: dict[str, Any]) -> None:
    print(f"# {title}")
    print(f"command: {command_line()}")
    print(
        f"machine: {info['cpu_count']} CPUs ({info['affinity_cpus']} usable), "
        f"{info['platform']}, {info['processor']}, python {info['python']}"
    )
    print(f"jax backend {info['jax_backend']}, devices: {', '.join(info['jax_devices'])}")
    print(f"jaxdqn devices: {info['jaxdqn_devices']}")
    print(f"threefry on the CPU: {info['threefry_on_cpu']}")
    if info["load_average_at_start"] is not None:
        load = ", ".join(f"{x:.2f}" for x in info["load_average_at_start"])
        print(f"load average at start (1, 5, 15 min): {load}")
    print("versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    print(flush=True)


def load_now() -> str:
    """The load average now, to read beside the timings (other processes share the cores)."""
    try:
        return "load average now: " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "load average: n/a"


def cpu_seconds() -> float:
    """CPU time of this process (all threads): the cost of a call, net of time spent waiting
    for a core that another process held."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def thread_cpu_seconds() -> dict[int, tuple[str, float]]:
    """Each thread of this process, by id: its name and CPU seconds so far (Linux's
    ``/proc/self/task``; empty elsewhere)."""
    tick = os.sysconf("SC_CLK_TCK")
    threads = {}
    try:
        ids = os.listdir("/proc/self/task")
    except OSError:
        return threads
    for tid in ids:
        try:
            text = Path(f"/proc/self/task/{tid}/stat").read_text()
        except OSError:
            continue  # the thread has ended
        name = text[text.index("(") + 1 : text.rindex(")")]
        fields = text[text.rindex(")") + 2 :].split()  # from the state, stat's third field
        threads[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / tick)
    return threads


def busy_threads(
    before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]], seconds: float
) -> tuple[tuple[str, float], ...]:
    """The threads that used at least 5% of a core between two ``thread_cpu_seconds``, as
    (name, cores), busiest first."""
    busy = []
    for tid, (name, cpu) in after.items():
        cores = (cpu - before.get(tid, (name, 0.0))[1]) / seconds if seconds > 0 else 0.0
        if cores >= 0.05:
            busy.append((name, cores))
    return tuple(sorted(busy, key=lambda item: -item[1]))


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def add_output_arguments(parser: argparse.ArgumentParser, quick: str | None) -> None:
    """``--quick`` (a smoke run; ``quick`` says what it shrinks; None: no such option) and
    ``--json PATH``, the arguments most benchmarks share."""
    if quick is not None:
        parser.add_argument("--quick", action="store_true", help=quick)
    parser.add_argument("--json", metavar="PATH", help="write the numbers to this file")


def write_json(path: str | None, data: dict[str, Any]) -> None:
    if not path:
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n")
    print(f"wrote {path}")


@dataclasses.dataclass(frozen=True)
class TimedTrain:
    """One ``jaxdqn.train`` call, timed after its first chunk, which holds the compilation and
    the ``learning_starts`` warm-up without updates."""

    result: Any
    devices: int  # devices the run used (never more than seed groups)
    total_s: float  # the whole call, compilation included
    first_chunk_s: float
    timed_steps: int  # environment steps after the first chunk, summed over the seeds
    timed_s: float
    timed_cpu_s: float
    #: (thread name, cores) of the threads busy in the timed part (``busy_threads``).
    threads: tuple[tuple[str, float], ...] = ()

    @property
    def steps_per_s(self) -> float:
        return self.timed_steps / self.timed_s if self.timed_s > 0 else float("nan")

    @property
    def steps_per_cpu_s(self) -> float:
        return self.timed_steps / self.timed_cpu_s if self.timed_cpu_s > 0 else float("nan")

    @property
    def cpu_percent(self) -> float:
        return 100 * self.timed_cpu_s / self.timed_s if self.timed_s > 0 else float("nan")

    def row_fields(self) -> dict[str, Any]:
        """What a benchmark's row reports of the run: devices, the timed part's steps and
        seconds, its rates, the first chunk's and the whole call's seconds."""
        return {
            "devices": self.devices,
            "timed_steps": self.timed_steps,
            "timed_s": self.timed_s,
            "steps_per_s": self.steps_per_s,
            "steps_per_cpu_s": self.steps_per_cpu_s,
            "first_chunk_s": self.first_chunk_s,
            "total_s": self.total_s,
        }


def timed_train(config: Any, env: Any, seeds: int) -> TimedTrain:
    """``jaxdqn.train(config, env, seeds)`` in chunks of a twentieth of the run (at least
    ``learning_starts``), with the wall and CPU time at the end of every chunk."""
    chunk = max(config.learning_starts, config.total_timesteps // 20)
    marks: list[tuple[int, float, float, dict]] = []

    def mark(step: int) -> None:
        marks.append((step, time.perf_counter(), cpu_seconds(), thread_cpu_seconds()))

    start = time.perf_counter()
    result = jaxdqn.train(
        config, env, seeds=seeds, progress=False, chunk_steps=chunk, callback=mark
    )
    total = time.perf_counter() - start
    (step0, time0, cpu0, threads0), (step1, time1, cpu1, threads1) = marks[0], marks[-1]
    num_groups = -(-seeds // result.config.seed_group_size)  # as the run chose it
    return TimedTrain(
        result=result,
        devices=min(len(jax.devices()), num_groups),
        total_s=total,
        first_chunk_s=time0 - start,
        timed_steps=(step1 - step0) * seeds,
        timed_s=time1 - time0,
        timed_cpu_s=cpu1 - cpu0,
        threads=busy_threads(threads0, threads1, time1 - time0),
    )


# -- FLOPs: XLA's count of a program, and the machine's matmul peak ---------------------------

MATMUL_N = 2048  # the peak's matmul: [n, n] @ [n, n] float32


def xla_flops(fn: Callable, *args: Any) -> float:
    analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
    if isinstance(analysis, list | tuple):  # older jax: one dict per computation
        analysis = analysis[0]
    return float(analysis.get("flops", float("nan")))


def _zero_seed(plan: Any) -> tuple[Any, Any, Batch]:
    """One seed's network, optimizer state and a batch of zeros (FLOPs do not depend on the
    values)."""
    params = plan.network.init(jax.random.key(0), jnp.zeros((1, *plan.obs_shape), plan.obs_dtype))
    n = plan.batch_size
    batch = Batch(
        obs=jnp.zeros((n, *plan.obs_shape), plan.obs_dtype),
        action=jnp.zeros(n, jnp.int32),
        returns=jnp.zeros(n),
        discount=jnp.full(n, plan.config.gamma),
        next_obs=jnp.zeros((n, *plan.obs_shape), plan.obs_dtype),
    )
    return params, make_optimizer(plan.config).init(params), batch


def update_flops(plan: Any) -> float:
    """XLA's FLOP count of one seed's ``gradient_update`` on a batch: the online forward and
    backward, the target's forward, the optimizer."""
    params, opt, batch = _zero_seed(plan)
    return xla_flops(
        lambda p, t, o, b: gradient_update(plan, p, t, o, b), params, params, opt, batch
    )


def act_flops(plan: Any) -> float:
    """XLA's FLOP count of one seed's acting forward on one observation."""
    params, _, batch = _zero_seed(plan)
    return xla_flops(plan.network.apply, params, batch.obs[:1])


def matmul_peak(n: int = MATMUL_N, repeats: int = 4) -> float:
    """float32 FLOP/s of an ``n × n`` matmul, one per JAX device, all devices at once: the
    best of three rounds of ``repeats`` calls per device."""
    devices = jax.devices()
    matmul = jax.jit(lambda a, b: a @ b)
    pairs = [
        jax.device_put((jnp.ones((n, n), jnp.float32), jnp.full((n, n), 0.5, jnp.float32)), d)
        for d in devices
    ]

    def drive(i: int, count: int) -> None:
        for _ in range(count):
            jax.block_until_ready(matmul(*pairs[i]))

    best = 0.0
    with ThreadPoolExecutor(len(devices)) as pool:
        list(pool.map(lambda i: drive(i, 1), range(len(devices))))  # compile
        for _ in range(3):
            start = time.perf_counter()
            list(pool.map(lambda i: drive(i, repeats), range(len(devices))))
            elapsed = time.perf_counter() - start
            best = max(best, len(devices) * repeats * 2 * n**3 / elapsed)
    return best
