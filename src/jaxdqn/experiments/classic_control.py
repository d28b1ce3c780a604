"""Classic control against CleanRL's published DQN table: ``presets.CLEANRL`` (every setting of
``cleanrl/dqn_jax.py``) on CartPole-v1, Acrobot-v1 and MountainCar-v0, the pure-JAX ports,
and on Gymnasium's own CartPole-v1 stepped on the host.

The measure is CleanRL's: the returns of the training episodes themselves (``episodic_return``,
ε-greedy down to 0.05), each seed's mean over its final ``FINAL_EPISODES`` episodes (the
default ``--last-n-episodes`` of CleanRL's ``cleanrl_utils/paper_plot.py``), as mean ± std over
seeds. CleanRL's table (``docs/rl-algorithms/dqn.md``) ran 3 seeds; whether jaxdqn's result
is consistent with it is decided by one rule, fixed before any full run: the difference of
the two means lies within two standard errors of the difference,
``2 √(s₁²/n₁ + s₂²/n₂)``, with CleanRL's ± read as the standard deviation over its 3 seeds.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, presets, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import config_changes, plot_seed_curves

DEFAULT_SEEDS = 16
FINAL_EPISODES = 10
#: Each arm: the environment jaxdqn trains on, and the CleanRL environment it answers.
ARMS: dict[str, tuple[str, str]] = {
    "cartpole": ("CartPole-v1", "CartPole-v1"),
    "acrobot": ("Acrobot-v1", "Acrobot-v1"),
    "mountaincar": ("MountainCar-v0", "MountainCar-v0"),
    "cartpole_gymnasium": ("gymnasium:CartPole-v1", "CartPole-v1"),
}
LABELS = {
    "cartpole": "CartPole-v1 (pure JAX)",
    "acrobot": "Acrobot-v1 (pure JAX)",
    "mountaincar": "MountainCar-v0 (pure JAX)",
    "cartpole_gymnasium": "CartPole-v1 (Gymnasium, on the host)",
}
#: CleanRL's table, ``docs/rl-algorithms/dqn.md`` (vwxyzjn/cleanrl fe8d8a0): mean ± std of
#: 3 seeds × 500k steps, ``dqn_jax.py`` and ``dqn.py``.
CLEANRL_TABLE: dict[str, dict[str, tuple[float, float]]] = {
    "CartPole-v1": {"dqn_jax.py": (498.38, 2.29), "dqn.py": (488.69, 16.11)},
    "Acrobot-v1": {"dqn_jax.py": (-88.89, 1.56), "dqn.py": (-91.54, 7.20)},
    "MountainCar-v0": {"dqn_jax.py": (-188.90, 11.78), "dqn.py": (-194.95, 8.48)},
}
CLEANRL_SEEDS = 3
STEPS = {"full": 500_000, "quick": 100_000, "tiny": 2_000}
#: Seeds of the host-stepped Gymnasium arm, at most: it steps Python environments.
HOST_SEEDS = {"full": 16, "quick": 4, "tiny": 2}
GRID_POINTS = 50


def arm_config(scale: str) -> DQNConfig:
    """``presets.CLEANRL`` at the scale's budget: ε decays over half the run, as CleanRL's."""
    config = presets.CLEANRL.replace(total_timesteps=STEPS[scale])
    if scale == "tiny":
        config = config.replace(learning_starts=500, buffer_size=2_000, seed_group_size=2)
    return config


def run(out: Outputs, seeds: int, scale: str, progress: bool) -> None:
    """Train every arm, then write ``per_seed.csv``, ``curves.csv``, ``learning_curves.png``
    and ``summary.md``."""
    config = arm_config(scale)
    results = {}
    for arm, (env, _) in ARMS.items():
        count = min(seeds, HOST_SEEDS[scale]) if env.startswith("gymnasium:") else seeds
        results[arm] = out.train_run(
            arm, lambda e=env, n=count: jaxdqn.train(config, e, n, progress=progress)
        )
    final = {arm: final_means(r) for arm, r in results.items()}
    _write_per_seed(out, results, final)
    grid = {arm: plots.returns_on_grid(r, num_points=GRID_POINTS) for arm, r in results.items()}
    _write_curves(out, grid)
    _draw_curves(out, grid)
    out.write_text("summary.md", _summary(scale, config, results, final))


def final_means(result, episodes: int = FINAL_EPISODES) -> np.ndarray:
    """Each seed's mean return over its final ``episodes`` training episodes, ``[S]``."""
    return np.array(
        [
            np.mean(result.episode_returns[s, max(0, c - episodes) : c]) if c else np.nan
            for s, c in enumerate(result.episode_counts)
        ]
    )


def consistent(values: np.ndarray, mean: float, std: float, n: int = CLEANRL_SEEDS) -> tuple:
    """``(difference, bound, consistent)``: jaxdqn's mean minus CleanRL's, two standard errors
    of that difference, and whether the difference lies within them."""
    values = np.asarray(values, np.float64)
    difference = float(values.mean() - mean)
    bound = 2 * math.sqrt(values.var(ddof=1) / values.size + std**2 / n)
    return difference, bound, abs(difference) <= bound


