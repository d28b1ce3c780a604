"""Acrobot with DQN, Boltzmann against ε-greedy exploration (``docs/seed-systems.md`` §5): the
course paper trains one Keras-RL DQN with a Boltzmann policy (softmax over Q) and shows the
score per episode becoming less negative; here both explorations run over the same seeds on
the pure-JAX ``Acrobot-v1`` with every other hyperparameter equal (the RL Zoo's Acrobot DQN,
with two hidden layers of 64 as in the paper's MLP), and each seed is scored by the mean
return of its last 10 training episodes (the paper's measure, under each method's own
exploration) and by its greedy return over 10 evaluation episodes."""

from __future__ import annotations

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import (
    config_changes,
    format_ci,
    greedy_policy,
    make_evaluator,
    mean_difference_ci,
    plot_seed_curves,
    plot_step_curves,
)

DEFAULT_SEEDS = 16
ENV_ID = "Acrobot-v1"
EVAL_EPISODES = 10
FINAL_EPISODES = 10

_BASE = DQNConfig(
    total_timesteps=100_000,
    learning_rate=6.3e-4,
    buffer_size=50_000,
    learning_starts=1_000,
    batch_size=128,
    target_update_interval=250,
    train_freq=4,
    gradient_steps=1,
    exploration_fraction=0.12,
    exploration_final_eps=0.1,
    net_arch=(64, 64),
)
#: ``full`` is this project's budget (the paper gives none), taken from the RL Zoo's Acrobot
#: budget (100,000 steps).
BUDGETS: dict[str, DQNConfig] = {
    "full": _BASE,
    "quick": _BASE.replace(total_timesteps=40_000),
    "tiny": _BASE.replace(
        total_timesteps=1_500, buffer_size=1_500, learning_starts=200, seed_group_size=2
    ),
}
#: The two arms: Keras-RL's BoltzmannQPolicy (τ = 1) and SB3's linear ε schedule.
METHODS: dict[str, dict] = {
    "boltzmann": {"exploration": "boltzmann", "temperature": 1.0},
    "epsilon_greedy": {"exploration": "linear"},
}
LABELS = {"boltzmann": "Boltzmann (τ = 1)", "epsilon_greedy": "ε-greedy (1 → 0.1)"}


def final_returns(result, episodes: int = FINAL_EPISODES) -> np.ndarray:
    """Mean return of each seed's last ``episodes`` finished training episodes, ``[S]``."""
    counts = result.episode_counts
    return np.array(
        [
            np.mean(result.episode_returns[s, max(0, c - episodes) : c]) if c else np.nan
            for s, c in enumerate(counts)
        ]
    )


def performance_profile(scores: np.ndarray, thresholds: np.ndarray, resamples: int = 2000):
    """Fraction of seeds scoring above each threshold, with a 95% bootstrap band over seeds."""
    scores = np.asarray(scores, np.float64)
    fraction = (scores[:, None] > thresholds[None]).mean(axis=0)
    rng = np.random.default_rng(0)
    picks = scores[rng.integers(0, scores.size, (resamples, scores.size))]
    boots = (picks[..., None] > thresholds).mean(axis=1)
    low, high = np.quantile(boots, [0.025, 0.975], axis=0)
    return fraction, low, high


def run(out: Outputs, seeds: int, scale: str, progress: bool) -> None:
    """Train both explorations, score every seed both ways, draw the figures, write the summary.

    Writes ``per_seed.csv``; ``score_per_episode.png`` (moving averages over 10 and 50
    episodes, mean over seeds with 95% intervals); ``learning_curve.png`` (return against
    environment steps); ``performance_profile.png``; ``summary.md``.
    """
    base = BUDGETS[scale]
    results = _train_methods(out, base, seeds, progress)
    final = {m: final_returns(r) for m, r in results.items()}
    greedy = _greedy_returns(results)
    _write_per_seed(out, results, final, greedy)
    # Score per episode up to the episode every seed reached.
    shortest = int(min(r.episode_counts.min() for r in results.values()))
    _draw_score_per_episode(out, results, shortest)
    _draw_learning_curve(out, results)
    _draw_performance_profiles(out, final, greedy)
    out.write_text("summary.md", _summary(scale, seeds, base, results, final, greedy, shortest))


