"""Lunar Lander DQN over many seeds: how consistent is "solved"? (``docs/seed-systems.md`` §4).
The TU Delft report trains one DQN on Gymnasium's LunarLander (8 → 64 ReLU → 4, Adam 5e-4,
γ 0.99, MSE loss, buffer 1e5, batch 64, soft target update τ = 1e-3 at every learning step,
ε 1.0 × 0.995 per episode down to 0.01) and reads "solved after 683 episodes" for seed 42
(mean 729 over 10 seeds); here every seed runs that configuration at once through the host
trainer (``jaxdqn.drivers.host``: Box2D steps on the host, the learner jitted on the device),
and each seed's episodes to solve are read both ways (``episodes_to_solve``)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import config_changes, format_ci, plot_seed_bars

DEFAULT_SEEDS = 10
ENV_ID = "gymnasium:LunarLander-v3"
SOLVED = 200.0
WINDOW = 100

_BASE = DQNConfig(
    total_timesteps=600_000,
    net_arch=(64,),
    optimizer="adam",
    learning_rate=5e-4,
    gamma=0.99,
    loss="mse",
    buffer_size=100_000,
    batch_size=64,
    learning_starts=64,
    train_freq=4,
    target_update_interval=4,  # = train_freq: the soft update at every learning step
    tau=1e-3,
    exploration="episode_decay",
    exploration_initial_eps=1.0,
    epsilon_decay=0.995,
    exploration_final_eps=0.01,
    # The report clips no gradient (SB3's default would clip at norm 10; docs/experiments.md,
    # *seed-consistency*, has the full run with clipping).
    max_grad_norm=math.inf,
)
#: ``full``: 600k steps per seed, this project's budget: the report counts episodes, not steps
#: (solved after 683 and on average 729), and an episode lasts at most 1000 steps, so 600k
#: steps hold about a thousand episodes (891–1,331 per seed in docs/experiments.md's full
#: run). A seed that has not solved by the end is counted as unsolved, never at the budget.
BUDGETS: dict[str, DQNConfig] = {
    "full": _BASE,
    "quick": _BASE.replace(total_timesteps=30_000),
    "tiny": _BASE.replace(total_timesteps=600, buffer_size=600, seed_group_size=2),
}


def episodes_to_solve(
    returns: np.ndarray, solved: float = SOLVED, window: int = WINDOW
) -> tuple[float, float]:
    """``(avg100, first200)`` of one seed's episode returns (nan when never reached).

    ``avg100``: the first episode (1-based) at which the mean of the last ``window`` returns
    reaches ``solved`` (Gymnasium's definition of solved; needs at least ``window``
    episodes). ``first200``: the first episode scoring at least ``solved`` (the report's
    reading)."""
    returns = np.asarray(returns, np.float64)
    returns = returns[np.isfinite(returns)]
    first = np.flatnonzero(returns >= solved)
    first200 = float(first[0] + 1) if first.size else math.nan
    if returns.size < window:
        return math.nan, first200
    window_means = np.convolve(returns, np.ones(window) / window, mode="valid")
    reached = np.flatnonzero(window_means >= solved)
    avg100 = float(reached[0] + window) if reached.size else math.nan
    return avg100, first200


def _describe(values: np.ndarray) -> str:
    solved = values[np.isfinite(values)]
    share = f"{solved.size}/{values.size} seeds"
    if solved.size == 0:
        return f"{share} | – | – |"
    spread = f"{solved.min():.0f} – {solved.max():.0f}"
    if solved.size > 1:
        summary = stats.summarize(solved)
        return (
            f"{share} | {format_ci(summary, digits=0)} (sd {solved.std(ddof=1):.0f}) | {spread} |"
        )
    return f"{share} | {solved[0]:.0f} | {spread} |"


def run(out: Outputs, seeds: int, scale: str, progress: bool) -> None:
    """Train every seed at once, read its episodes to solve, draw the figures, write the summary.

    Writes ``per_seed.csv``; ``score_per_episode.png`` (score per episode and its moving
    averages over 10, 20 and 50 episodes, one panel per seed); ``episodes_to_solve.png``;
    ``summary.md`` (share solved, mean and spread of each reading).
    """
    config = BUDGETS[scale]
    result = out.train_run(
        "lunar_lander", lambda: jaxdqn.train(config, ENV_ID, seeds, progress=progress)
    )
    readings = np.array([episodes_to_solve(returns) for returns in _returns(result)])
    frame = _per_seed(result, readings)
    out.write_csv("per_seed.csv", frame)
    _draw_score_per_episode(out, result)
    fig, axes = plots.figure(6.4, 3.6)
    bars = {
        "mean of last 100 ≥ 200": frame["episodes_to_solve_avg100"].to_numpy(np.float64),
        "first episode ≥ 200": frame["episodes_to_solve_first200"].to_numpy(np.float64),
    }
    plot_seed_bars(axes[0, 0], result.seeds, bars, ylabel="episodes to solve")
    out.save_figure(fig, "episodes_to_solve.png")
    out.write_text("summary.md", _summary(config, scale, seeds, result, readings))


def _returns(result) -> list[np.ndarray]:
    """Each seed's finished episodes' returns."""
    return [result.episode_returns[s, :c] for s, c in enumerate(result.episode_counts)]


def _per_seed(result, readings: np.ndarray) -> pd.DataFrame:
    returns = _returns(result)
    return pd.DataFrame(
        {
            "seed": result.seeds,
            "episodes": result.episode_counts,
            "episodes_to_solve_avg100": readings[:, 0],
            "episodes_to_solve_first200": readings[:, 1],
            "best_return": [np.max(r) if r.size else np.nan for r in returns],
            "mean_last100": [np.mean(r[-WINDOW:]) if r.size else np.nan for r in returns],
            "diverged": result.diverged,
        }
    )


def _draw_score_per_episode(out: Outputs, result) -> None:
    """One panel per seed: the score of every episode and its moving averages."""
    seeds = result.num_seeds
    columns = min(5, seeds)
    rows = -(-seeds // columns)
    fig, axes = plots.figure(3.6, 2.6, ncols=columns, nrows=rows)
    returns = _returns(result)
    for s in range(rows * columns):
        ax = axes[s // columns, s % columns]
        if s >= seeds:
            ax.set_visible(False)
            continue
        episodes = np.arange(1, returns[s].size + 1)
        ax.plot(episodes, returns[s], color="0.75", lw=0.6, label="score")
        for window in (10, 20, 50):
            ax.plot(episodes, plots.moving_average(returns[s], window), lw=1, label=f"MA {window}")
        ax.axhline(SOLVED, color="k", ls="--", lw=0.7)
        ax.set_title(f"seed {int(result.seeds[s])}", fontsize=9)
        ax.grid(alpha=0.3)
        if s == 0:
            ax.legend(fontsize=6)
    fig.suptitle("LunarLander-v3: score per episode and moving averages (dashed: 200)")
    out.save_figure(fig, "score_per_episode.png")


def _summary(config: DQNConfig, scale: str, seeds: int, result, readings: np.ndarray) -> str:
    counts = result.episode_counts
    lines = [
        f"# LunarLander-v3 DQN: episodes to solve over {seeds} seeds ({scale} scale)",
        "",
        f"Config: `{config_changes(config)}` — the report's (docs/seed-systems.md §4), "
        "environments stepped by Gymnasium on the host, the learner jitted and vmapped over "
        "seeds.",
        f"{config.total_timesteps:,} environment steps per seed; "
        f"{int(counts.min())}–{int(counts.max())} episodes per seed; "
        f"{int(result.diverged.sum())} diverged; wall time {result.wall_time:.0f} s.",
        "",
        "| reading | solved | episodes to solve, mean [95% CI] | range |",
        "|---|---|---|---|",
        f"| mean of last 100 ≥ 200 | {_describe(readings[:, 0])}",
        f"| first episode ≥ 200 (the report's) | {_describe(readings[:, 1])}",
        "",
        "The report: seed 42 solved after 683 episodes; 10 of 10 seeds solved, mean 729.",
    ]
    if scale != "full":
        lines += [
            "",
            f"At the {scale} scale the run is far shorter than the ~700 episodes the report "
            "needed: this checks the pipeline, not the finding. Run `scale='full'`.",
        ]
    return "\n".join(lines) + "\n"
