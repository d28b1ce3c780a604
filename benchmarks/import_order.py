"""What the order of imports costs a run, and how long a first ``train`` takes.

Each case runs in a fresh process, one after another, and times a Tank-v0 run (``--seeds``
seeds × ``--steps`` steps, SB3's defaults with ``train_freq=1``): the whole ``train`` call
(compilation included, the compilation cache warm after a first untimed process) and the
environment steps per second after the first chunk.

- ``jaxdqn``: ``import jaxdqn``, then train (the first run applies the process settings).
- ``gymnax, jaxdqn``: ``import gymnax`` first: its import starts JAX's backend, so jaxdqn can
  no longer ask for one CPU device per core; the run warns, naming the cost and the fix.
- ``jaxdqn, gymnax``: the same, the other way round: ``import jaxdqn`` sets nothing, so the
  order alone changes nothing.
- ``configure, gymnax``: ``jaxdqn.configure()`` before ``import gymnax``: the fix.

It also times the import a ``train`` needs (``import jaxdqn`` loads its names when first used,
so the import is timed until ``jaxdqn.train`` resolves, which loads jax, flax and optax), the
largest modules in it (``python -X importtime``, in a process of its own), a first small
``train`` after import with a warm cache, split into what JAX reports for it (tracing,
lowering to MLIR, and compiling, which with a warm cache is loading the executable), and a
second ``train`` of the same config on other seeds in the same process (which reuses the
first one's compiled programs). The first call runs in three arms, alternated over
``--rounds``, in a compilation cache of their own (a temporary folder, filled by a first
untimed process, so that each device's executable is a fresh compile the store keeps): with
the program store (``jaxdqn.run.programs``: the lowered programs and each device's executable
on disk, the default), with the store's lowered programs alone, and with the ``jit`` alone
(the store off in that process).

    python benchmarks/import_order.py
    python benchmarks/import_order.py --seeds 16 --steps 20000 --json order.json
    python benchmarks/import_order.py --first-only   # the import and the first call only
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from _common import machine_info, print_header, write_json

CASES = {
    "jaxdqn": "import jaxdqn",
    "gymnax, jaxdqn": "import gymnax\nimport jaxdqn",
    "jaxdqn, gymnax": "import jaxdqn\nimport gymnax",
    "configure, gymnax": "import jaxdqn\njaxdqn.configure()\nimport gymnax",
}

RUN = """
import json, time, warnings
{imports}
import jax
config = jaxdqn.DQNConfig(total_timesteps={steps}, train_freq=1, buffer_size={steps},
                          learning_starts=1000)
marks = []
warnings.simplefilter("ignore")
start = time.perf_counter()
jaxdqn.train(config, "Tank-v0", seeds={seeds}, progress=False, chunk_steps={chunk},
             callback=lambda step: marks.append((step, time.perf_counter())))
wall = time.perf_counter() - start
(s0, t0), (s1, t1) = marks[0], marks[-1]
print(json.dumps({{"wall_s": wall, "env_steps_per_s": {seeds} * (s1 - s0) / (t1 - t0),
                  "devices": len(jax.devices())}}))
"""

FIRST_CALL = """
import collections, json, time
t0 = time.perf_counter()
import jaxdqn
jaxdqn.train
t1 = time.perf_counter()
from jaxdqn.run import programs
if {no_store}:
    programs.store_dir = lambda: None
if {no_executables}:  # the stored programs only, lowered and compiled in every process
    programs._read_executable = lambda path, device: None
    programs._write_executable = lambda path, compiled, out_tree: None
from jax import monitoring
events = collections.defaultdict(float)
monitoring.register_event_duration_secs_listener(
    lambda name, secs, **kw: events.__setitem__(name, events[name] + secs))
