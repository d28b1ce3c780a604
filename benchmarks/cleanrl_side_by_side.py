"""CleanRL's own ``cleanrl/dqn_jax.py`` on CartPole-v1, one seed, timed beside jaxdqn's
``presets.CLEANRL`` (the same hyperparameters) over 16 and 64 seeds, on the same machine in
one run.

CleanRL's side is a user's checkout (``--cleanrl PATH``, from ``git clone
https://github.com/vwxyzjn/cleanrl``; this repository copies none of its files), run
unpatched as ``python cleanrl/dqn_jax.py --env-id CartPole-v1 --total-timesteps N --seed 1``
(its other arguments at their defaults: the preset's settings, no tracking, no video) in its
own virtual environment (``benchmarks/.cleanrl-venv``, made on first use from
``requirements-cleanrl.txt``: CleanRL's pins as far as today's registry allows; that file
says what changed and why). It runs with ``OMP_NUM_THREADS=1`` (as CleanRL's benchmark
scripts run it), the checkout on ``PYTHONPATH`` and a temporary working directory (it writes
``runs/`` there), and without the ``XLA_FLAGS`` that importing jaxdqn sets for this process:
its JAX runs with XLA's defaults (one CPU device, XLA's own intra-op threads). Its wall time
is the whole process (imports, compilation, the run). Its rate comes from the
``global_step=...`` lines it prints at every episode's end, stamped as they arrive: steps
between the first line past the step where jaxdqn's first chunk ends and the last line, over
the time between them, so both sides' rates leave out the compilation and the first
``learning_starts`` steps without updates.

jaxdqn's side is ``_common.timed_train``: env-steps/s summed over the seeds after the first
chunk, and the whole ``jaxdqn.train`` call's wall time (compilation included; this process's
imports, done before, are not). JAX's persistent compilation cache, which importing jaxdqn
turns on, is off here, so the first row (16 seeds by default) compiles as a first run does;
a later row may reuse what an earlier one compiled in this process.

The target: 16 jaxdqn seeds × N steps in less wall time than CleanRL's one seed × N. Beside
it, the FLOP bound (``flop_bound``): the least wall time any program doing jaxdqn's arithmetic
(XLA's FLOP count of the updates and acting forwards) could take at the machine's measured
float32 matmul peak, for each seed count, and the FLOP/s each would need to finish within
CleanRL's one seed's time.

    python benchmarks/cleanrl_side_by_side.py --cleanrl cleanrl          # the full run, 500k steps
    python benchmarks/cleanrl_side_by_side.py --cleanrl cleanrl --quick  # a smoke run
    python benchmarks/cleanrl_side_by_side.py                            # jaxdqn's side only
    python benchmarks/cleanrl_side_by_side.py --cleanrl cleanrl --json side_by_side.json
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax

import _common
import jaxdqn
from jaxdqn import presets
from jaxdqn.dqn.agent import make_plan
from jaxdqn.envs.resolve import resolve_jax

HERE = Path(__file__).resolve().parent
VENV = HERE / ".cleanrl-venv"
REQUIREMENTS = HERE / "requirements-cleanrl.txt"
REPO_URL = "https://github.com/vwxyzjn/cleanrl"
SCRIPT = Path("cleanrl") / "dqn_jax.py"
PRESET_COMMIT = "004f8a0"  # the dqn_jax.py that tests/test_presets.py pins CLEANRL to
TARGET_SEEDS = 16
EPISODE_LINE = re.compile(r"^global_step=(\d+), episodic_return=")
SPS_LINE = re.compile(r"^SPS: (\d+)$")

# Run in the venv: its versions, devices and threads, and how long dqn_jax.py's imports take.
PROBE_SCRIPT = """
import json, os, sys, time
from importlib import metadata
start = time.perf_counter()
import flax, gymnasium, jax, numpy, optax, tyro, torch
from torch.utils.tensorboard import SummaryWriter
import cleanrl_utils.buffers
import_s = time.perf_counter() - start
names = ["jax", "jaxlib", "flax", "optax", "chex", "numpy", "scipy", "ml-dtypes",
         "gymnasium", "tyro", "torch", "tensorboard", "tensorstore", "orbax"]
