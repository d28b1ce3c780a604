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
initial states Gymnasium draws for the same seed (``shared_resets``), one run per seed. And
more disjoint seed sets of the port and of Gymnasium count how many step bins part two samples
of one environment: the yardstick for how many should part two environments."""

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
#: More disjoint sets of seeds for the port and for Gymnasium: how many step bins part two
#: samples of one environment tells how many to expect between the two environments.
EXTRA_PORT_SETS = 4
EXTRA_GYMNASIUM_SETS = 1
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
    """Train every arm on the same seeds, compare each port arm with Gymnasium, draw, summarize.

    Seeds ``0 .. seeds-1`` make every arm; ``EXTRA_PORT_SETS`` and ``EXTRA_GYMNASIUM_SETS``
    more sets of as many seeds give the same-environment counts.
    Writes ``per_seed.csv``; ``learning_curves.png`` (Gymnasium's and the port's curves with
    their 95% intervals, and every port arm's difference from Gymnasium with its interval);
    ``episodes_to_solve.png``; ``summary.md``.
    """
    config = BUDGETS[scale].replace(exploration="linear")
    results = {
        arm: out.train_run(arm, lambda env=env: jaxdqn.train(config, env, seeds, progress=progress))
        for arm, env in ARMS.items()
    }
    results["jax_float64"] = out.train_run(
        "jax_float64", lambda: _train_x64(config, seeds, progress)
    )
    results["jax_gymnasium_resets"] = _train_from_gymnasium_states(out, config, seeds, progress)
    same_env = _same_env_counts(out, config, seeds, progress, results)
    readings = {arm: _readings(result) for arm, result in results.items()}
    _write_per_seed(out, results, readings)
    grid = {arm: plots.returns_on_grid(r, num_points=GRID_POINTS) for arm, r in results.items()}
    compared = {}
    for arm in ("jax", *VARIANTS):
        difference = curve_differences(grid["gymnasium"][1], grid[arm][1])
        compared[arm] = (difference, _excludes_zero(difference), np.isfinite(difference[:, 1]))
    _draw_learning_curves(out, grid, compared, seeds)
    fig, axes = plots.figure(6.4, 3.6)
    bars = {LABELS[arm]: readings[arm][:, 0] for arm in ("gymnasium", "jax")}
    ylabel = f"episodes until the mean of {WINDOW} ≥ {SOLVED:g}"
    plot_seed_bars(axes[0, 0], results["jax"].seeds, bars, ylabel=ylabel)
    out.save_figure(fig, "episodes_to_solve.png")
    summary = _summary(config, scale, seeds, results, readings, compared, same_env)
    out.write_text("summary.md", summary)


def _excludes_zero(difference: np.ndarray) -> np.ndarray:
    """``[P]`` bool: the bins whose 95% interval of the difference excludes 0."""
    return np.isfinite(difference[:, 1]) & ((difference[:, 1] > 0) | (difference[:, 2] < 0))


def _same_env_counts(out: Outputs, config, seeds: int, progress: bool, results: dict) -> dict:
    """Step bins excluding 0 between disjoint seed sets: ``port`` and ``gymnasium`` (every
    pair of sets of one kind), ``across`` (per Gymnasium set, against every port set) and
    ``pooled`` (every Gymnasium seed against every port seed: bins, final-score difference)."""

    def more(arm: str, sets: int):
        extra = list(range(seeds, seeds * (1 + sets)))
        return out.train_run(
            f"{arm}_more_seeds",
            lambda: jaxdqn.train(config, ARMS[arm], extra, progress=progress),
        )

    def split(runs: list) -> list[np.ndarray]:
        curves = np.concatenate([plots.returns_on_grid(r, num_points=GRID_POINTS)[1] for r in runs])
        return [curves[k : k + seeds] for k in range(0, len(curves), seeds)]

    port_runs = [results["jax"], more("jax", EXTRA_PORT_SETS)]
    gym_runs = [results["gymnasium"], more("gymnasium", EXTRA_GYMNASIUM_SETS)]
    port, gym = split(port_runs), split(gym_runs)

    def apart(a: np.ndarray, b: np.ndarray) -> int:
        return int(_excludes_zero(curve_differences(a, b)).sum())

    def pairs(sets: list) -> list[int]:
        return [apart(a, b) for i, a in enumerate(sets) for b in sets[i + 1 :]]

    def finals(runs: list) -> np.ndarray:
        return np.concatenate([final_returns(r) for r in runs])

    return {
        "port": pairs(port),
        "gymnasium": pairs(gym),
        "across": [[apart(g, p) for p in port] for g in gym],
        "pooled": (
            apart(np.concatenate(gym), np.concatenate(port)),
            mean_difference_ci(finals(gym_runs), finals(port_runs)),
        ),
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


def _draw_learning_curves(out: Outputs, grid: dict, compared: dict, seeds: int) -> None:
    """Every arm's mean learning curve, and each port arm's difference from Gymnasium."""
    fig, axes = plots.figure(6.0, 4.0, ncols=2)
    plot_step_curves(axes[0, 0], grid, LABELS, ylabel="episode return")
    axes[0, 0].set_title("mean over seeds, 95% bootstrap interval")
    steps = grid["jax"][0]
    ax = axes[0, 1]
    for arm, (difference, _, _) in compared.items():
        color = f"C{list(grid).index(arm)}"  # the arm's colour in the left panel
        ax.plot(steps, difference[:, 0], color=color, label=f"Gymnasium − {LABELS[arm]}")
        ax.fill_between(steps, difference[:, 1], difference[:, 2], color=color, alpha=0.15)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("difference of mean returns")
    ax.set_title("difference, 95% bootstrap interval")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle(f"Acrobot-v1 both ways, {seeds} seeds, same config")
    out.save_figure(fig, "learning_curves.png")


def agrees(final_diff: tuple, count: int, limit: int) -> bool:
    """Whether an arm agrees with Gymnasium: the final-score interval holds 0 and at most
    ``limit`` step bins exclude 0."""
    return final_diff[1] <= 0.0 <= final_diff[2] and count <= limit


def _counts(values: list[int]) -> str:
    return ", ".join(str(v) for v in sorted(values)) + f" (median {np.median(values):g})"


def _summary(config, scale, seeds, results, readings, compared, same_env) -> str:
    final = {arm: final_returns(r) for arm, r in results.items()}
    total = int(compared["jax"][2].sum())
    limit = max(same_env["port"] + same_env["gymnasium"])
    lines = _score_table(config, scale, seeds, results, readings, final)
    finding, verdicts = _finding_table(final, compared, total, limit)
    lines += finding + _same_env_table(same_env, seeds, total)
    lines += _verdict(same_env, seeds, total, limit, verdicts["jax"])
    if scale == "tiny":
        lines += ["", "Tiny scale checks the pipeline; it is too short to learn anything."]
    return "\n".join(lines) + "\n"


def _score_table(config, scale, seeds, results, readings, final) -> list[str]:
    summaries = {arm: stats.summarize(v) for arm, v in final.items()}
    lines = [
        f"# Acrobot-v1 both ways: Gymnasium against the pure-JAX port ({scale} scale)",
        "",
        f"Config: `{config_changes(config)}`, ε-greedy; {config.total_timesteps:,} steps per "
        f"seed; the same {seeds} seeds for every arm. The config is this project's "
        "(`acrobot.ZOO_LIKE`), and so is the experiment.",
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
    return lines


def _finding_table(final, compared, total, limit) -> tuple[list[str], dict[str, bool]]:
    """Each arm against Gymnasium, and whether it agrees (the pre-stated rule)."""
    lines = [
        "",
        "## Finding",
        "",
        "| Gymnasium − | final score, mean [95% CI] | step bins whose 95% interval excludes 0 "
        "| agrees |",
        "|---|---|---|---|",
    ]
    verdicts = {}
    for arm, (_, excludes_zero, _) in compared.items():
        diff = mean_difference_ci(final["gymnasium"], final[arm])
        count = int(excludes_zero.sum())
        verdicts[arm] = total >= 5 and agrees(diff, count, limit)
        verdict = "–" if total < 5 else "yes" if verdicts[arm] else "no"
        lines.append(
            f"| {LABELS[arm]} | {diff[0]:+.1f} [{diff[1]:+.1f}, {diff[2]:+.1f}] "
            f"| {count} of {total} | {verdict} |"
        )
    return lines, verdicts


def _same_env_table(same_env, seeds, total) -> list[str]:
    """How many bins part two samples of one environment: the yardstick."""
    lines = [
        "",
        f"How many of the {total} bins part two samples of {seeds} disjoint seeds each (about "
        f"{0.05 * total:.0f} would if the bins were independent, but they share seeds):",
        "",
        "| samples | pairs | bins excluding 0, each pair |",
        "|---|---|---|",
        f"| port against port ({1 + EXTRA_PORT_SETS} sets) | {len(same_env['port'])} "
        f"| {_counts(same_env['port'])} |",
        f"| Gymnasium against Gymnasium ({1 + EXTRA_GYMNASIUM_SETS} sets) "
        f"| {len(same_env['gymnasium'])} | {_counts(same_env['gymnasium'])} |",
    ]
    for k, counts in enumerate(same_env["across"]):
        first, last = k * seeds, (k + 1) * seeds - 1
        lines.append(
            f"| Gymnasium seeds {first}–{last} against each port set | {len(counts)} "
            f"| {', '.join(str(c) for c in counts)} |"
        )
    return lines


def _verdict(same_env, seeds, total, limit, port_agrees) -> list[str]:
    """The pooled comparison and the sentence the README quotes."""
    pooled_count, pooled_final = same_env["pooled"]
    pooled_agrees = agrees(pooled_final, pooled_count, limit)
    gym_seeds = seeds * (1 + EXTRA_GYMNASIUM_SETS)
    port_seeds = seeds * (1 + EXTRA_PORT_SETS)
    return [
        "",
        f"All {gym_seeds} Gymnasium seeds against all {port_seeds} port seeds: {pooled_count} "
        f"of {total} bins exclude 0; final score {pooled_final[0]:+.1f} "
        f"[{pooled_final[1]:+.1f}, {pooled_final[2]:+.1f}].",
        "",
        "An arm agrees with Gymnasium when its final-score interval holds 0 and it parts from "
        f"Gymnasium on at most {limit} bins, the most that two samples of one environment did.",
        "",
        (
            "Too few step bins hold episodes of two or more seeds of both to compare the curves."
            if total < 5
            else f"**The port agrees with Gymnasium** on all {gym_seeds} and {port_seeds} seeds"
            + (
                "."
                if port_agrees
                else f"; on seeds 0–{seeds - 1} alone it parts from Gymnasium on more bins "
                "than two samples of one environment did (the table gives each Gymnasium seed "
                "set against each port set)."
            )
            if pooled_agrees
            else "**The port does not agree with Gymnasium**: over every seed it parts from "
            "Gymnasium on more bins than two samples of one environment do; see "
            "`learning_curves.png`."
        ),
    ]
