"""Acrobot both ways: Gymnasium's ``Acrobot-v1`` stepped on the host against jaxdqn's pure-JAX
port, same config, same seeds (``docs/seed-systems.md`` §5, and the seed-consistency study of
§4). The two are the same dynamics (``tests/test_acrobot.py`` checks the step to 1e-5) but not
the same random numbers (Gymnasium draws its resets from NumPy's generator, the port from
JAX's, and the host trainer acts on the host's observations), so a seed's run differs between
the two and what must agree is the distribution over seeds: on a grid of environment steps,
the 95% bootstrap interval of the difference of the two mean learning curves, and the same
for each seed's final score and its episodes to solve (``seed_consistency.episodes_to_solve``
with Gymnasium's threshold for Acrobot, −100)."""

from __future__ import annotations

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.experiments.acrobot import FINAL_EPISODES, ZOO_LIKE, budgets, final_returns
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import (
    config_changes,
    format_ci,
    mean_difference_ci,
    plot_seed_bars,
    plot_step_curves,
)
from jaxdqn.experiments.seed_consistency import episodes_to_solve

DEFAULT_SEEDS = 16
#: Gymnasium's ``reward_threshold`` for Acrobot-v1.
SOLVED = -100.0
WINDOW = 100
GRID_POINTS = 40
#: Where each arm comes from: the same Acrobot-v1 dynamics, stepped on the host or in JAX.
ARMS = {"gymnasium": "gymnasium:Acrobot-v1", "jax": "Acrobot-v1"}
LABELS = {"gymnasium": "Gymnasium (host-stepped)", "jax": "jaxdqn pure-JAX port"}

#: The zoo-like Acrobot config (``acrobot.ZOO_LIKE``), the one its committed results used.
BUDGETS = budgets(ZOO_LIKE)


