"""Acrobot both ways: Gymnasium's ``Acrobot-v1`` stepped on the host against jaxdqn's pure-JAX
port, same config, same seeds (``docs/seed-systems.md`` §5, and the seed-consistency study of
§4). The two are the same dynamics (``tests/envs/test_acrobot.py`` checks the step to 1e-5) but not
the same random numbers (Gymnasium draws its resets from NumPy's generator, the port from
JAX's, and the host trainer acts on the host's observations), so a seed's run differs between
the two and what must agree is the distribution over seeds: on a grid of environment steps,
the 95% bootstrap interval of the difference of the two mean learning curves, and the same
for each seed's final score and its episodes to solve (``seed_consistency.episodes_to_solve``
with Gymnasium's threshold for Acrobot, −100).

Two more arms of the port test what could part the curves (``VARIANTS``): the port in
float64 (JAX's x64 mode, as Gymnasium integrates; x64 also makes JAX's random draws float64,
so that arm's random streams differ from the float32 port's), and the port reset from the
initial states Gymnasium draws for the same seed (``shared_resets``), one run per seed.

The verdict is a rule fixed before the run (``agrees``): on every seed of both (Gymnasium
``GYMNASIUM_SEED_SETS`` × ``seeds`` seeds, the port ``PORT_SEED_SETS`` × ``seeds``), the
permutation test of the 40-bin learning curves (``stats.curves_permutation_test``, the
largest Welch |t| over the bins) does not reject at ``ALPHA``, and the 95% interval of the
final-score difference holds 0."""

from __future__ import annotations

import dataclasses

import jax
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
from jaxdqn.experiments.shared_resets import environment_for

DEFAULT_SEEDS = 16
#: Gymnasium's ``reward_threshold`` for Acrobot-v1.
SOLVED = -100.0
WINDOW = 100
GRID_POINTS = 40
#: Where each arm comes from: the same Acrobot-v1 dynamics, stepped on the host or in JAX.
ARMS = {"gymnasium": "gymnasium:Acrobot-v1", "jax": "Acrobot-v1"}
#: The port's variants, each compared with Gymnasium like the port itself.
VARIANTS = ("jax_float64", "jax_gymnasium_resets")
LABELS = {
    "gymnasium": "Gymnasium (host-stepped)",
    "jax": "jaxdqn pure-JAX port",
    "jax_float64": "port in float64",
    "jax_gymnasium_resets": "port, Gymnasium's initial states",
}
#: Seeds of Gymnasium and of the port, as multiples of ``seeds`` (the variants run ``seeds``):
#: Gymnasium is stepped on the host and costs most, the port is cheap.
GYMNASIUM_SEED_SETS = 2
PORT_SEED_SETS = 5
#: The rule, fixed before the full run: the curves' permutation test at this level, with
#: this many permutations.
ALPHA = 0.05
PERMUTATIONS = 10_000
#: Rows of a seed's table of initial states per environment step of the budget: an Acrobot
#: episode lasts more than 40 steps (a run that outgrows the table is refused, not clamped).
STEPS_PER_TABLE_ROW = 40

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
    """Train every arm, compare each port arm with Gymnasium by the rule, draw, summarize.

    Gymnasium trains seeds ``0 .. GYMNASIUM_SEED_SETS * seeds - 1``, the port seeds
    ``0 .. PORT_SEED_SETS * seeds - 1`` and each variant ``0 .. seeds - 1``. Writes
    ``per_seed.csv`` (every seed of every arm); ``learning_curves.png`` (Gymnasium's and the
    port's curves with their 95% intervals, and every port arm's difference from Gymnasium
    with its interval); ``episodes_to_solve.png``; ``summary.md``.
    """
    config = BUDGETS[scale].replace(exploration="linear")
    counts = {"gymnasium": GYMNASIUM_SEED_SETS * seeds, "jax": PORT_SEED_SETS * seeds}
    results = {
        arm: out.train_run(
            arm, lambda env=env, arm=arm: jaxdqn.train(config, env, counts[arm], progress=progress)
        )
        for arm, env in ARMS.items()
    }
    results["jax_float64"] = out.train_run(
        "jax_float64", lambda: _train_x64(config, seeds, progress)
    )
    results["jax_gymnasium_resets"] = _train_from_gymnasium_states(out, config, seeds, progress)
    readings = {arm: _readings(result) for arm, result in results.items()}
    _write_per_seed(out, results, readings)
    grid = {arm: plots.returns_on_grid(r, num_points=GRID_POINTS) for arm, r in results.items()}
    compared = {arm: _compare(grid["gymnasium"][1], grid[arm][1]) for arm in ("jax", *VARIANTS)}
    _draw_learning_curves(out, grid, compared, counts)
    fig, axes = plots.figure(6.4, 3.6)
    first = {arm: results[arm].seeds < seeds for arm in ("gymnasium", "jax")}
    bars = {LABELS[arm]: readings[arm][first[arm], 0] for arm in ("gymnasium", "jax")}
    ylabel = f"episodes until the mean of {WINDOW} ≥ {SOLVED:g}"
    plot_seed_bars(axes[0, 0], results["jax"].seeds[first["jax"]], bars, ylabel=ylabel)
    axes[0, 0].set_title(f"seeds 0–{seeds - 1}")
    out.save_figure(fig, "episodes_to_solve.png")
    summary = _summary(config, scale, results, readings, compared)
    out.write_text("summary.md", summary)


