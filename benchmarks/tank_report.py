"""The tank report's run over many seeds: SB3-default DQN on Tank-v0, then greedy scores.

The CHEG305 report (``docs/seed-systems.md`` §3) trained Stable-Baselines3's DQN with its
defaults for 400,000 steps on one seed and tested it: scores 968 and 927 out of 1000. This is
that run, ``DQNConfig(total_timesteps=400_000)`` (SB3 defaults), over 16 seeds at once,
followed by ``jaxdqn.evaluate(result, episodes=10)``: each seed's final greedy network on 10
fresh episodes (random set point and initial height each).

    python benchmarks/tank_report.py                        # the full run (minutes to tens)
    python benchmarks/tank_report.py --quick                # a smoke run, about a minute
    python benchmarks/tank_report.py --out runs/tank-400k   # also save the result
    python benchmarks/tank_report.py --json tank.json       # also write the numbers
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import _common
import jaxdqn
from jaxdqn import DQNConfig
from jaxdqn.stats import summarize

REPORT_SCORES = (968, 927)  # the report's two test episodes, one seed
THRESHOLD = 900


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--total-timesteps", type=int, default=400_000)
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=10, help="greedy episodes per seed")
    parser.add_argument("--env", default="Tank-v0")
    parser.add_argument("--quick", action="store_true", help="smoke run: 20k steps, 4 seeds")
    parser.add_argument("--progress", action="store_true", help="draw jaxdqn's progress line")
    parser.add_argument("--out", help="save the TrainResult to this directory")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    if args.quick:
        args.total_timesteps, args.seeds, args.episodes = 20_000, 4, 2

    info = _common.machine_info()
    _common.print_header("Tank-v0 report run: SB3-default DQN over many seeds", info)
    config = DQNConfig(total_timesteps=args.total_timesteps)
    print(
        f"config: DQNConfig(total_timesteps={args.total_timesteps}) — SB3 defaults "
        f"(lr {config.learning_rate}, buffer {config.buffer_size:,}, batch {config.batch_size}, "
        f"train_freq {config.train_freq}, target every {config.target_update_interval:,}, "
        f"ε 1 → {config.exploration_final_eps} over {config.exploration_fraction:.0%}, "
        f"net {list(config.net_arch)}, random actions before learning_starts "
        f"{config.learning_starts}); seed_group_size chosen per backend (8 on the CPU)"
    )
    print(f"seeds 0..{args.seeds - 1} on {args.env}; evaluate: {args.episodes} greedy episodes")
    print(flush=True)

    start = time.perf_counter()
    result = jaxdqn.train(config, args.env, seeds=args.seeds, progress=args.progress)
    train_s = time.perf_counter() - start
    start = time.perf_counter()
    returns = jaxdqn.evaluate(result, episodes=args.episodes)  # [S, episodes]
    eval_s = time.perf_counter() - start

    per_seed = returns.mean(axis=1)
    spread = summarize(per_seed)
    q25, median, q75 = spread["q25"], spread["median"], spread["q75"]
    above = float(np.mean(per_seed > THRESHOLD))
    steps = args.total_timesteps * args.seeds
    _print_scores(result, returns, args.episodes)
    print(
        f"wall time: train {train_s:.1f} s including compilation "
        f"(loop {result.wall_time:.1f} s; {steps / train_s:,.0f} env-steps/s over all seeds), "
        f"evaluate {eval_s:.1f} s"
    )
    print(f"peak RSS {_common.peak_rss_mib():.0f} MiB; {_common.load_now()}")

    if args.out:
        path = result.save(args.out)
        print(f"saved the result to {path}")
    _common.write_json(
        args.json,
        {
            "benchmark": "tank_report",
            "command": _common.command_line(),
            "machine": info,
            "env": args.env,
            "config": config.to_dict(),
            "seeds": [int(s) for s in result.seeds],
            "episodes": args.episodes,
            "greedy_returns": returns.tolist(),
            "per_seed_mean": per_seed.tolist(),
            "median": median,
            "q25": q25,
            "q75": q75,
            "fraction_above_900": above,
            "diverged": [bool(d) for d in result.diverged],
            "train_s": train_s,
            "train_loop_s": result.wall_time,
            "evaluate_s": eval_s,
            "env_steps_per_s": steps / train_s,
            "peak_rss_mib": _common.peak_rss_mib(),
        },
    )
    return 0


def _print_scores(result, returns: np.ndarray, episodes: int) -> None:
    """Each seed's greedy score, then the spread over seeds beside the report's two."""
    # The spread as the tank experiment's summary computes it (jaxdqn.stats.summarize), so
    # that a median falling on a tie such as 982.65 is written the same way in both.
    per_seed = returns.mean(axis=1)
    spread = summarize(per_seed)
    q25, median, q75 = spread["q25"], spread["median"], spread["q75"]
    above = float(np.mean(per_seed > THRESHOLD))
    print(f"{'seed':>4}  {'mean':>7}  {'min':>6}  {'max':>6}  diverged")
    for i, seed in enumerate(result.seeds):
        print(
            f"{int(seed):>4}  {per_seed[i]:7.1f}  {returns[i].min():6.0f}  "
            f"{returns[i].max():6.0f}  {bool(result.diverged[i])}"
        )
    seeds = len(per_seed)
    print()
    print(f"greedy score over {seeds} seeds (mean of {episodes} episodes each):")
    print(f"  median {median:.1f}, IQR [{q25:.1f}, {q75:.1f}] (width {q75 - q25:.1f})")
    print(f"  mean {per_seed.mean():.1f}, min {per_seed.min():.1f}, max {per_seed.max():.1f}")
    print(f"  seeds above {THRESHOLD}: {above:.0%} ({round(above * seeds)}/{seeds})")
    print(f"  the report (SB3, one seed): test scores {REPORT_SCORES[0]} and {REPORT_SCORES[1]}")


if __name__ == "__main__":
    sys.exit(main())