print(json.dumps({
    "python": sys.version.split()[0],
    "versions": {n: metadata.version(n) for n in names},
    "jax_devices": [str(d) for d in jax.devices()],
    "cpu_count": os.cpu_count(),
    "torch_threads": torch.get_num_threads(),
    "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    "xla_flags": os.environ.get("XLA_FLAGS"),
    "import_s": import_s,
}))
"""


# -- CleanRL's side, in its own virtual environment -----------------------------------------


def requirements_digest() -> str:
    return hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()


def ensure_venv(timeout_s: int) -> Path:
    """The venv's python, made (or brought up to ``requirements-cleanrl.txt``) when the
    requirements it was last installed from differ or its install never finished."""
    python = VENV / "bin" / "python"
    marker = VENV / "installed-requirements.sha256"
    if python.exists() and marker.exists() and marker.read_text() == requirements_digest():
        return python
    print(f"installing {VENV} from {REQUIREMENTS.name} ...", flush=True)
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "-r", str(REQUIREMENTS)],
        check=True,
        timeout=timeout_s,
    )
    marker.write_text(requirements_digest())
    return python


def child_env(checkout: Path) -> dict[str, str]:
    """This process's environment for CleanRL: one OpenMP thread, its checkout importable,
    unbuffered output (its lines are stamped as they arrive), no jaxdqn XLA_FLAGS."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "PYTHONPATH")}
    return {**env, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(checkout), "PYTHONUNBUFFERED": "1"}