def _excludes_zero(difference: np.ndarray) -> np.ndarray:
    """``[P]`` bool: the bins whose 95% interval of the difference excludes 0."""
    return np.isfinite(difference[:, 1]) & ((difference[:, 1] > 0) | (difference[:, 2] < 0))


def _compare(gymnasium: np.ndarray, port: np.ndarray) -> dict:
    """One port arm's curves ``[S, P]`` against Gymnasium's: the per-bin difference with its
    interval (for the figure), the bins it excludes 0 at, and the rule's permutation test."""
    difference = curve_differences(gymnasium, port)
    statistic, p_value = stats.curves_permutation_test(gymnasium, port, permutations=PERMUTATIONS)
    return {
        "difference": difference,
        "excludes_zero": int(_excludes_zero(difference).sum()),
        "bins": int(np.isfinite(difference[:, 1]).sum()),
        "max_t": statistic,
        "p_value": p_value,
    }


def _train_x64(config, seeds: int, progress: bool):
    """The port trained with JAX's x64 mode on: its dynamics in float64."""
    with jax.enable_x64(True):
        return jaxdqn.train(config, ARMS["jax"], seeds, progress=progress)


def _train_from_gymnasium_states(out: Outputs, config, seeds: int, progress: bool):
    """One run per seed of the port reset from that seed's Gymnasium initial states, stacked."""
    rows = config.total_timesteps // STEPS_PER_TABLE_ROW + 1
    runs = []
    for seed in range(seeds):
        env = environment_for(seed, rows)
        result = out.train_run(
            f"jax_gymnasium_resets/seed_{seed}",
            lambda env=env, seed=seed: jaxdqn.train(config, env, [seed], progress=progress),
        )
        if result.episode_counts[0] >= rows:
            raise RuntimeError(
                f"seed {seed} ran {result.episode_counts[0]} episodes, more than its table of "
                f"{rows} Gymnasium initial states: lower STEPS_PER_TABLE_ROW"
            )
        runs.append(result)
    return _stacked(runs)


#: The per-seed arrays of a result besides its episodes.
_SEED_ROWS = (
    "seeds",
    "loss",
    "q_mean",
    "epsilon",
    "eval_episode_returns",
    "diverged",
    "diverged_step",
)


def _stacked(results: list):
    """Single-seed (or any) results of one config as one result, episode padding widened."""
    width = max(r.episode_returns.shape[1] for r in results)

    def widen(a: np.ndarray, fill) -> np.ndarray:
        return np.pad(a, ((0, 0), (0, width - a.shape[1])), constant_values=fill)

    episodes = {
        name: np.concatenate([widen(getattr(r, name), fill) for r in results])
        for name, fill in (
            ("episode_returns", np.nan),
            ("episode_lengths", -1),
            ("episode_end_steps", -1),
        )
    }
    rest = {
        name: np.concatenate([np.asarray(getattr(r, name)) for r in results]) for name in _SEED_ROWS
    }
    return dataclasses.replace(
        results[0],
        **episodes,
        **rest,
        params=jax.tree.map(lambda *x: np.concatenate(x), *(r.params for r in results)),
        hyperparams={
            k: np.concatenate([r.hyperparams[k] for r in results]) for k in results[0].hyperparams
        },
        wall_time=float(sum(r.wall_time for r in results)),
    )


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


def _draw_learning_curves(out: Outputs, grid: dict, compared: dict, counts: dict) -> None:
    """Every arm's mean learning curve, and each port arm's difference from Gymnasium."""
    fig, axes = plots.figure(6.0, 4.0, ncols=2)
    plot_step_curves(axes[0, 0], grid, LABELS, ylabel="episode return")
    axes[0, 0].set_title("mean over seeds, 95% bootstrap interval")
    steps = grid["jax"][0]
    ax = axes[0, 1]
    for arm, comparison in compared.items():
        difference = comparison["difference"]
        color = f"C{list(grid).index(arm)}"  # the arm's colour in the left panel
        ax.plot(steps, difference[:, 0], color=color, label=f"Gymnasium − {LABELS[arm]}")
        ax.fill_between(steps, difference[:, 1], difference[:, 2], color=color, alpha=0.15)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("difference of mean returns")
    ax.set_title("difference, 95% bootstrap interval")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle(
        f"Acrobot-v1 both ways, same config: Gymnasium {counts['gymnasium']} seeds, "
        f"the port {counts['jax']}"
    )
    out.save_figure(fig, "learning_curves.png")


