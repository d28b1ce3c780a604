"""Stable-Baselines3's own DQN on Tank-v0, one seed, timed beside jaxdqn's 64 seeds with the
same hyperparameters (SB3's defaults, ``DQNConfig()``), compilation included, in one run.

Each side runs in a process of its own, started fresh, so nothing one side compiled or
imported is the other's. SB3's side: ``DQN("MlpPolicy", gymnasium.make("jaxdqn/Tank-v0"))``
with its defaults and one PyTorch thread, ``model.learn(N)`` timed (the model's construction
included; the imports not). Tank exists only as jaxdqn's JAX environment, so SB3 steps it
through jaxdqn's Gymnasium adapter (a jitted step and a transfer per step); that adapter's
share of SB3's time is measured alone in the same process (N random-action steps) and
printed beside it, so SB3's learner alone can be read off too. jaxdqn's side:
``jaxdqn.train(DQNConfig(total_timesteps=N), "Tank-v0", seeds=64)`` with JAX's persistent
compilation cache (and the program store in it) off, so it traces and compiles as a first
run does; its wall time is the whole call.

The ratio is env-steps/s summed over jaxdqn's seeds over SB3's one seed's, each from its
whole wall time: the speed-up of a 64-seed sweep run through jaxdqn instead of SB3 one seed
after another. ``--rounds`` alternates the two sides.

    python benchmarks/sb3_side_by_side.py                      # 64 seeds × 20,000 steps
    python benchmarks/sb3_side_by_side.py --rounds 3 --json sb3_side_by_side.json
    python benchmarks/sb3_side_by_side.py --quick              # a smoke run
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import _common

HERE = Path(__file__).resolve().parent
ENV_ID = "Tank-v0"
COMPILE_EVENTS = {
    "tracing": "/jax/core/compile/jaxpr_trace_duration",
    "lowering": "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "compiling": "/jax/core/compile/backend_compile_duration",
}


def sb3_side(steps: int) -> dict[str, Any]:
    """SB3's DQN with its defaults, one seed, one PyTorch thread (run in a child process)."""
    import gymnasium
    import numpy as np
    import stable_baselines3
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import Logger

    import jaxdqn

    jaxdqn.register_gymnasium_envs()  # gymnasium.make("jaxdqn/Tank-v0")
    torch.set_num_threads(1)
    start = time.perf_counter()
    model = DQN("MlpPolicy", gymnasium.make(f"jaxdqn/{ENV_ID}"), seed=0, device="cpu")
    # A logger of our own: SB3's default makes an SB3-<date> folder in the temp dir per run.
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    # The adapter alone: the same number of steps with random actions, resets included.
    env = gymnasium.make(f"jaxdqn/{ENV_ID}")
    env.reset(seed=0)
    env.step(env.action_space.sample())  # compiles
    rng = np.random.default_rng(0)
    actions = rng.integers(env.action_space.n, size=steps)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    env_s = time.perf_counter() - start
    return {
        "steps": steps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "adapter_env_s": env_s,
        "adapter_share": env_s / wall,
        "torch_threads": torch.get_num_threads(),
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
        },
    }


def jaxdqn_side(steps: int, seeds: int) -> dict[str, Any]:
    """jaxdqn's ``DQNConfig()`` over ``seeds`` seeds, compiled as a first run (child process)."""
    import jax
    from jax import monitoring

    import jaxdqn

    jax.config.update("jax_enable_compilation_cache", False)  # the program store with it
    compile_s = {name: 0.0 for name in COMPILE_EVENTS}
    compiles = [0]

    def listen(event: str, secs: float, **_: Any) -> None:
        for name, key in COMPILE_EVENTS.items():
            if event == key:
                compile_s[name] += secs
                compiles[0] += name == "compiling"

    monitoring.register_event_duration_secs_listener(listen)
    config = jaxdqn.DQNConfig(total_timesteps=steps)
    marks: list[float] = []
    start = time.perf_counter()
    result = jaxdqn.train(
        config,
        ENV_ID,
        seeds=seeds,
        progress=False,
        callback=lambda _: marks.append(time.perf_counter()),
    )
    wall = time.perf_counter() - start
    return {
        "steps": steps,
        "seeds": seeds,
        "wall_s": wall,
        "steps_per_s": seeds * steps / wall,
        "first_chunk_s": marks[0] - start,
        "after_first_chunk_s": marks[-1] - marks[0],
        # Summed over programs: the devices compile their copies at once, so more than wall time.
        "compile_events_s": compile_s,
        "compiles": compiles[0],
        "seed_group_size": result.config.seed_group_size,
        "devices": len(jax.devices()),
    }