def checkout_identity(checkout: Path) -> dict[str, Any]:
    """The checkout's commit, the commit that last changed dqn_jax.py, and whether
    dqn_jax.py or cleanrl_utils differ from it (None where git cannot tell)."""
    identity: dict[str, Any] = {"path": str(checkout), "commit": None, "script_commit": None}
    identity["modified"] = None
    git = ["git", "-C", str(checkout)]
    try:
        commit = subprocess.run(
            [*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        )
        if commit.returncode != 0:
            return identity
        last = subprocess.run(
            [*git, "log", "-1", "--format=%h", "--", str(SCRIPT)], capture_output=True, text=True
        )
        status = subprocess.run(
            [*git, "status", "--porcelain", "--", str(SCRIPT), "cleanrl_utils"],
            capture_output=True,
            text=True,
        )
    except OSError:  # no git on this machine
        return identity
    identity["commit"] = commit.stdout.strip()
    identity["script_commit"] = last.stdout.strip() or None
    identity["modified"] = bool(status.stdout.strip())
    return identity


def probe_venv(python: Path, checkout: Path) -> dict[str, Any]:
    proc = subprocess.run(
        [str(python), "-c", PROBE_SCRIPT],
        capture_output=True,
        text=True,
        env=child_env(checkout),
        timeout=300,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


@dataclass(frozen=True)
class CleanRLRun:
    """One process of ``dqn_jax.py``: its wall and CPU time, and the steps and seconds
    between two of its ``global_step`` lines."""

    command: str
    steps: int
    wall_s: float  # the whole process: imports, compilation, the run
    cpu_s: float  # user + system of the process and its threads
    timed_from_step: int
    timed_to_step: int
    timed_s: float
    own_sps: int | None  # the last "SPS:" it printed: steps over seconds since its start_time

    @property
    def steps_per_s(self) -> float:
        steps = self.timed_to_step - self.timed_from_step
        return steps / self.timed_s if self.timed_s > 0 else float("nan")

    @property
    def cores(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")

    def fields(self) -> dict[str, Any]:
        return {**asdict(self), "steps_per_s": self.steps_per_s, "cores": self.cores}


def children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_cleanrl(
    python: Path, checkout: Path, steps: int, timed_from: int, timeout_s: int
) -> CleanRLRun:
    """``dqn_jax.py`` for ``steps`` steps, seed 1, in a temporary working directory; its
    rate from the first episode line at or past ``timed_from`` to the last one."""
    args = ["--env-id", "CartPole-v1", "--total-timesteps", str(steps), "--seed", "1"]
    command = [str(python), str(checkout / SCRIPT), *args]
    marks: list[tuple[int, float]] = []  # (global_step, arrival time) of each episode line
    tail: collections.deque[str] = collections.deque(maxlen=40)
    own_sps = None
    cpu_before = children_cpu_s()
    with tempfile.TemporaryDirectory(prefix="cleanrl-run-") as cwd:
        start = time.perf_counter()
        proc = subprocess.Popen(
            command,
            cwd=cwd,
            env=child_env(checkout),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        watchdog = threading.Timer(timeout_s, proc.kill)  # also when it hangs silent
        watchdog.start()
        assert proc.stdout is not None
        for line in proc.stdout:
            now = time.perf_counter()
            if episode := EPISODE_LINE.match(line):
                marks.append((int(episode.group(1)), now))
            elif sps := SPS_LINE.match(line.strip()):
                own_sps = int(sps.group(1))
            else:
                tail.append(line.rstrip())
        returncode = proc.wait()
        wall = time.perf_counter() - start
        watchdog.cancel()
    if returncode != 0:
        raise RuntimeError(f"dqn_jax.py exited {returncode}:\n" + "\n".join(tail))
    timed = [m for m in marks if m[0] >= timed_from]
    if len(timed) < 2:
        raise RuntimeError(f"dqn_jax.py printed fewer than 2 episode ends past step {timed_from}")
    (step0, time0), (step1, time1) = timed[0], timed[-1]
    return CleanRLRun(
        command=" ".join(["OMP_NUM_THREADS=1", f"PYTHONPATH={checkout}", *command]),
        steps=steps,
        wall_s=wall,
        cpu_s=children_cpu_s() - cpu_before,
        timed_from_step=step0,
        timed_to_step=step1,
        timed_s=time1 - time0,
        own_sps=own_sps,
    )


def print_cleanrl(identity: dict[str, Any], probe: dict[str, Any], run: CleanRLRun) -> None:
    versions = ", ".join(f"{k} {v}" for k, v in probe["versions"].items())
    modified = {True: " (MODIFIED in the checkout)", False: "", None: " (not a git checkout)"}
    print(
        f"checkout {identity['path']}: commit {identity['commit']}, dqn_jax.py last changed "
        f"in {identity['script_commit']}{modified[identity['modified']]} (presets.CLEANRL "
        f"is pinned to {PRESET_COMMIT})"
    )
    print(f"venv {VENV}: python {probe['python']}, {versions}")
    print(
        f"its JAX devices: {', '.join(probe['jax_devices'])} ({probe['cpu_count']} CPUs; "
        f"XLA_FLAGS {probe['xla_flags']!r}: XLA's default intra-op threads); "
        f"OMP_NUM_THREADS={probe['omp_num_threads']}, torch threads {probe['torch_threads']}"
    )
    print(f"command: {run.command}")
    print(
        f"wall {run.wall_s:.1f} s for the whole process (its imports alone took "
        f"{probe['import_s']:.1f} s in the probe), CPU {run.cpu_s:.1f} s ({run.cores:.2f} cores)"
    )
    print(
        f"steps/s {run.steps_per_s:,.0f} (steps {run.timed_from_step:,}-{run.timed_to_step:,}"
        f" by its global_step lines' arrival times); its own last SPS: {run.own_sps}"
    )
    print(flush=True)


def cleanrl_side(args: argparse.Namespace, timed_from: int) -> dict[str, Any] | None:
    """CleanRL's run and what it ran with, or None (and why, printed) without a checkout or
    when its venv or its run fails."""
    print(f"## CleanRL {SCRIPT}, 1 seed, {args.steps:,} steps")
    if args.cleanrl is None:
        print(
            f"skipped: pass a checkout with --cleanrl PATH (git clone {REPO_URL}); "
            f"its dependencies go into {VENV.relative_to(HERE.parent)}/ from "
            f"{REQUIREMENTS.relative_to(HERE.parent)}\n"
        )
        return None
    checkout = Path(args.cleanrl).expanduser().resolve()
    if not (checkout / SCRIPT).is_file() or not (checkout / "cleanrl_utils").is_dir():
        print(f"skipped: {checkout} has no {SCRIPT} and cleanrl_utils/ (git clone {REPO_URL})\n")
        return None
    try:
        python = ensure_venv(args.cleanrl_timeout)
        probe = probe_venv(python, checkout)
        run = run_cleanrl(python, checkout, args.steps, timed_from, args.cleanrl_timeout)
    except (subprocess.SubprocessError, OSError, RuntimeError, ValueError) as error:
        print(f"CleanRL's side failed: {error}\n")
        return None
    identity = checkout_identity(checkout)
    print_cleanrl(identity, probe, run)
    return {"checkout": identity, "venv": probe, **run.fields()}


# -- jaxdqn's side --------------------------------------------------------------------------


def jaxdqn_side(args: argparse.Namespace, config: jaxdqn.DQNConfig) -> list[dict[str, Any]]:
    """One ``_common.timed_train`` row per ``--seeds`` entry, printed as it finishes."""
    print(
        f"## jaxdqn presets.CLEANRL on {args.env}, {config.total_timesteps:,} steps per seed, "
        f"seed_group_size {config.seed_group_size}, persistent compilation cache off"
    )
    print(
        f"{'seeds':>5} {'devices':>7} {'env-steps/s':>11} {'per CPU-s':>9} {'CPU %':>5} "
        f"{'first chunk s':>13} {'total s':>7}"
    )
    rows = []
    for round_, seeds in ((r, n) for r in range(args.rounds) for n in args.seeds):
        run = _common.timed_train(config, args.env, seeds)
        row = {"seeds": seeds, "round": round_, **run.row_fields(), "cpu_percent": run.cpu_percent}
        row["threads"] = [{"name": name, "cores": cores} for name, cores in run.threads]
        print(
            f"{seeds:>5} {run.devices:>7} {run.steps_per_s:>11,.0f} {run.steps_per_cpu_s:>9,.0f} "
            f"{run.cpu_percent:>5.0f} {run.first_chunk_s:>13.1f} {run.total_s:>7.1f}",
            flush=True,
        )
        busy = ", ".join(f"{name} {100 * cores:.0f}%" for name, cores in run.threads)
        print(f"{'':>5} threads busy after the first chunk (% of a core): {busy or 'n/a'}")
        rows.append(row)
        del run
    print(f"{_common.load_now()}\n")
    return rows


# -- side by side ---------------------------------------------------------------------------


def target_check(cleanrl: dict[str, Any] | None, rows: list[dict[str, Any]]) -> dict | None:
    """The issue's target: jaxdqn's 16 seeds in less wall time than CleanRL's one seed,
    compilation included on both sides (None where either side is missing)."""
    ours = next((r for r in rows if r["seeds"] == TARGET_SEEDS), None)
    if cleanrl is None or ours is None:
        return None
    without_imports = cleanrl["wall_s"] - cleanrl["venv"]["import_s"]
    return {
        "jaxdqn_seeds": TARGET_SEEDS,
        "jaxdqn_total_s": ours["total_s"],
        "cleanrl_wall_s": cleanrl["wall_s"],
        "met": ours["total_s"] < cleanrl["wall_s"],
        "cleanrl_wall_without_imports_s": without_imports,
        "met_without_cleanrl_imports": ours["total_s"] < without_imports,
    }


def flop_bound(
    config: jaxdqn.DQNConfig, env: str, seed_counts: list[int], cleanrl: dict[str, Any] | None
) -> dict[str, Any]:
    """The least wall time any program doing jaxdqn's arithmetic could take on this machine:
    XLA's FLOP count of a seed's run (``(T - learning_starts) / train_freq`` updates and ``T``
    acting forwards) over the measured float32 matmul peak (``_common.matmul_peak``, the
    fastest arithmetic this machine does), per seed count; and the FLOP/s that a seed count
    would need to finish within CleanRL's one seed's wall time."""
    plan = make_plan(config, *resolve_jax(env)[1:])
    update, act = _common.update_flops(plan), _common.act_flops(plan)
    steps = config.total_timesteps
    per_seed = (steps - config.learning_starts) / config.train_freq * update + steps * act
    peak = _common.matmul_peak()
    bound = {
        "update_flops": update,
        "act_flops": act,
        "flops_per_seed": per_seed,
        "matmul_peak_flops_per_s": peak,
        "least_s": {str(n): n * per_seed / peak for n in seed_counts},
    }
    print(
        f"## the FLOP bound: XLA counts {update / 1e6:.2f} MFLOP per update, "
        f"{act / 1e3:.1f} kFLOP per acting forward, {per_seed / 1e12:.3f} TFLOP per seed's run; "
        f"the measured float32 matmul peak is {peak / 1e9:.1f} GFLOP/s"
    )
    for n in seed_counts:
        line = f"{n:>5} seeds: at least {n * per_seed / peak:,.1f} s at the peak"
        if cleanrl is not None:
            needed = n * per_seed / cleanrl["wall_s"]
            bound.setdefault("needed_to_beat_cleanrl_flops_per_s", {})[str(n)] = needed
            line += (
                f"; within CleanRL's {cleanrl['wall_s']:.1f} s needs {needed / 1e9:.1f} GFLOP/s, "
                f"{needed / peak:.2f}× the peak"
            )
        print(line)
    print()
    return bound


def print_side_by_side(
    cleanrl: dict[str, Any] | None, rows: list[dict[str, Any]], target: dict | None, steps: int
) -> None:
    print("## side by side")
    if cleanrl is None:
        print("CleanRL's side was skipped: no ratios\n")
        return
    print("| side | seeds | env-steps/s (summed) | ÷ CleanRL | wall s (compilation included) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    print(
        f"| CleanRL dqn_jax.py | 1 | {cleanrl['steps_per_s']:,.0f} | 1.00 | {cleanrl['wall_s']:.1f} |"
    )
    for row in rows:
        ratio = row["steps_per_s"] / cleanrl["steps_per_s"]
        print(
            f"| jaxdqn | {row['seeds']} | {row['steps_per_s']:,.0f} | {ratio:.2f} | "
            f"{row['total_s']:.1f} |"
        )
    if target is None:
        print(f"target not checked: no {TARGET_SEEDS}-seed row (--seeds)\n")
        return
    verdict = "yes" if target["met"] else "NO"
    print(
        f"target, {TARGET_SEEDS} jaxdqn seeds × {steps:,} steps in less wall time than "
        f"CleanRL's 1 seed × {steps:,}: {verdict} ({target['jaxdqn_total_s']:.1f} s, the "
        f"train call, against {target['cleanrl_wall_s']:.1f} s, the whole process); with "
        f"CleanRL's imports taken off ({target['cleanrl_wall_without_imports_s']:.1f} s): "
        + ("yes" if target["met_without_cleanrl_imports"] else "NO")
    )
    print()


# -- main -----------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cleanrl", metavar="PATH", help=f"a checkout of {REPO_URL}")
    parser.add_argument(
        "--steps", type=int, help="steps per seed, both sides (default 500,000; --quick 20,000)"
    )
    parser.add_argument(
        "--seeds", type=int, nargs="+", help="jaxdqn's seed counts (default 16 64; --quick 2 4)"
    )
    parser.add_argument(
        "--env", default="CartPole-v1", help="jaxdqn's env id (gymnax:CartPole-v1: gymnax's)"
    )
    parser.add_argument("--group-size", type=int, default=8, help="jaxdqn's seed_group_size")
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="jaxdqn's rows this many times, the seed counts alternating (later rounds reuse "
        "the first one's programs: compare their rates, not their wall times)",
    )
    parser.add_argument("--cleanrl-timeout", type=int, default=3600, help="seconds, each step")
    _common.add_output_arguments(parser, quick="a smoke run: 20,000 steps, jaxdqn at 2 and 4 seeds")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.steps is None:
        args.steps = 20_000 if args.quick else 500_000
    if args.seeds is None:
        args.seeds = [2, 4] if args.quick else [TARGET_SEEDS, 64]
    # Both sides' rates start after the first chunk, which must leave a second one.
    shortest = 2 * presets.CLEANRL.learning_starts
    if args.steps < shortest:
        parser.error(f"--steps {args.steps:,}: at least {shortest:,} (2 × learning_starts)")
    if min(args.seeds) < 1:
        parser.error(f"--seeds {args.seeds}: each at least 1")
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        jaxdqn.make(args.env)
    except ValueError as error:  # before CleanRL's run, not after it
        print(f"--env {args.env}: {error}", file=sys.stderr)
        return 2
    # Compilation included: no program comes from an earlier run's cache on disk.
    jax.config.update("jax_enable_compilation_cache", False)
    info = _common.machine_info(extra_packages=("gymnax",))
    _common.print_header("CleanRL's dqn_jax.py, one seed, beside jaxdqn's presets.CLEANRL", info)
    config = presets.CLEANRL.replace(total_timesteps=args.steps, seed_group_size=args.group_size)
    # _common.timed_train's first chunk: both sides are timed from the step where it ends.
    timed_from = max(config.learning_starts, config.total_timesteps // 20)
    cleanrl = cleanrl_side(args, timed_from)
    rows = jaxdqn_side(args, config)
    target = target_check(cleanrl, rows)
    bound = flop_bound(config, args.env, args.seeds, cleanrl)
    print_side_by_side(cleanrl, rows, target, args.steps)
    _common.write_json(
        args.json,
        {
            "benchmark": "cleanrl_side_by_side",
            "command": _common.command_line(),
            "machine": info,
            "env": args.env,
            "steps_per_seed": args.steps,
            "timed_from_step": timed_from,
            "cleanrl": cleanrl,
            "jaxdqn": rows,
            "target": target,
            "flop_bound": bound,
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
