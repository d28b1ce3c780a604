"""Stable-Baselines3 itself on jaxdqn's tank, scored both ways the tank experiment scores jaxdqn.

The CHEG305 report trained SB3's DQN with its defaults for 400,000 steps. This script trains
SB3 2.x's DQN on ``gymnasium.make("jaxdqn/Tank-v0")`` with those defaults for each seed and
each ``learning_starts`` (50,000: SB3 1.x's default, the report's; 100: today's), one seed per
worker process and one PyTorch thread each, and scores every trained model over 10 episodes:

- *greedy*: ``model.predict(obs, deterministic=True)`` on the tank as it is;
- *report*: the report's test loop, ``model.predict(obs)`` (ε-greedy with ε = 0.05) on the
  tank whose set point moves to 55 at step 500.

Each finished (seed, learning_starts) is appended to ``--out`` as one JSON line, so an
interrupted run keeps what it finished and a rerun skips it.

    python benchmarks/tank_sb3.py --out runs/tank_sb3.jsonl                  # 8 seeds × both
    python benchmarks/tank_sb3.py --out runs/tank_sb3.jsonl --learning-starts 100
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

EVAL_EPISODES = 10
CHANGE_STEP, CHANGE_VALUE = 500, 55.0


def _episodes(model, env, deterministic: bool, seed: int) -> list[float]:
    returns = []
    obs, _ = env.reset(seed=seed)
    for _ in range(EVAL_EPISODES):
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        obs, _ = env.reset()
    return returns


def train_and_score(job: tuple[int, int, int]) -> dict:
    """One SB3 run: ``(seed, learning_starts, steps)`` -> its scores both ways."""
    seed, learning_starts, steps = job
    os.environ.setdefault("JAXDQN_CPU_DEVICES", "1")
    import gymnasium
    import torch
    from stable_baselines3 import DQN

    import jaxdqn  # noqa: F401  (registers jaxdqn/Tank-v0)

    torch.set_num_threads(1)
    start = time.perf_counter()
    model = DQN(
        "MlpPolicy",
        gymnasium.make("jaxdqn/Tank-v0"),
        learning_starts=learning_starts,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - start
    plain = gymnasium.make("jaxdqn/Tank-v0")
    changing = gymnasium.make(
        "jaxdqn/Tank-v0", setpoint_change_step=CHANGE_STEP, setpoint_change_value=CHANGE_VALUE
    )
    return {
        "seed": seed,
        "learning_starts": learning_starts,
        "steps": steps,
        "train_s": seconds,
        "greedy": _episodes(model, plain, True, 10_000 + seed),
        "report": _episodes(model, changing, False, 20_000 + seed),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--steps", type=int, default=400_000)
    parser.add_argument("--learning-starts", type=int, nargs="+", default=[100, 50_000])
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", required=True, help="JSON-lines file of finished runs")
    args = parser.parse_args(argv)
    out = Path(args.out)
    done = set()
    if out.exists():
        for line in out.read_text().splitlines():
            row = json.loads(line)
            done.add((row["seed"], row["learning_starts"], row["steps"]))
    jobs = [
        (seed, ls, args.steps)
        for ls in args.learning_starts
        for seed in range(args.seeds)
        if (seed, ls, args.steps) not in done
    ]
    print(f"{len(jobs)} SB3 runs to go ({len(done)} already in {out})", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    with multiprocessing.get_context("spawn").Pool(args.processes) as pool:
        for row in pool.imap_unordered(train_and_score, jobs):
            with out.open("a") as handle:
                handle.write(json.dumps(row) + "\n")
            mean = sum(row["greedy"]) / len(row["greedy"])
            report = sum(row["report"]) / len(row["report"])
            print(
                f"seed {row['seed']}, learning_starts {row['learning_starts']:,}: "
                f"greedy {mean:.1f}, report protocol {report:.1f} ({row['train_s']:.0f} s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