def agrees(final_diff: tuple, p_value: float) -> bool:
    """The rule, fixed before the full run: an arm agrees with Gymnasium when the 95%
    interval of the final-score difference holds 0 and the curves' permutation test does not
    reject at ``ALPHA``."""
    return bool(final_diff[1] <= 0.0 <= final_diff[2] and p_value >= ALPHA)


def _summary(config, scale, results, readings, compared) -> str:
    final = {arm: final_returns(r) for arm, r in results.items()}
    lines = _score_table(config, scale, results, readings, final)
    finding, verdicts = _finding_table(final, compared)
    lines += finding + _verdict(results, compared["jax"], verdicts["jax"])
    if scale == "tiny":
        lines += ["", "Tiny scale checks the pipeline; it is too short to learn anything."]
    return "\n".join(lines) + "\n"


def _score_table(config, scale, results, readings, final) -> list[str]:
    summaries = {arm: stats.summarize(v) for arm, v in final.items()}
    lines = [
        f"# Acrobot-v1 both ways: Gymnasium against the pure-JAX port ({scale} scale)",
        "",
        f"Config: `{config_changes(config)}`, ε-greedy; {config.total_timesteps:,} steps per "
        "seed; seeds from 0 in every arm. The config is this project's "
        "(`acrobot.ZOO_LIKE`), and so is the experiment.",
        "",
        f"| env | seeds | final score (last {FINAL_EPISODES} episodes), mean [95% CI] "
        f"| IQM [95% CI] | solved (mean of {WINDOW} ≥ {SOLVED:g}) | episodes to solve, mean "
        "| wall time |",
        "|---|---|---|---|---|---|---|",
    ]
    for arm, result in results.items():
        solve = readings[arm][:, 0]
        solved = solve[np.isfinite(solve)]
        mean_solve = f"{solved.mean():.0f}" if solved.size else "—"
        lines.append(
            f"| {LABELS[arm]} | {result.num_seeds} | {format_ci(summaries[arm])} "
            f"| {format_ci(summaries[arm], 'iqm')} | {solved.size}/{result.num_seeds} "
            f"| {mean_solve} | {result.wall_time:.0f} s |"
        )
    return lines


def _finding_table(final, compared) -> tuple[list[str], dict[str, bool]]:
    """Each port arm against every Gymnasium seed, and whether it agrees by the rule."""
    lines = [
        "",
        "## Finding",
        "",
        "| Gymnasium − | final score, mean [95% CI] | curves: largest Welch \\|t\\| over the "
        "bins | permutation p | bins whose 95% interval excludes 0 | agrees |",
        "|---|---|---|---|---|---|",
    ]
    verdicts = {}
    for arm, c in compared.items():
        diff = mean_difference_ci(final["gymnasium"], final[arm])
        verdicts[arm] = np.isfinite(c["p_value"]) and agrees(diff, c["p_value"])
        verdict = "–" if not np.isfinite(c["p_value"]) else "yes" if verdicts[arm] else "no"
        lines.append(
            f"| {LABELS[arm]} | {diff[0]:+.1f} [{diff[1]:+.1f}, {diff[2]:+.1f}] "
            f"| {c['max_t']:.2f} | {c['p_value']:.4f} | {c['excludes_zero']} of {c['bins']} "
            f"| {verdict} |"
        )
    return lines, verdicts


def _verdict(results, port: dict, port_agrees: bool) -> list[str]:
    """The rule and the sentence the README quotes."""
    gym_seeds, port_seeds = results["gymnasium"].num_seeds, results["jax"].num_seeds
    rule = (
        "The rule, fixed before the full run: an arm agrees with Gymnasium when the 95% "
        "interval of the final-score difference holds 0 and a permutation test of the "
        f"{GRID_POINTS}-bin learning curves does not reject at {ALPHA:g}. The test's statistic "
        "is the largest Welch |t| over the bins; its null distribution comes from "
        f"{PERMUTATIONS:,} random reassignments of the seeds' whole curves between the two "
        "arms, so the bins' dependence through shared seeds is kept and no correction for "
        "the bins is needed. The per-bin intervals are shown, not used."
    )
    if not np.isfinite(port["p_value"]):
        verdict = "Too few step bins hold episodes of two or more seeds of both to compare."
    elif port_agrees:
        verdict = (
            f"**The port agrees with Gymnasium** by this rule, on {gym_seeds} Gymnasium and "
            f"{port_seeds} port seeds (permutation p = {port['p_value']:.3f})."
        )
    else:
        verdict = (
            f"**The port does not agree with Gymnasium** by this rule, on {gym_seeds} "
            f"Gymnasium and {port_seeds} port seeds (permutation p = {port['p_value']:.4f}); "
            "see `learning_curves.png`."
        )
    return ["", rule, "", verdict]
