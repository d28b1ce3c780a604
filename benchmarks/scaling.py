"""Steps/s of one fixed many-seed run against the number of devices it is sharded over.

Each device count runs in a subprocess with ``--xla_force_host_platform_device_count``
(set before JAX starts) at the largest count asked for, and shards the same seeds over the
first N devices. Throughput is measured between the end of the first chunk (which includes
the compilation) and the end of the run; each count runs ``--repeats`` times, alternating
with the others so that load from other processes hits them alike, and the best is kept. On this 2-core CPU the target is 2 devices ≥ 1.8×
the steps/s of 1; more devices than cores cannot help. On a GPU machine pass ``--real`` to
use the real devices instead of forced host devices.

    python benchmarks/scaling.py                      # 256 seeds of Tank-v0, 1/2/4 devices
    python benchmarks/scaling.py --devices 1 2 --seeds 64 --steps 4000 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

WORKER = r"""
import json, sys, time
import jax
import jaxdqn
n, seeds, steps, env_id, group = map(str, sys.argv[1:6])
n, seeds, steps, group = int(n), int(seeds), int(steps), int(group)
config = jaxdqn.DQNConfig(total_timesteps=steps, learning_starts=500, seed_group_size=group,
                          buffer_size=steps)
marks = []
jaxdqn.train(config, env_id, seeds=seeds, devices=jax.devices()[:n], progress=False,
             chunk_steps=steps // 10, callback=lambda step: marks.append((step, time.perf_counter())))
(first_step, first_t), (last_step, last_t) = marks[0], marks[-1]
rate = (last_step - first_step) * seeds / (last_t - first_t)
print("RESULT" + json.dumps({"devices": n, "devices_available": len(jax.devices()),
      "platform": jax.devices()[0].platform, "env_steps_per_s": rate}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--seeds", type=int, default=256)
    parser.add_argument("--steps", type=int, default=10_000, help="environment steps per seed")
    parser.add_argument("--env", default="Tank-v0")
    parser.add_argument("--group", type=int, default=8, help="seed_group_size")
    parser.add_argument("--real", action="store_true", help="use the real devices (GPU machine)")
    parser.add_argument(
        "--repeats",
        type=int,
        default=2,
        help="runs per device count, alternating between counts; the best is reported",
    )
    parser.add_argument("--quick", action="store_true", help="a smoke run: 32 seeds, 2000 steps")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps = 32, 2000
    import platform

    print(f"# scaling: {args.seeds} seeds × {args.steps} steps of {args.env}, group {args.group}")
    print(f"# machine: {os.cpu_count()} CPUs, {platform.platform()}; command: {' '.join(sys.argv)}")
    env = dict(os.environ)
    env.pop("JAXDQN_CPU_DEVICES", None)
    if not args.real:
        flags = env.get("XLA_FLAGS", "")
        env["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={max(args.devices)}".strip()
        )
    rows = []
    for n in [n for _ in range(args.repeats) for n in args.devices]:
        start = time.perf_counter()
        proc = subprocess.run(
            [
                sys.executable,
                "-c",
                WORKER,
                str(n),
                str(args.seeds),
                str(args.steps),
                args.env,
                str(args.group),
            ],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0:
            sys.exit(f"devices={n} failed:\n{proc.stderr[-2000:]}")
        line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
        row = json.loads(line[len("RESULT") :]) | {"wall_s": time.perf_counter() - start}
        rows.append(row)
    runs = rows
    rows = [
        max((r for r in runs if r["devices"] == n), key=lambda r: r["env_steps_per_s"])
        for n in args.devices
    ]
    base = rows[0]["env_steps_per_s"]
    print(
        f"{'devices':>8} {'env-steps/s':>14} {'ratio to ' + str(rows[0]['devices']):>12} {'wall s':>8}"
    )
    for row in rows:
        print(
            f"{row['devices']:>8} {row['env_steps_per_s']:>14,.0f} {row['env_steps_per_s'] / base:>12.2f} {row['wall_s']:>8.1f}"
        )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"command": " ".join(sys.argv), "best": rows, "runs": runs}, handle, indent=2)


if __name__ == "__main__":
    main()