def curve_differences(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[P, 3]`` (difference of means, 95% low, high) of two ``[S, P]`` curve sets, per
    column, over the seeds that have a value there."""
    rows = []
    for p in range(a.shape[1]):
        x, y = a[:, p], b[:, p]
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        if x.size < 2 or y.size < 2:
            rows.append((np.nan, np.nan, np.nan))
        else:
            rows.append(mean_difference_ci(x, y, seed=p))
    return np.asarray(rows)


def run(out: Outputs, seeds: int, scale: str, progress: bool) -> None:
    """Train both arms on the same seeds, compare them, draw the figures, write the summary.

    Writes ``per_seed.csv``; ``learning_curves.png`` (both curves with their 95% intervals,
    and their difference with its interval); ``episodes_to_solve.png``; ``summary.md``.
    """
    config = BUDGETS[scale].replace(exploration="linear")
    results = {
        arm: out.train_run(arm, lambda env=env: jaxdqn.train(config, env, seeds, progress=progress))
        for arm, env in ARMS.items()
    }
    readings = {arm: _readings(result) for arm, result in results.items()}
    _write_per_seed(out, results, readings)
    grid = {arm: plots.returns_on_grid(r, num_points=GRID_POINTS) for arm, r in results.items()}
    difference = curve_differences(grid["gymnasium"][1], grid["jax"][1])
    defined = np.isfinite(difference[:, 1])
    excludes_zero = defined & ((difference[:, 1] > 0) | (difference[:, 2] < 0))
    _draw_learning_curves(out, grid, difference, seeds)
    fig, axes = plots.figure(6.4, 3.6)
    bars = {LABELS[arm]: readings[arm][:, 0] for arm in ("gymnasium", "jax")}
    ylabel = f"episodes until the mean of {WINDOW} ≥ {SOLVED:g}"
    plot_seed_bars(axes[0, 0], results["jax"].seeds, bars, ylabel=ylabel)
    out.save_figure(fig, "episodes_to_solve.png")
    summary = _summary(config, scale, seeds, results, readings, excludes_zero, defined)
    out.write_text("summary.md", summary)


def _readings(result) -> np.ndarray:
    """``[S, 2]``: each seed's ``(avg100, first)`` episodes to solve at Gymnasium's threshold."""
    counts = result.episode_counts
    readings = [
        episodes_to_solve(result.episode_returns[s, : counts[s]], SOLVED, WINDOW)
        for s in range(result.num_seeds)
    ]
    return np.array(readings).reshape(result.num_seeds, 2)


def _write_per_seed(out: Outputs, results: dict, readings: dict) -> None:
    rows = [
        pd.DataFrame(
            {
                "env": arm,
                "seed": result.seeds,
                "episodes": result.episode_counts,
                "final_return": final_returns(result),
                "episodes_to_solve_avg100": readings[arm][:, 0],
                "episodes_to_solve_first": readings[arm][:, 1],
                "diverged": result.diverged,
                "wall_time_s": result.wall_time,
            }
        )
        for arm, result in results.items()
    ]
    out.write_csv("per_seed.csv", pd.concat(rows, ignore_index=True))


def _draw_learning_curves(out: Outputs, grid: dict, difference: np.ndarray, seeds: int) -> None:
    """Both mean learning curves, and their difference with its 95% interval."""
    fig, axes = plots.figure(6.0, 4.0, ncols=2)
    plot_step_curves(axes[0, 0], grid, LABELS, ylabel="episode return")
    axes[0, 0].set_title("mean over seeds, 95% bootstrap interval")
    steps = grid["jax"][0]
    ax = axes[0, 1]
    ax.plot(steps, difference[:, 0], color="C2", label="Gymnasium − JAX")
    ax.fill_between(steps, difference[:, 1], difference[:, 2], color="C2", alpha=0.25)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("difference of mean returns")
    ax.set_title("difference, 95% bootstrap interval")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(f"Acrobot-v1 both ways, {seeds} seeds, same config")
    out.save_figure(fig, "learning_curves.png")


def _summary(config, scale, seeds, results, readings, excludes_zero, defined) -> str:
    final = {arm: final_returns(r) for arm, r in results.items()}
    summaries = {arm: stats.summarize(v) for arm, v in final.items()}
    final_diff = mean_difference_ci(final["gymnasium"], final["jax"])
    lines = [
        f"# Acrobot-v1 both ways: Gymnasium against the pure-JAX port ({scale} scale)",
        "",
        f"Config: `{config_changes(config)}`, ε-greedy; {config.total_timesteps:,} steps per "
        f"seed; the same {seeds} seeds for both.",
        "",
        f"| env | final score (last {FINAL_EPISODES} episodes), mean [95% CI] | IQM [95% CI] "
        f"| solved (mean of {WINDOW} ≥ {SOLVED:g}) | episodes to solve, mean | wall time |",
        "|---|---|---|---|---|---|",
    ]
    for arm, result in results.items():
        solve = readings[arm][:, 0]
        solved = solve[np.isfinite(solve)]
        mean_solve = f"{solved.mean():.0f}" if solved.size else "—"
        lines.append(
            f"| {LABELS[arm]} | {format_ci(summaries[arm])} | {format_ci(summaries[arm], 'iqm')} "
            f"| {solved.size}/{seeds} | {mean_solve} | {result.wall_time:.0f} s |"
        )
    count, total = int(excludes_zero.sum()), int(defined.sum())
    agree = final_diff[1] <= 0.0 <= final_diff[2] and count <= max(1, round(0.1 * total))
    lines += [
        "",
        "## Finding",
        "",
        f"Final score, Gymnasium − JAX: {final_diff[0]:+.1f} [95% CI {final_diff[1]:+.1f}, "
        f"{final_diff[2]:+.1f}].",
        f"Learning curve on {total} step bins: the 95% interval of the difference excludes 0 "
        f"at {count} of them (about {0.05 * total:.0f} expected by chance alone when the two "
        "are the same).",
        "",
        (
            "Too few step bins hold episodes of two or more seeds of both to compare the curves."
            if total < 5
            else "**The two agree within their confidence intervals**: the same dynamics give "
            "the same learning, whether Gymnasium or JAX steps them."
            if agree
            else "**The two do not agree within their confidence intervals** at this scale: "
            "see `learning_curves.png` for where they part."
        ),
    ]
    if scale == "tiny":
        lines += ["", "Tiny scale checks the pipeline; it is too short to learn anything."]
    return "\n".join(lines) + "\n"