config = jaxdqn.DQNConfig(total_timesteps=2000, learning_starts=500, net_arch=(32,))
jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
t2 = time.perf_counter()
first = dict(events)
jaxdqn.train(config, "Tank-v0", seeds=[5, 9], progress=False)
t3 = time.perf_counter()
parts = {{"tracing_s": "/jax/core/compile/jaxpr_trace_duration",
         "lowering_s": "/jax/core/compile/jaxpr_to_mlir_module_duration",
         "compiling_s": "/jax/core/compile/backend_compile_duration"}}
print(json.dumps({{"import_s": t1 - t0, "first_train_s": t2 - t1, "next_train_s": t3 - t2,
                  **{{k: first.get(v, 0.0) for k, v in parts.items()}}}}))
"""

#: The first call's arms: the program store with each device's executable, the store's
#: lowered programs alone (lowered and compiled, from the compilation cache, in every new
#: process), and the plain ``jit`` (traced, lowered and compiled in every new process).
ARMS = (
    ("program store", False, False),
    ("programs only", False, True),
    ("jit only", True, False),
)

#: The import a ``train`` needs, timed by ``-X importtime``; the packages reported from it.
IMPORTTIME = "import jaxdqn; jaxdqn.train"
PACKAGES_TIMED = ("numpy", "ml_dtypes", "jax", "chex", "optax", "flax", "gymnasium", "jaxdqn.run")


def package_imports() -> dict[str, float]:
    """Each of ``PACKAGES_TIMED``'s cumulative import time in seconds (``-X importtime``: what
    it imports that was not loaded before it is included, so ``jax`` holds ``ml_dtypes``)."""
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", IMPORTTIME],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    times = {}
    for line in out.stderr.splitlines():
        parts = line.removeprefix("import time:").split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            times.setdefault(parts[2].strip(), int(parts[1]) / 1e6)
    return {name: times[name] for name in PACKAGES_TIMED if name in times}


def run(code: str, env: dict | None = None) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=1800, env=env
    )
    if out.returncode:
        raise SystemExit(f"a case failed:\n{code}\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--first-only",
        action="store_true",
        help="only the import and the first call, not the import orders",
    )
    parser.add_argument("--rounds", type=int, default=3, help="first-call rounds, alternated")
    args = parser.parse_args()
    info = machine_info(("gymnax", "ml_dtypes"))
    print_header("import order and the first call", info)
    chunk = max(args.steps // 10, 1)
    rows = {}
    cache = tempfile.TemporaryDirectory(prefix="jaxdqn-first-call-")
    first_env = {**os.environ, "JAXDQN_CACHE_DIR": cache.name}
    for no_store in (False, True):  # fills the compilation cache and the program store
        run(FIRST_CALL.format(no_store=no_store, no_executables=False), first_env)
    for name, imports in ({} if args.first_only else CASES).items():
        code = RUN.format(imports=imports, steps=args.steps, seeds=args.seeds, chunk=chunk)
        run(code)  # warms the cache for this case's programs
        rows[name] = run(code)
        row = rows[name]
        print(
            f"{name:>20}: {row['devices']} device(s), {row['env_steps_per_s']:,.0f} env-steps/s, "
            f"train {row['wall_s']:.1f} s"
        )
    first = {}
    for round_ in range(args.rounds):
        for arm, no_store, no_executables in ARMS:
            row = first.setdefault(arm, [])
            code = FIRST_CALL.format(no_store=no_store, no_executables=no_executables)
            row.append(run(code, first_env))
            r = row[-1]
            print(
                f"{arm:>14}, round {round_ + 1}: import until jaxdqn.train {r['import_s']:.2f} s; "
                f"a first small train {r['first_train_s']:.2f} s (tracing {r['tracing_s']:.2f}, "
                f"lowering {r['lowering_s']:.2f}, compiling {r['compiling_s']:.2f}); the same "
                f"config on other seeds next {r['next_train_s']:.2f} s"
            )
    packages = package_imports()
    print("cumulative imports: " + ", ".join(f"{m} {t:.2f} s" for m, t in packages.items()))
    write_json(args.json, {"machine": info, "cases": rows, "first": first, "imports_s": packages})


if __name__ == "__main__":
    main()
