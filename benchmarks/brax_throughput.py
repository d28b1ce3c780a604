"""The Brax adapter's cost: steps/s of ``BraxReacher-v0`` against Brax's own reacher.

Three contenders, each ``jax.jit`` of a ``lax.scan`` over ``steps`` vmapped steps of ``batch``
reachers (spring backend, the adapter's default), random actions drawn inside the scan, the
compile excluded (a warm-up call), ``block_until_ready`` around every timed call; timed calls
alternate between the contenders so that load from other processes falls on them alike:

- ``adapted``: ``BraxReacher-v0``'s ``env.step`` (a random discrete action looked up in the
  action table, Brax's step, the time limit, and the protocol's auto-reset from a fresh key,
  computed lazily: only in the steps where an episode of the batch ended, ``core.reset_where``;
  computing it every step and selecting cost 0.81-0.88x of ``brax-raw`` at batch 64 and 1024);
- ``brax-raw``: the raw Brax env's ``step`` on a random row of the same action table: no time
  limit, no reset (the physics alone; an upper bound);
- ``brax-wrapped``: ``brax.envs.create("reacher", episode_length=50)``, Brax's own training
  stack (``EpisodeWrapper`` + ``AutoResetWrapper``, which resets to a cached first state).

``ratio`` is the adapter's steps/s over each Brax contender's (1.0: free; the goal is >= 0.9
against the raw step).

``--learning-curve`` also trains DQN over 16 seeds on ``BraxReach-v0`` and on ``Reach-v0``
with one config and prints and plots the mean per-step reward (episode return / length, so
the 50-step and 30-step episodes compare) against environment steps, to
``docs/brax_vs_kinematic_reach.png``.

    python benchmarks/brax_throughput.py                    # batches 64 and 1024
    python benchmarks/brax_throughput.py --quick            # a smoke run
    python benchmarks/brax_throughput.py --learning-curve   # also the DQN curves (minutes)
    python benchmarks/brax_throughput.py --batches --learning-curve   # the curves alone
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxdqn
from _common import load_now, machine_info, print_header, write_json

EPISODE_LENGTH = 50  # BraxReacher-v0's time limit, given to Brax's EpisodeWrapper too


def contenders(batch: int, steps: int) -> dict[str, tuple[Callable, object]]:
    """name -> (jitted ``run(carry, key) -> carry``, initial carry)."""
    import brax.envs

    env, params = jaxdqn.make("BraxReacher-v0", max_steps_in_episode=EPISODE_LENGTH)
    table = jnp.asarray(env.action_table)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wrapped = brax.envs.create(
            "reacher", episode_length=EPISODE_LENGTH, backend=env.backend, auto_reset=True
        )
    raw = env.brax_env
    reset_keys = jax.random.split(jax.random.key(0), batch)

    def scan(step: Callable) -> Callable:
        def run(state, key):
            def body(state, key):
                action_key, step_key = jax.random.split(key)
                actions = jax.random.randint(action_key, (batch,), 0, env.num_actions)
                return step(state, actions, step_key), None

            return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

        return jax.jit(run)

    def adapted(state, actions, key):
        keys = jax.random.split(key, batch)
        return jax.vmap(env.step, in_axes=(0, 0, 0, None))(keys, state, actions, params)[1]

    def brax_raw(state, actions, key):
        return jax.vmap(raw.step)(state, table[actions])

    def brax_wrapped(state, actions, key):
        return jax.vmap(wrapped.step)(state, table[actions])

    _, adapted_state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(reset_keys, params)
    raw_state = jax.jit(jax.vmap(raw.reset))(reset_keys)
    wrapped_state = jax.jit(jax.vmap(wrapped.reset))(reset_keys)
    return {
        "adapted": (scan(adapted), adapted_state),
        "brax-raw": (scan(brax_raw), raw_state),
        "brax-wrapped": (scan(brax_wrapped), wrapped_state),
    }


def throughput(batch: int, steps: int, repeats: int) -> dict[str, dict[str, float]]:
    runs = contenders(batch, steps)
    carries = {}
    for name, (run, state) in runs.items():
        start = time.perf_counter()
        carries[name] = jax.block_until_ready(run(state, jax.random.key(1)))
        print(
            f"  compiled {name} at batch {batch}: {time.perf_counter() - start:.1f} s", flush=True
        )
    times: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(repeats):
        for name, (run, _) in runs.items():
            start = time.perf_counter()
            carries[name] = jax.block_until_ready(run(carries[name], jax.random.key(2 + r)))
            times[name].append(time.perf_counter() - start)
    return {
        name: {
            "best_steps_per_s": batch * steps / min(t),
            "median_steps_per_s": batch * steps / statistics.median(t),
        }
        for name, t in times.items()
    }


def learning_curves(total_timesteps: int, seeds: int, out: Path) -> dict[str, dict]:
    config = jaxdqn.DQNConfig(
        total_timesteps=total_timesteps,
        num_envs=1,
        learning_rate=5e-4,
        buffer_size=total_timesteps,
        learning_starts=500,
        batch_size=64,
        train_freq=4,
        target_update_interval=500,
        exploration_fraction=0.3,
        net_arch=(64, 64),
        seed_group_size=min(8, seeds),
    )
    num_bins = 20
    edges = np.linspace(0, total_timesteps, num_bins + 1)
    curves = {}
    for env_id in ("BraxReach-v0", "Reach-v0"):
        start = time.perf_counter()
        result = jaxdqn.train(config, env_id, seeds=seeds, progress=False)
        wall = time.perf_counter() - start
        per_step = result.episode_returns / np.maximum(result.episode_lengths, 1)
        ends = result.episode_end_steps
        mean = []
        for lo, hi in itertools.pairwise(edges):
            inside = (ends > lo) & (ends <= hi) & np.isfinite(per_step)
            mean.append(float(np.mean(per_step[inside])) if inside.any() else float("nan"))
        curves[env_id] = {"steps": edges[1:].tolist(), "mean_reward_per_step": mean, "wall_s": wall}
        print(f"{env_id}: {seeds} seeds × {total_timesteps} steps in {wall:.0f} s")
        print("  mean reward/step by bin: " + " ".join(f"{m:.3f}" for m in mean), flush=True)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    for env_id, curve in curves.items():
        ax.plot(curve["steps"], curve["mean_reward_per_step"], label=env_id)
    ax.set_xlabel("environment steps (per seed)")
    ax.set_ylabel("mean reward per step\n(-distance / reach)")
    ax.set_title(f"DQN, {seeds} seeds, same config", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"wrote {out}")
    return curves


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batches", type=int, nargs="*", default=[64, 1024], help="none: skip the throughput"
    )
    parser.add_argument("--steps", type=int, default=None, help="scan length (default by batch)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="batch 64, 2 repeats")
    parser.add_argument("--learning-curve", action="store_true")
    parser.add_argument("--curve-steps", type=int, default=20_000)
    parser.add_argument("--curve-seeds", type=int, default=16)
    parser.add_argument(
        "--curve-png",
        default=str(Path(__file__).parent.parent / "docs/brax_vs_kinematic_reach.png"),
    )
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    if args.quick:
        args.batches, args.repeats = [64], 2

    info = machine_info(extra_packages=("brax", "mujoco"))
    print_header("Brax adapter throughput: BraxReacher-v0 against Brax's reacher", info)
    results = {}
    for batch in args.batches:
        steps = args.steps or max(32, 2**17 // batch)
        cells = throughput(batch, steps, args.repeats)
        results[batch] = cells
        print(f"batch {batch}, {steps} steps per call, {args.repeats} repeats ({load_now()})")
        for name, cell in cells.items():
            print(
                f"  {name:13s} best {cell['best_steps_per_s']:>10,.0f} steps/s   "
                f"median {cell['median_steps_per_s']:>10,.0f}"
            )
        for base in ("brax-raw", "brax-wrapped"):
            best = cells["adapted"]["best_steps_per_s"] / cells[base]["best_steps_per_s"]
            median = cells["adapted"]["median_steps_per_s"] / cells[base]["median_steps_per_s"]
            print(f"  ratio adapted / {base}: best {best:.2f}, median {median:.2f}")
        print(flush=True)
    data = {"machine": info, "throughput": results}
    if args.learning_curve:
        data["learning_curves"] = learning_curves(
            args.curve_steps, args.curve_seeds, Path(args.curve_png)
        )
    write_json(args.json, data)


if __name__ == "__main__":
    main()