def _train_methods(out: Outputs, base: DQNConfig, seeds: int, progress: bool) -> dict:
    """``{method: TrainResult}``: ``base`` with each of ``METHODS``' explorations."""
    results = {}
    for method, changes in METHODS.items():
        config = base.replace(**changes)
        results[method] = out.train_run(
            method, lambda c=config: jaxdqn.train(c, ENV_ID, seeds, progress=progress)
        )
    return results


def _greedy_returns(results: dict) -> dict[str, np.ndarray]:
    """``jaxdqn.evaluate``'s measure, ``{method: [S]}``: the mean greedy return over
    ``EVAL_EPISODES`` episodes, which compares the learned Q-functions alone."""
    # Both arms share the network, so one compilation.
    env = jaxdqn.make(ENV_ID)
    evaluate = make_evaluator(*env, greedy_policy(results["boltzmann"], env), EVAL_EPISODES)
    return {m: evaluate(r).mean(axis=1) for m, r in results.items()}


def _write_per_seed(out: Outputs, results: dict, final: dict, greedy: dict) -> None:
    rows = [
        pd.DataFrame(
            {
                "exploration": method,
                "seed": result.seeds,
                "final_train_return": final[method],
                "greedy_eval_return": greedy[method],
                "train_episodes": result.episode_counts,
                "diverged": result.diverged,
            }
        )
        for method, result in results.items()
    ]
    out.write_csv("per_seed.csv", pd.concat(rows, ignore_index=True))


def _draw_score_per_episode(out: Outputs, results: dict, shortest: int) -> None:
    """The paper's figure: score per episode, as moving averages over 10 and 50 episodes."""
    fig, axes = plots.figure(6.0, 4.0, ncols=2)
    for ax, window in zip(axes[0], (10, 50), strict=True):
        curves = {
            LABELS[m]: plots.moving_average(plots.returns_by_episode(r, shortest), window)
            for m, r in results.items()
        }
        plot_seed_curves(ax, np.arange(1, shortest + 1), curves, xlabel="episode", ylabel="score")
        ax.set_title(f"moving average over {window} episodes")
    fig.suptitle("Acrobot-v1: score per episode, mean over seeds, 95% bootstrap interval")
    out.save_figure(fig, "score_per_episode.png")


def _draw_learning_curve(out: Outputs, results: dict) -> None:
    fig, axes = plots.figure()
    grid = {m: plots.returns_on_grid(r, num_points=50) for m, r in results.items()}
    plot_step_curves(axes[0, 0], grid, LABELS, ylabel="return")
    axes[0, 0].set_title("Acrobot-v1: training return against steps")
    out.save_figure(fig, "learning_curve.png")


