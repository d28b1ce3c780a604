"""The lecture's questions 3 and 4 (``docs/seed-systems.md`` §1): which needs more training
samples on the maze, randomizing the start or randomizing the goal? Three settings of
``Maze-v0`` (default layout: ``fixed`` from S to G, ``random_start`` and ``random_goal``, each
drawn every episode) are each learned by tabular Q-learning (the lecture's learner) and by DQN
on the raw observation, over many seeds; the measure is the number of episodes until the
greedy policy reaches the goal from every start, or for every goal, the setting can draw."""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import jax
import numpy as np

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.config import DQNConfig
from jaxdqn.envs import make
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.tabular import analysis as maze_analysis
from jaxdqn.tabular import qlearning as tabular
from jaxdqn.tabular.qlearning import QLearningConfig, TabularResult

DEFAULT_SEEDS = 32
SETTINGS: dict[str, dict[str, bool]] = {
    "fixed": {},
    "random_start": {"random_start": True},
    "random_goal": {"random_goal": True},
}
#: Tabular Q-learning over a table indexed by (agent cell, goal cell). The lecture's own α, γ,
#: ε are not in the document; α = 0.5 suits a deterministic maze (α = 0.1 needs several times
#: more episodes), γ = 0.9, constant ε = 0.1.
TABULAR = QLearningConfig(alpha=0.5, gamma=0.9, epsilon_schedule="constant", epsilon=0.1)


@dataclasses.dataclass(frozen=True)
class Scale:
    episodes: int  # tabular episodes per seed
    history_every: int  # tabular episodes between recorded tables
    dqn_steps: int  # DQN environment steps per seed
    dqn_group: int = 8  # DQNConfig.seed_group_size


#: "full" is the lecture's 10000 episodes for the table and, for DQN, the same budget in
#: steps, 10000 × 40 = 400k (the most steps 10000 episodes can take); "quick" is 4000 episodes
#: (enough for the table to solve every goal in most seeds) and 40k DQN steps; "tiny" is
#: seconds, for the tests.
SCALES = {
    "tiny": Scale(episodes=60, history_every=20, dqn_steps=2_000, dqn_group=2),
    "quick": Scale(episodes=4_000, history_every=50, dqn_steps=40_000),
    "full": Scale(episodes=10_000, history_every=100, dqn_steps=400_000),
}


