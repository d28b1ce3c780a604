"""First-call time of a CLI run with a cold and a warm compilation cache.

The same small ``jaxdqn train`` runs in fresh processes: first with an empty cache folder
(``JAXDQN_CACHE_DIR``), then again with the cache it left, then with the cache off. Each row is
the wall time of the whole process and the time until its first progress line with a rate
(training has started: the first chunk is compiled and ran).

    python benchmarks/compile_cache.py              # Tank-v0, 16 seeds, 20k steps
    python benchmarks/compile_cache.py --repeats 3  # alternate cold and warm three times
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common


def run_once(cache: str, out: Path, args) -> tuple[float, float]:
    """(seconds to the first progress line, seconds for the whole process)."""
    command = [sys.executable, "-m", "jaxdqn.cli", "train", "--env", args.env]
    command += ["--seeds", str(args.seeds), "--total-timesteps", str(args.steps)]
    command += ["--eval-episodes-final", "2", "--out", str(out)]
    env = {**os.environ, "JAXDQN_CACHE_DIR": cache}
    start = time.perf_counter()
    process = subprocess.Popen(
        command, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    first = float("nan")
    for line in process.stderr:
        if "env-steps/s" in line and first != first:  # after the first chunk, not "compiling"
            first = time.perf_counter() - start
    if process.wait() != 0:
        raise SystemExit(f"the run failed: {' '.join(command)}")
    return first, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="Tank-v0")
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    info = _common.machine_info()
    _common.print_header("Compilation cache: a CLI run's first-call time, cold and warm", info)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for repeat in range(args.repeats):
            cache = scratch / f"cache{repeat}"
            for label, setting in (
                ("cold cache", cache),
                ("warm cache", cache),
                ("cache off", "0"),
            ):
                out = scratch / f"run-{repeat}-{label.replace(' ', '-')}"
                first, total = run_once(str(setting), out, args)
                rows.append(
                    {"repeat": repeat, "case": label, "first_progress_s": first, "total_s": total}
                )
                print(
                    f"{label:11}  first progress line {first:6.2f} s   whole process {total:6.2f} s"
                )
    cold = [r["first_progress_s"] for r in rows if r["case"] == "cold cache"]
    warm = [r["first_progress_s"] for r in rows if r["case"] == "warm cache"]
    print(f"warm / cold time to the first progress line: {min(warm) / min(cold):.2f}")
    if args.json:
        _common.write_json(args.json, {"benchmark": "compile_cache", "machine": info, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