def _draw_performance_profiles(out: Outputs, final: dict, greedy: dict) -> None:
    thresholds = np.linspace(-500, 0, 101)
    fig, axes = plots.figure(9.0, 3.6, ncols=2)
    measures = (("last 10 training episodes", final), ("greedy evaluation", greedy))
    for ax, (name, scores) in zip(axes[0], measures, strict=True):
        for method, values in scores.items():
            fraction, low, high = performance_profile(values, thresholds)
            (line,) = ax.step(thresholds, fraction, where="post", label=LABELS[method])
            ax.fill_between(thresholds, low, high, step="post", color=line.get_color(), alpha=0.2)
        ax.set_xlabel("score τ")
        ax.set_ylabel("fraction of seeds with score > τ")
        ax.set_title(f"performance profile: {name}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    out.save_figure(fig, "performance_profile.png")


def _summary(scale, seeds, base, results, final, greedy, shortest) -> str:
    summaries = {
        (kind, m): stats.summarize(values[m])
        for kind, values in (("final", final), ("greedy", greedy))
        for m in METHODS
    }
    differences = {
        kind: mean_difference_ci(values["boltzmann"], values["epsilon_greedy"])
        for kind, values in (("final", final), ("greedy", greedy))
    }
    lines = [
        f"# Acrobot-v1: Boltzmann vs ε-greedy DQN ({scale} scale, {seeds} seeds each)",
        "",
        f"Shared config: `{config_changes(base)}`. Boltzmann: softmax over Q / 1 (Keras-RL's "
        "BoltzmannQPolicy); ε-greedy: SB3's linear schedule 1 → 0.1 over 12% of the run.",
        "",
        "| exploration | measure | mean [95% CI] | median [95% CI] | IQM [95% CI] | "
        "IQR | diverged |",
        "|---|---|---|---|---|---|---|",
    ]
    for (kind, method), summary in summaries.items():
        measure = (
            f"last {FINAL_EPISODES} training episodes"
            if kind == "final"
            else f"greedy, {EVAL_EPISODES} episodes"
        )
        lines.append(
            f"| {LABELS[method]} | {measure} | {format_ci(summary)} | "
            f"{format_ci(summary, 'median')} | {format_ci(summary, 'iqm')} | "
            f"{summary['q25']:.1f} – {summary['q75']:.1f} | "
            f"{int(np.sum(results[method].diverged))} |"
        )
    lines += [
        "",
        "Difference of means, Boltzmann − ε-greedy, 95% bootstrap interval (seeds resampled "
        "within each arm):",
        "",
    ]
    for kind, (difference, low, high) in differences.items():
        name = "last 10 training episodes" if kind == "final" else "greedy evaluation"
        lines.append(f"- {name}: {difference:+.1f} [{low:+.1f}, {high:+.1f}]")
    lines += ["", "## Finding", "", _finding(summaries, differences, results, shortest)]
    lines += [
        "",
        "Figures: `score_per_episode.png`, `learning_curve.png`, `performance_profile.png`; "
        "per-seed numbers `per_seed.csv`.",
    ]
    return "\n".join(lines) + "\n"


def _finding(summaries, differences, results, shortest: int) -> str:
    boltzmann = summaries[("final", "boltzmann")]
    epsilon = summaries[("final", "epsilon_greedy")]
    difference, low, high = differences["final"]
    first = {m: float(np.nanmean(plots.returns_by_episode(r, 10))) for m, r in results.items()}
    if np.isfinite(low) and (low > 0 or high < 0):
        better = "Boltzmann" if difference > 0 else "ε-greedy"
        comparison = (
            f"{better} is ahead: the interval of the difference, [{low:+.1f}, {high:+.1f}], "
            "excludes 0"
        )
    else:
        comparison = (
            f"the two are not distinguishable at this number of seeds: the difference "
            f"{difference:+.1f} has the interval [{low:+.1f}, {high:+.1f}], which contains 0"
        )
    learned = all(
        summaries[("final", m)]["mean"] > first[m] + 50 for m in ("boltzmann", "epsilon_greedy")
    )
    trend = (
        "Both learn: the score per episode becomes less negative, as in the paper"
        if learned
        else "At this budget the score per episode does not clearly rise for both methods"
    )
    greedy_difference = differences["greedy"]
    explanation = ""
    if (
        np.isfinite(low)
        and high < 0
        and np.isfinite(greedy_difference[1])
        and greedy_difference[1] <= 0 <= greedy_difference[2]
    ):
        explanation = (
            " Greedy evaluation of the same networks does not separate the two, so the "
            "training gap points to the behaviour policy rather than to what was learned: "
            "softmax(Q / 1) keeps taking non-greedy torques whenever the actions' Q-values lie "
            "within a few units of each other (a likely reading, not measured here)."
        )
    return (
        f"{trend} (mean of the first 10 episodes: Boltzmann {first['boltzmann']:.1f}, "
        f"ε-greedy {first['epsilon_greedy']:.1f}; of the last 10: Boltzmann "
        f"{boltzmann['mean']:.1f}, ε-greedy {epsilon['mean']:.1f}; the worst possible is "
        f"-500). On the final training score {comparison}. Greedy evaluation: Boltzmann "
        f"{summaries[('greedy', 'boltzmann')]['mean']:.1f}, ε-greedy "
        f"{summaries[('greedy', 'epsilon_greedy')]['mean']:.1f} (difference "
        f"{differences['greedy'][0]:+.1f} [{differences['greedy'][1]:+.1f}, "
        f"{differences['greedy'][2]:+.1f}]).{explanation} Every seed finished at least {shortest} "
        "episodes."
    )