def _write_per_seed(out: Outputs, results: dict, final: dict) -> None:
    rows = [
        pd.DataFrame(
            {
                "arm": arm,
                "env": ARMS[arm][0],
                "seed": r.seeds,
                f"final_{FINAL_EPISODES}_episodes_mean": final[arm],
                "train_episodes": r.episode_counts,
                "diverged": r.diverged,
                "wall_time_s": r.wall_time,
            }
        )
        for arm, r in results.items()
    ]
    out.write_csv("per_seed.csv", pd.concat(rows, ignore_index=True))


def _write_curves(out: Outputs, grid: dict) -> None:
    frames = []
    for arm, (steps, curves) in grid.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # bins where no episode ended
            mean, low, high = plots.mean_and_interval(curves)
        frames.append(
            pd.DataFrame(
                {"arm": arm, "step": steps, "mean": mean, "ci95_low": low, "ci95_high": high}
            )
        )
    out.write_csv("curves.csv", pd.concat(frames, ignore_index=True))


def _draw_curves(out: Outputs, grid: dict) -> None:
    envs = list(CLEANRL_TABLE)
    fig, axes = plots.figure(5.0, 3.6, ncols=len(envs))
    for ax, env in zip(axes[0], envs, strict=True):
        arms = [a for a in ARMS if ARMS[a][1] == env]
        curves = {LABELS[a]: grid[a][1] for a in arms}
        plot_seed_curves(ax, grid[arms[0]][0], curves, xlabel="steps", ylabel="episode return")
        mean, std = CLEANRL_TABLE[env]["dqn_jax.py"]
        ax.axhline(mean, color="k", ls="--", lw=1, label="CleanRL dqn_jax.py, final")
        ax.axhspan(mean - std, mean + std, color="k", alpha=0.08)
        ax.set_title(env)
        ax.legend(fontsize=7)
    fig.suptitle("training episodes' return, mean over seeds, 95% bootstrap interval")
    out.save_figure(fig, "learning_curves.png")


def _summary(scale: str, config: DQNConfig, results: dict, final: dict) -> str:
    """The table against CleanRL's, and what differs."""
    lines = [
        f"# Classic control against CleanRL's DQN table ({scale} scale)",
        "",
        f"`presets.CLEANRL` at {config.total_timesteps:,} steps per seed: "
        f"`{config_changes(config)}`. The measure: each seed's mean return over its final "
        f"{FINAL_EPISODES} training episodes; CleanRL's table is mean ± std over "
        f"{CLEANRL_SEEDS} seeds × 500,000 steps.",
        "",
        "| arm | seeds | jaxdqn mean ± std | 95% CI of the mean | CleanRL `dqn_jax.py` | "
        "difference | 2 SE | consistent |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for arm in results:
        values = final[arm]
        mean, std = CLEANRL_TABLE[ARMS[arm][1]]["dqn_jax.py"]
        difference, bound, ok = consistent(values, mean, std)
        low, high = stats.bootstrap_mean_ci(values)
        interval = f"[{low:.2f}, {high:.2f}]" if values.size >= 5 else "(under 5 seeds)"
        verdict = ("yes" if ok else "no") if scale == "full" else "not compared"
        lines.append(
            f"| {LABELS[arm]} | {values.size} | {values.mean():.2f} ± {values.std(ddof=1):.2f} "
            f"| {interval} | {mean:.2f} ± {std:.2f} | {difference:+.2f} | {bound:.2f} | "
            f"{verdict} |"
        )
    lines += ["", _scale_note(scale), "", *_notes(results)]
    return "\n".join(lines) + "\n"


def _scale_note(scale: str) -> str:
    if scale == "full":
        return (
            "Full scale is CleanRL's budget and settings; the rule for consistency (the "
            "module's docstring) was fixed before the run."
        )
    return (
        f"{scale.capitalize()} scale runs a fraction of CleanRL's 500,000 steps (ε still "
        "decays over half the run): it shows the pipeline, and is not compared with the table "
        "in any finding."
    )


def _notes(results: dict) -> list[str]:
    walls = ", ".join(f"{LABELS[a]} {float(np.max(r.wall_time)):.0f} s" for a, r in results.items())
    return [
        "Shared with CleanRL's runs: jaxdqn bootstraps through a time-limit truncation, "
        "as CleanRL's `dqn_jax.py` does (it stores `terminations` as the done flag and the "
        "real final observation of a truncated episode); both buffers sample with "
        "replacement (CleanRL's `cleanrl_utils.buffers.ReplayBuffer`, SB3's).",
        "",
        f"Wall time, all seeds of an arm together: {walls}. Files: `per_seed.csv`, `curves.csv`, "
        "`learning_curves.png`.",
    ]