def in_child(side: str, steps: int, seeds: int, timeout_s: int) -> dict[str, Any]:
    """One side in a fresh process; its JSON result."""
    command = [sys.executable, str(Path(__file__).resolve()), "--child", side]
    command += ["--steps", str(steps), "--seeds", str(seeds)]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, cwd=HERE)
    if proc.returncode != 0:
        raise RuntimeError(f"{side} side failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20_000, help="per seed, both sides")
    parser.add_argument("--seeds", type=int, default=64, help="jaxdqn's seeds")
    parser.add_argument("--rounds", type=int, default=1, help="alternated rounds of both sides")
    parser.add_argument("--timeout", type=int, default=1_800, help="seconds per side")
    parser.add_argument("--child", choices=["sb3", "jaxdqn"], help=argparse.SUPPRESS)
    _common.add_output_arguments(parser, quick="a smoke run: 2,000 steps, 8 seeds")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.quick:
        args.steps, args.seeds = 2_000, 8
    for name in ("steps", "seeds", "rounds", "timeout"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name} must be at least 1, not {getattr(args, name)}")
    if args.child:
        side = sb3_side(args.steps) if args.child == "sb3" else jaxdqn_side(args.steps, args.seeds)
        print(json.dumps(side))
        return 0

    info = _common.machine_info(extra_packages=("stable_baselines3", "torch"))
    _common.print_header(f"SB3's DQN against jaxdqn's {args.seeds} seeds on {ENV_ID}", info)
    rounds = []
    for i in range(args.rounds):
        sb3 = in_child("sb3", args.steps, args.seeds, args.timeout)
        ours = in_child("jaxdqn", args.steps, args.seeds, args.timeout)
        ratio = ours["steps_per_s"] / sb3["steps_per_s"]
        rounds.append({"sb3": sb3, "jaxdqn": ours, "ratio": ratio})
        print(
            f"round {i + 1}: SB3 one seed {sb3['wall_s']:.1f} s ({sb3['steps_per_s']:,.0f} "
            f"steps/s; the adapter's steps alone {sb3['adapter_env_s']:.1f} s, "
            f"{sb3['adapter_share']:.0%}); jaxdqn {ours['seeds']} seeds {ours['wall_s']:.1f} s "
            f"with compilation ({ours['steps_per_s']:,.0f} env-steps/s summed, groups of "
            f"{ours['seed_group_size']}); ratio {ratio:.1f}×; {_common.load_now()}\n"
            f"  jaxdqn: first chunk's logs at {ours['first_chunk_s']:.1f} s, the rest in "
            f"{ours['after_first_chunk_s']:.1f} s; summed over its {ours['compiles']} "
            "compiled programs: "
            + ", ".join(f"{k} {v:.1f} s" for k, v in ours["compile_events_s"].items()),
            flush=True,
        )
    ratios = [r["ratio"] for r in rounds]
    print(
        f"\njaxdqn ÷ SB3, env-steps/s from whole wall times: median {statistics.median(ratios):.1f}×"
    )
    _common.write_json(args.json, {"machine": info, "args": vars(args), "rounds": rounds})
    return 0


if __name__ == "__main__":
    sys.exit(main())