def dqn_config(steps: int, seed_group_size: int = 8) -> DQNConfig:
    """DQN on the raw four-number observation ``(x, y, goal_x, goal_y)``: a 64-64 MLP, Adam
    1e-3, γ = 0.9 like the table, 4 environment copies per seed, an update every step on
    batches of 64 from a 50k buffer, a hard target copy every 500 steps, ε linear from 1 to
    0.05 over half the run."""
    return DQNConfig(
        seed_group_size=seed_group_size,
        total_timesteps=steps,
        num_envs=4,
        learning_rate=1e-3,
        buffer_size=min(50_000, steps),
        learning_starts=min(1_000, steps // 4),
        batch_size=64,
        train_freq=1,
        target_update_interval=500,
        gamma=0.9,
        exploration_fraction=0.5,
        exploration_final_eps=0.05,
        net_arch=(64, 64),
        random_warmup=False,  # ε-greedy from the first step, as the lecture's loop acts
    )


def _log(progress: bool, text: str) -> None:
    if progress:
        print(f"maze-random-goal: {text}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# Measurements
# --------------------------------------------------------------------------------------------


def all_observations(env) -> np.ndarray:
    """``float32 [F, F, 4]``: the observation ``(x, y, goal_x, goal_y)`` of every (cell, goal)."""
    n = env.num_free_cells
    cells = env.free_cells.astype(np.float32)
    agent = np.broadcast_to(cells[:, None, :], (n, n, 2))
    goal = np.broadcast_to(cells[None, :, :], (n, n, 2))
    return np.concatenate([agent, goal], axis=-1)


def iqm_along(values: np.ndarray, axis: int | None = None) -> np.ndarray:
    """The interquartile mean (``stats.iqm``'s definition) along ``axis``."""
    from scipy import stats as scipy_stats

    values = np.asarray(values, np.float64)
    if axis is None:
        return scipy_stats.trim_mean(values.ravel(), 0.25)
    return scipy_stats.trim_mean(values, 0.25, axis=axis)


def ratio_interval(
    numerator: np.ndarray, denominator: np.ndarray, statistic, resamples: int = 2000
) -> tuple[float, float, float]:
    """``statistic(numerator) / statistic(denominator)`` and its 95% bootstrap interval,
    resampling the seeds of each setting independently (the settings' runs are independent).
    ``statistic(x, axis=...)`` must reduce along ``axis`` (``np.mean``, ``iqm_along``)."""
    rng = np.random.default_rng(0)
    numerator = np.asarray(numerator, np.float64)
    denominator = np.asarray(denominator, np.float64)
    point = statistic(numerator) / statistic(denominator)
    if numerator.size < 2 or denominator.size < 2:
        return float(point), float("nan"), float("nan")
    top = statistic(rng.choice(numerator, (resamples, numerator.size)), axis=1)
    bottom = statistic(rng.choice(denominator, (resamples, denominator.size)), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        low, high = np.quantile(top / bottom, [0.025, 0.975])
    return float(point), float(low), float(high)


# --------------------------------------------------------------------------------------------
# Pictures
# --------------------------------------------------------------------------------------------


def _label(frame: np.ndarray, text: str, height: int = 14) -> np.ndarray:
    """``frame`` with a white strip on top holding ``text``."""
    from PIL import Image, ImageDraw

    image = Image.new("RGB", (frame.shape[1], frame.shape[0] + height), (255, 255, 255))
    image.paste(Image.fromarray(np.asarray(frame, np.uint8)), (0, height))
    ImageDraw.Draw(image).text((2, 1), text, fill=(0, 0, 0))
    return np.asarray(image)


_RENDERERS: dict[tuple, Any] = {}


def _renderer(env):
    """``(states [T], params) -> uint8 [T, H, W, 3]``, compiled once per layout."""
    key = (env.layout, env.cell_px)
    if key not in _RENDERERS:
        _RENDERERS[key] = jax.jit(jax.vmap(env.render, in_axes=(0, None)))
    return _RENDERERS[key]


def trajectory_frames(env, params, result: TabularResult, stages: dict[str, int]) -> list:
    """Rendered ε-greedy episodes of seed 0's table at each ``stages`` history index, all
    from the same reset (the same start and goal), each held a few frames at its end."""
    render = _renderer(env)
    key = jax.random.key(12345)
    frames = []
    for name, index in stages.items():
        episode = int(result.history_episodes[index])
        states, length = maze_analysis.rollout(
            env, params, result.q_history[0, index], key, result.config.epsilon
        )
        images = np.asarray(render(states, jax.tree.map(np.asarray, params)))[: length + 1]
        text = f"{name}: episode {episode}, {length} steps"
        frames += [_label(image, text) for image in images]
        frames += [frames[-1]] * 5
    return frames


def value_frames(env, result: TabularResult, goal_cell: int, cell_px: int = 16) -> list:
    """State-value heat maps ``max_a Q(cell, goal, a)`` of seed 0, one per history table."""
    import matplotlib

    values = maze_analysis.state_values(result.q_history[0], goal_cell)  # [H, F]
    grid = maze_analysis.values_on_grid(env, values)  # [H, height, width]
    low, high = np.nanmin(grid), np.nanmax(grid)
    scaled = (grid - low) / (high - low) if high > low else np.zeros_like(grid)
    colours = matplotlib.colormaps["viridis"](np.nan_to_num(scaled))[..., :3]
    colours[np.isnan(grid)] = (0.2, 0.2, 0.24)
    gx, gy = env.free_cells[goal_cell]
    frames = []
    for index, episode in enumerate(result.history_episodes):
        image = (colours[index] * 255).astype(np.uint8)
        image = np.repeat(np.repeat(image, cell_px, 0), cell_px, 1)
        border = slice(gy * cell_px, (gy + 1) * cell_px), slice(gx * cell_px, (gx + 1) * cell_px)
        patch = image[border]
        patch[[0, -1], :] = (255, 60, 60)
        patch[:, [0, -1]] = (255, 60, 60)
        frames.append(_label(image, f"episode {int(episode)}  V in [{low:.1f}, {high:.1f}]"))
    return frames


# --------------------------------------------------------------------------------------------
# The experiment
# --------------------------------------------------------------------------------------------


def _train_tabular(out: Outputs, name: str, config, env_pair, seeds: int) -> TabularResult:
    path = out.dir / "runs" / f"{name}.npz"
    if path.exists():
        return TabularResult.load(path)
    result = tabular.train_tabular(config, env_pair, seeds)
    result.save(out.path(f"runs/{name}.npz"))
    return result


def run(out: Outputs, seeds: int, scale: str, progress: bool = True) -> None:
    """Both learners on the three settings, then the figures and the summary.

    Writes ``metrics.csv`` (one row per learner, setting and seed), ``tabular_<setting>.npz``,
    ``trajectories_tabular_<setting>.gif``, ``state_values_<setting>.gif``,
    ``learning_curves.png``, ``greedy_success.png``, ``dqn_state_values.png``,
    ``summary.json`` and ``summary.md``; the trained runs go to ``runs/``.
    """
    import pandas as pd

    budget = SCALES[scale]
    config = TABULAR.replace(episodes=budget.episodes, history_every=budget.history_every)
    dqn = dqn_config(budget.dqn_steps, budget.dqn_group)
    rows: list[dict[str, Any]] = []
    tab_results: dict[str, TabularResult] = {}
    tab_success: dict[str, np.ndarray] = {}  # bool [S, H, P]
    dqn_curves: dict[str, np.ndarray] = {}
    dqn_values: dict[str, np.ndarray] = {}
    envs = {}
    for setting, flags in SETTINGS.items():
        env, params = envs[setting] = make("Maze-v0", **flags)
        _log(progress, f"{setting}: tabular Q-learning, {seeds} seeds × {config.episodes} episodes")
        result = _train_tabular(out, f"tabular_{setting}", config, (env, params), seeds)
        tab_results[setting] = result
        tab_success[setting] = _tabular_measures(out, setting, env, params, config, result, rows)
        _log(progress, f"{setting}: DQN, {seeds} seeds × {dqn.total_timesteps:,} steps")
        dqn_result = out.train_run(
            f"dqn_{setting}",
            lambda env=env, params=params: _train_dqn(dqn, env, params, seeds, progress),
        )
        dqn_curves[setting], dqn_values[setting] = _dqn_measures(
            setting, env, params, dqn, dqn_result, rows
        )

    metrics = pd.DataFrame(rows)
    out.write_csv("metrics.csv", metrics)
    _figures(out, config, tab_results, tab_success, dqn_curves, dqn_values, envs)
    summary = _summary(metrics, config, dqn, seeds, scale)
    out.write_json("summary.json", summary["numbers"])
    out.write_text("summary.md", summary["text"])


def _goal_cell(env) -> int:
    """The free-cell index of the layout's goal ``G``."""
    return int(env.cell_index_map[env.goal_cell[1], env.goal_cell[0]])


def _tabular_measures(out: Outputs, setting: str, env, params, config, result, rows: list):
    """Greedy success of every recorded table, ``bool [S, H, P]``; appends the setting's
    metrics rows and writes its ``.npz`` and its two GIFs."""
    goal_cell = _goal_cell(env)
    history_success = maze_analysis.greedy_success(result, (env, params), over_history=True)
    # Success is the lecture's "can the final trajectory reach the goal", made exact: the
    # greedy policy reaches the goal within 40 steps from every start the setting can draw
    # (random start) or for every goal it can draw (random goal), checked after every episode.
    to_success = result.episodes_to_solve()
    steps_to_success = result.steps_to_solve()
    final_success = history_success[:, -1].mean(axis=-1)
    tail = max(1, config.episodes // 10)
    for i, seed in enumerate(result.seeds):
        rows.append(
            {
                "learner": "tabular",
                "setting": setting,
                "seed": int(seed),
                "episodes_to_success": to_success[i],
                "env_steps_to_success": steps_to_success[i],
                "solved_within_budget": bool(np.isfinite(to_success[i])),
                "final_success_fraction": float(final_success[i]),
                "mean_return_last_10pct": float(result.episode_returns[i, -tail:].mean()),
                "goal_rate_last_10pct": float(result.episode_reached_goal[i, -tail:].mean()),
                "episodes": config.episodes,
                "env_steps": int(result.episode_lengths[i].sum()),
            }
        )
    out.write_npz(
        f"tabular_{setting}.npz",
        episode_returns=result.episode_returns,
        episode_lengths=result.episode_lengths,
        history_episodes=result.history_episodes,
        history_success_fraction=history_success.mean(axis=-1),
        history_state_values_goal_G=maze_analysis.state_values(result.q_history, goal_cell),
        episodes_to_success=to_success,
        env_steps_to_success=steps_to_success,
    )
    stages = {"early": 1, "middle": config.num_history // 2, "final": config.num_history - 1}
    frames = trajectory_frames(env, params, result, stages)
    out.save_gif(frames, f"trajectories_tabular_{setting}.gif", fps=8)
    out.save_gif(value_frames(env, result, goal_cell), f"state_values_{setting}.gif", fps=8)
    return history_success


def _dqn_measures(setting: str, env, params, dqn: DQNConfig, dqn_result, rows: list):
    """``(returns by episode [S, E], max_a Q for goal G [S, F])`` of the final networks;
    appends the setting's metrics rows (success read from ``jaxdqn.q_values`` on every
    (cell, goal) observation)."""
    n = env.num_free_cells
    q = jaxdqn.q_values(dqn_result, all_observations(env).reshape(-1, 4), (env, params))
    q = q.reshape(dqn_result.num_seeds, n, n, 4)
    dqn_final = maze_analysis.greedy_success_of_tables(env, params, q)  # [S, P]
    counts = dqn_result.episode_counts
    for i, seed in enumerate(dqn_result.seeds):
        returns = dqn_result.episode_returns[i, : counts[i]]
        rows.append(
            {
                "learner": "dqn",
                "setting": setting,
                "seed": int(seed),
                "episodes_to_success": np.nan,
                "env_steps_to_success": np.nan,
                "solved_within_budget": bool(dqn_final[i].all()),
                "final_success_fraction": float(dqn_final[i].mean()),
                "mean_return_last_10pct": float(returns[-max(1, len(returns) // 10) :].mean()),
                "goal_rate_last_10pct": np.nan,
                "episodes": int(counts[i]),
                "env_steps": dqn.total_timesteps,
            }
        )
    curves = plots.returns_by_episode(dqn_result, int(counts.min()))
    return curves, q[:, :, _goal_cell(env)].max(axis=-1)


def _train_dqn(config: DQNConfig, env, params, seeds: int, progress: bool):
    return jaxdqn.train(config, (env, params), seeds=seeds, progress=progress)


def _figures(out, config, tab_results, tab_success, dqn_curves, dqn_values, envs) -> None:
    _draw_learning_curves(out, config, tab_results, dqn_curves)
    _draw_greedy_success(out, tab_results, tab_success)
    _draw_dqn_values(out, dqn_values, envs)


def _draw_learning_curves(out: Outputs, config, tab_results: dict, dqn_curves: dict) -> None:
    window = max(1, config.episodes // 50)
    fig, axes = plots.figure(ncols=2)
    curves = {
        name: plots.moving_average(result.episode_returns, window)
        for name, result in tab_results.items()
    }
    plots.plot_curves(
        axes[0, 0],
        np.arange(1, config.episodes + 1),
        curves,
        xlabel="episode",
        ylabel=f"return (moving average over {window})",
    )
    axes[0, 0].set_title("tabular Q-learning")
    width = min(c.shape[1] for c in dqn_curves.values())
    dqn_window = max(1, width // 50)
    plots.plot_curves(
        axes[0, 1],
        np.arange(1, width + 1),
        {k: plots.moving_average(v[:, :width], dqn_window) for k, v in dqn_curves.items()},
        xlabel="episode",
        ylabel=f"return (moving average over {dqn_window})",
    )
    axes[0, 1].set_title("DQN")
    out.save_figure(fig, "learning_curves.png")


def _draw_greedy_success(out: Outputs, tab_results: dict, tab_success: dict) -> None:
    fig, axes = plots.figure()
    any_result = next(iter(tab_results.values()))
    plots.plot_curves(
        axes[0, 0],
        any_result.history_episodes,
        {name: s.mean(axis=-1) for name, s in tab_success.items()},
        xlabel="episode",
        ylabel="fraction of starts / goals solved by the greedy policy",
    )
    axes[0, 0].set_title("tabular Q-learning: greedy success")
    out.save_figure(fig, "greedy_success.png")


def _draw_dqn_values(out: Outputs, dqn_values: dict, envs: dict) -> None:
    fig, axes = plots.figure(width=4.0, ncols=len(dqn_values))
    for ax, (name, values) in zip(axes[0], dqn_values.items(), strict=True):
        env = envs[name][0]
        grid = maze_analysis.values_on_grid(env, values.mean(axis=0))
        image = ax.imshow(grid, cmap="viridis")
        gx, gy = env.goal_cell
        ax.scatter([gx], [gy], marker="s", facecolors="none", edgecolors="red", s=120)
        ax.set_title(f"DQN {name}: mean max_a Q, goal G")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, fraction=0.046)
    out.save_figure(fig, "dqn_state_values.png")


def _fmt(value: float, digits: int = 0) -> str:
    return "nan" if not np.isfinite(value) else f"{value:,.{digits}f}"


def _summary(metrics, config: QLearningConfig, dqn: DQNConfig, seeds: int, scale: str) -> dict:
    """``{"numbers": summary.json's content, "text": summary.md}``."""
    numbers: dict[str, Any] = {
        "scale": scale,
        "seeds": seeds,
        "tabular_config": config.to_dict(),
        "dqn_config": dqn.to_dict(),
    }
    table = metrics[metrics.learner == "tabular"]
    tabular_lines, numbers["tabular"], censored = _tabular_table(table, "episodes_to_success")
    step_lines, numbers["tabular_env_steps"], censored_steps = _tabular_table(
        table, "env_steps_to_success"
    )
    mean_ratio = ratio_interval(censored["random_goal"], censored["random_start"], np.mean)
    iqm_ratio = ratio_interval(censored["random_goal"], censored["random_start"], iqm_along)
    steps_ratio = ratio_interval(
        censored_steps["random_goal"], censored_steps["random_start"], np.mean
    )
    numbers["ratio_random_goal_over_random_start"] = {
        "mean": mean_ratio,
        "iqm": iqm_ratio,
        "mean_env_steps": steps_ratio,
    }
    goal_unsolved = int(
        (
            ~np.isfinite(
                table[table.setting == "random_goal"].episodes_to_success.to_numpy(np.float64)
            )
        ).sum()
    )
    dqn_lines, numbers["dqn"] = _dqn_table(metrics[metrics.learner == "dqn"])
    lines = [
        "# Maze: random start vs random goal (lecture Exercise 1, questions 3 and 4)",
        "",
        f"Scale `{scale}`: {seeds} seeds per setting; tabular Q-learning for "
        f"{config.episodes:,} episodes (α={config.alpha}, γ={config.gamma}, ε={config.epsilon}), "
        "greedy policy checked after every episode; DQN for "
        f"{dqn.total_timesteps:,} environment steps.",
        "",
        "Episodes until the greedy policy reaches the goal from every start (random start) "
        "or for every goal (random goal); a seed that never does is counted at the budget "
        f"({config.episodes:,} episodes, or the steps it took), so its setting's numbers are "
        "lower bounds.",
        "",
        *tabular_lines,
        "",
        "The same in environment steps (the lecture's samples: every step of every episode "
        "until then):",
        "",
        *step_lines,
        "",
        _verdict(mean_ratio, iqm_ratio, steps_ratio, goal_unsolved)
        + ". The lecture's answer is the same: with a random goal the table is "
        "indexed by (position, goal), a 4-number state, instead of the position alone.",
        "",
        "## DQN (final network)",
        "",
        *dqn_lines,
        "",
        "Files: `learning_curves.png` (return per episode, mean and 95% interval over seeds), "
        "`greedy_success.png`, `trajectories_tabular_<setting>.gif` (early / middle / final "
        "stage, seed 0), `state_values_<setting>.gif` (max_a Q over the free cells for goal G "
        "at every recorded episode, seed 0), `dqn_state_values.png`, `metrics.csv` (one row "
        "per learner, setting and seed), `tabular_<setting>.npz`, `summary.json`; "
        "the trained runs are in `runs/`.",
        "",
    ]
    return {"numbers": numbers, "text": "\n".join(lines)}


def _tabular_table(table, column: str) -> tuple[list[str], dict, dict]:
    """The table of ``column`` (episodes or environment steps to success): its lines, its
    numbers per setting, and each setting's values with an unsolved seed counted at what it
    ran (all its episodes, or all its steps)."""
    ran = {"episodes_to_success": "episodes", "env_steps_to_success": "env_steps"}[column]
    lines = [
        "| setting | solved seeds | mean [95% CI] | IQM [95% CI] | median |",
        "|---|---|---|---|---|",
    ]
    numbers: dict[str, Any] = {}
    censored: dict[str, np.ndarray] = {}
    for setting in SETTINGS:
        part = table[table.setting == setting]
        values = part[column].to_numpy(np.float64)
        solved = np.isfinite(values)
        values = np.where(solved, values, part[ran].to_numpy(np.float64))
        censored[setting] = values
        s = stats.summarize(values)
        numbers[setting] = {**s, "solved_seeds": int(solved.sum())}
        lines.append(
            f"| {setting} | {solved.sum()}/{values.size} | {_fmt(s['mean'])} "
            f"[{_fmt(s['mean_ci'][0])}, {_fmt(s['mean_ci'][1])}] | {_fmt(s['iqm'])} "
            f"[{_fmt(s['iqm_ci'][0])}, {_fmt(s['iqm_ci'][1])}] | {_fmt(s['median'])} |"
        )
    return lines, numbers, censored


def _verdict(mean_ratio: tuple, iqm_ratio: tuple, steps_ratio: tuple, goal_unsolved: int) -> str:
    """Whether random goals needed more samples than random starts, from the ratio's interval."""
    if mean_ratio[1] > 1:
        verdict = (
            f"**Yes: random goals needed more samples than random starts**, "
            f"{mean_ratio[0]:.1f}× as many episodes on average (95% CI "
            f"{mean_ratio[1]:.1f}–{mean_ratio[2]:.1f}×; IQM ratio {iqm_ratio[0]:.1f}×, CI "
            f"{iqm_ratio[1]:.1f}–{iqm_ratio[2]:.1f}×) and {steps_ratio[0]:.1f}× as many "
            f"environment steps (CI {_fmt(steps_ratio[1], 1)}–{_fmt(steps_ratio[2], 1)}×)"
        )
    elif mean_ratio[2] < 1:
        verdict = (
            f"**No: random goals needed fewer samples than random starts** "
            f"({mean_ratio[0]:.2f}×, 95% CI {mean_ratio[1]:.2f}–{mean_ratio[2]:.2f}×)"
        )
    else:
        verdict = (
            f"**Undecided at this scale**: the ratio random goal / random start is "
            f"{mean_ratio[0]:.2f}× (95% CI {_fmt(mean_ratio[1], 2)}–{_fmt(mean_ratio[2], 2)}×)"
        )
    if goal_unsolved:
        verdict += (
            f"; {goal_unsolved} random-goal seed(s) never succeeded within the budget, so the "
            "ratio is a lower bound"
        )
    return verdict


def _dqn_table(deep) -> tuple[list[str], dict]:
    """The DQN table's lines and its numbers per setting."""
    lines = [
        "| setting | seeds solving every start/goal | mean fraction solved | "
        "mean return, last 10% of episodes |",
        "|---|---|---|---|",
    ]
    numbers: dict[str, Any] = {}
    for setting in SETTINGS:
        part = deep[deep.setting == setting]
        fraction = part.final_success_fraction.to_numpy()
        numbers[setting] = {
            "solved_seeds": int(part.solved_within_budget.sum()),
            "final_success_fraction_mean": float(fraction.mean()),
            "mean_return_last_10pct": float(part.mean_return_last_10pct.mean()),
        }
        lines.append(
            f"| {setting} | {int(part.solved_within_budget.sum())}/{len(part)} | "
            f"{fraction.mean():.2f} | {part.mean_return_last_10pct.mean():.2f} |"
        )
    return lines, numbers
