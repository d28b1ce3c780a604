"""Where a training call's time goes, op by op: XLA:CPU's own per-thunk timings of one
``jaxdqn.train`` call, read from a ``jax.profiler`` trace with ``jax.profiler.ProfileData``
(no TensorBoard needed), each op named with the jax source it came from where XLA's
optimized HLO says (``op_name`` metadata, from a dump of the compiled programs).

The call is run twice in the process: the first compiles (and warms the buffer), the second
is traced. Ops are summed over every device thread; ``per call`` is the mean duration, and
``calls`` tells per-step ops (one per environment step) from per-update ops (one per
``train_freq`` steps after ``learning_starts``); ``fused ops``, a fusion's instructions, the
work of each element it writes.

    python benchmarks/op_profile.py --case rainbow --frames 6000
    python benchmarks/op_profile.py --case minatar --seeds 4 --top 30 --json ops.json

Times under load are longer and their shares less certain: the script prints the load
average, and a comparison should be of one run's shares, not of absolute times.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import tempfile
from pathlib import Path

import jax

import jaxdqn
from _common import add_output_arguments, load_now, machine_info, print_header, write_json
from jaxdqn import presets
from jaxdqn.experiments import minatar, rainbow_minatar

#: Ops the thunk executor records that are not an op's own work.
NOT_OPS = ("ThunkExecutor", "Threadpool", "SlinkyThreadPool")


def cases(frames: int) -> dict:
    """name -> (config at ``frames`` frames per seed, learning from frame 1,000, environment):
    the eight ``rainbow-minatar`` arms on Breakout, and ``presets.MINATAR``."""
    env = minatar.make_env("breakout", **rainbow_minatar.ENV_OVERRIDES)
    arms = rainbow_minatar.arm_configs("breakout", "full")
    found = {arm: (config, env) for arm, config in arms.items()}
    found["minatar"] = (presets.MINATAR, jaxdqn.make("gymnax:Breakout-MinAtar"))
    return {
        name: (config.replace(total_timesteps=frames, learning_starts=1_000), env)
        for name, (config, env) in found.items()
    }


def op_times(trace_dir: Path) -> tuple[collections.Counter, collections.Counter]:
    """Total nanoseconds and calls per HLO op over the device threads of the trace."""
    path = max(trace_dir.rglob("*.xplane.pb"), key=lambda p: p.stat().st_mtime)
    data = jax.profiler.ProfileData.from_file(str(path))
    total, calls = collections.Counter(), collections.Counter()
    for plane in data.planes:
        for line in plane.lines:
            if not line.name.startswith(("tf_XLAPjRtCpuClient", "tf_XLAEigen")):
                continue
            for event in line.events:
                if event.name.startswith(NOT_OPS) or event.name.startswith("end: "):
                    continue
                total[event.name] += event.duration_ns
                calls[event.name] += 1
    return total, calls


def source_names(dump: Path) -> dict[str, str]:
    """Each optimized op's ``op_name`` (the jax source path), from the dumped HLO."""
    names: dict[str, str] = {}
    pattern = re.compile(r"^\s*(?:ROOT )?%?([\w.\-]+) = .*?op_name=\"([^\"]+)\"")
    for path in dump.glob("*after_optimizations.txt"):
        for line in path.read_text().splitlines():
            match = pattern.match(line)
            if match and match.group(1) not in names:
                names[match.group(1)] = match.group(2)
    return names


def fused_sizes(dump: Path) -> dict[str, int]:
    """Each fusion's count of instructions in its fused computation (parameters and
    constants left out), from the dumped HLO: the work per output element of a loop fusion,
    which shows an input computed again for every element it is broadcast to."""
    computations: dict[str, int] = {}
    calls: dict[str, str] = {}
    header = re.compile(r"^%?([\w.\-]+) .*\{$")
    instruction = re.compile(r"^\s*(?:ROOT )?%?([\w.\-]+) = (?:\([^)]*\)|\S+) ([\w\-]+)\(")
    called = re.compile(r"calls=%?([\w.\-]+)")
    for path in dump.glob("*after_optimizations.txt"):
        current = None
        for line in path.read_text().splitlines():
            if current is None:
                match = header.match(line)
                if match:
                    current = match.group(1)
                    computations.setdefault(current, 0)
                continue
            if line.startswith("}"):
                current = None
                continue
            match = instruction.match(line)
            if not match:
                continue
            if match.group(2) not in ("parameter", "constant"):
                computations[current] += 1
            if match.group(2) == "fusion":
                target = called.search(line)
                if target:
                    calls.setdefault(match.group(1), target.group(1))
    return {op: computations[c] for op, c in calls.items() if c in computations}


def short(op_name: str) -> str:
    """The jax source path without the layers every op shares (jit, the chunk's loops)."""
    parts = [p for p in op_name.split("/") if not re.fullmatch(r"jit\(.*\)|while|body|"
             r"closed_call|vmap\(\)|call_exported|cond|branch_\d+_fun", p)]  # fmt: skip
    return "/".join(parts[-4:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", default="rainbow", help="rainbow-minatar's arms, or minatar")
    parser.add_argument("--frames", type=int, default=6_000, help="frames per seed")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--top", type=int, default=25, help="ops printed")
    add_output_arguments(parser, quick=None)
    args = parser.parse_args()
    # The programs' optimized HLO is dumped so that each op can be named (XLA reads XLA_FLAGS
    # when its backend starts, at the first computation below), and compiled here, not
    # loaded from the cache, so that the dump holds them.
    dump = Path(tempfile.mkdtemp(prefix="jaxdqn-op-profile-"))
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={dump} --xla_dump_hlo_as_text"
    )
    jax.config.update("jax_enable_compilation_cache", False)
    found = cases(args.frames)
    if args.case not in found:
        print(f"--case must be one of {', '.join(found)}, got {args.case!r}", file=sys.stderr)
        return 2
    if args.frames <= 1_000 or args.seeds < 1:
        print("--frames must exceed the 1,000 warm-up frames, --seeds be >= 1", file=sys.stderr)
        return 2
    config, env = found[args.case]
    print_header(f"op profile: {args.case}, {args.seeds} seed(s) x {args.frames:,} frames",
                 machine_info(("gymnax",)))  # fmt: skip
    jaxdqn.train(config, env, args.seeds, progress=False)  # compiles
    trace = Path(tempfile.mkdtemp(prefix="jaxdqn-trace-"))
    print(f"load average before the traced call: {load_now()}")
    jax.profiler.start_trace(str(trace))
    result = jaxdqn.train(config, env, args.seeds, progress=False)
    jax.profiler.stop_trace()
    total, calls = op_times(trace)
    names = source_names(dump)
    all_ns = sum(total.values())
    updates = max(0, (args.frames - config.learning_starts) // config.train_freq)
    print(f"\ntraced call: {result.wall_time:.2f} s; ops {all_ns / 1e9:.2f} s summed over "
          f"threads; {args.frames:,} steps, {updates:,} updates per seed\n")  # fmt: skip
    sizes = fused_sizes(dump)
    print("| op | share | total ms | calls | per call, us | fused ops | source |")
    print("|---|---:|---:|---:|---:|---:|---|")
    rows = []
    for op, ns in total.most_common(args.top):
        row = {"op": op, "share": ns / all_ns, "total_ms": ns / 1e6, "calls": calls[op],
               "per_call_us": ns / calls[op] / 1e3, "fused_ops": sizes.get(op),
               "source": short(names.get(op, ""))}  # fmt: skip
        rows.append(row)
        fused = "" if row["fused_ops"] is None else f"{row['fused_ops']:,}"
        print(f"| {op} | {row['share']:.1%} | {row['total_ms']:.1f} | {row['calls']:,} | "
              f"{row['per_call_us']:.1f} | {fused} | {row['source']} |")  # fmt: skip
    write_json(args.json, {"case": args.case, "frames": args.frames, "seeds": args.seeds,
                           "wall_s": result.wall_time, "ops_s": all_ns / 1e9, "top": rows,
                           "machine": machine_info(("gymnax",))})  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
