"""*Revisiting Rainbow*'s MinAtar question (Obando-Ceron & Castro 2021): which of Rainbow's
components matter? Eight arms on one game, each a sub-run over the same seeds: DQN
(``presets.REVISITING_DQN[game]``), Rainbow (``presets.REVISITING_RAINBOW``), and Rainbow
without each of prioritized replay, n-step returns, C51, noisy nets, dueling and double.

The arms follow JohanSamir/revisiting_rainbow @ 7cd2bc6f (``Agents/rainbow_agent_new.py``,
``Agents/dqn_agent_new.py``, ``Configs/{rainbow,dqn}_<game>.gin``). Its Rainbow agent has no
expected-value path: without C51 its code is ``JaxDQNAgentNew`` with the other components
on, whose loss is the game's ``mse_inf`` (the squared error on Breakout and Space Invaders)
and whose priority is ``sqrt(loss + 1e-10) = |δ|`` (jaxdqn: α 1 on ``|δ|``, β kept at 0.5).
Without noisy nets its agents keep the gin's ``linearly_decaying_epsilon`` (ε 1 through the
1,000 warm-up steps, then to 0.01 over 250,000); with them, ``identity_epsilon`` (0.01).

The environment is gymnax's port with the MinAtar package's defaults, which Revisiting
Rainbow's ``minatar_env.py`` takes (``minatar.Environment(env_name)``): sticky actions 0.1,
all six actions, and no episode cap (its runner's ``max_steps_per_episode`` is 1e8).

The score of a seed is the MinAtar protocol's: the mean return of its final 100 training
episodes. Revisiting Rainbow's own measure is Dopamine's, the mean return of the training
episodes of each 1M-step iteration; at this experiment's 1M frames that is one iteration,
the whole run's mean, which mostly measures the early episodes: ``per_seed.csv`` gives it
too (``all_episodes_mean``), and ``verdict`` judges the final 100. One rule, fixed before any
full run (``verdict``): each ablation's paired difference from Rainbow over the same seeds,
with its 95% bootstrap interval; "hurts" where the interval lies below 0, "helps" above,
else "no difference detected".
"""

from __future__ import annotations

import gzip
import io
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, presets, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments import minatar
from jaxdqn.experiments.outputs import Outputs, png_bytes
from jaxdqn.experiments.rollout import plot_seed_curves
from jaxdqn.io.rundir import atomic_write, record

DEFAULT_SEEDS = 8
#: jaxdqn's name of each game, and the Revisiting Rainbow gin file's suffix.
GAMES: dict[str, str] = {"breakout": "breakout", "space_invaders": "invaders"}
DEFAULT_GAME = "breakout"
#: The MinAtar package's defaults, as Revisiting Rainbow makes its environments: no cap.
ENV_OVERRIDES = {"max_steps_in_episode": 2**31 - 1}
#: Each arm and its label; the ablations are every arm after the first two.
ARMS: dict[str, str] = {
    "dqn": "DQN",
    "rainbow": "Rainbow",
    "no_per": "Rainbow without prioritized replay",
    "no_n_step": "Rainbow without n-step returns (n = 1)",
    "no_c51": "Rainbow without C51",
    "no_noisy": "Rainbow without noisy nets",
    "no_dueling": "Rainbow without dueling",
    "no_double": "Rainbow without double Q-learning",
}
ABLATIONS = tuple(ARMS)[2:]
FRAMES = {"full": 1_000_000, "quick": 100_000, "tiny": 600}
PAPER_FRAMES = 10 * 1_000_000  # the gins' 10 iterations of 1,000,000 training steps
WINDOW = minatar.WINDOW  # the final episodes a seed's score averages
MIN_SEEDS = 5  # no interval under 5 paired seeds, as minatar.spread
DECAY_STEPS = 250_000  # Dopamine's epsilon_decay_period
#: The paper's MinAtar removal ablation at its last iteration (9M–10M frames), read from the
#: pixels of the figure the authors' blog post shows since its ICML revision
#: (psc-g/psc-g.github.io, ``content/posts/research/rl/revisiting_rainbow/revisitingMinatar.png``
#: at b8074b4): each line's colour found at the iteration's x, its y centroid converted on the
#: panel's tick labels, about ±0.3 (Breakout) and ±1 (Space Invaders); "~": read by eye where the
#: line is under another. The direction is the figure's 95% bands (seaborn's default):
#: separated, touching ("slightly") or overlapping ("no clear effect"). The paper publishes
#: no numbers for it and the repository holds no result data. The figure the blog showed
#: before (5e1c4fa, the paper's first arXiv version) differs: there, removing C51 takes
#: Space Invaders to DQN's level (~36) and Breakout to 9.2, and the text (unchanged since)
#: describes that figure.
PAPER_FINDINGS: dict[str, dict[str, str]] = {
    "breakout": {  # Rainbow ~11.3, DQN 7.4
        "no_per": "no clear effect (11.2 vs Rainbow ~11.3)",
        "no_n_step": "hurts (7.6 vs ~11.3: DQN's level)",
        "no_c51": "helps (12.8 vs ~11.3)",
        "no_noisy": "no clear effect, slightly lower (10.7 vs ~11.3)",
        "no_dueling": "no clear effect (~11.2 vs ~11.3)",
        "no_double": "no clear effect (11.7 vs ~11.3)",
    },
    "space_invaders": {  # Rainbow 92.7, DQN 34.0
        "no_per": "no clear effect, slightly lower (89.0 vs 92.7)",
        "no_n_step": "hurts (61.8 vs 92.7)",
        "no_c51": "hurts (71.0 vs 92.7)",
        "no_noisy": "slightly helps (98.9 vs 92.7)",
        "no_dueling": "no clear effect (91.5 vs 92.7)",
        "no_double": "no clear effect (94.1 vs 92.7)",
    },
}
PAPER_READ = (
    "read from the pixels of the paper's MinAtar ablation figure at 10M frames (its ICML "
    "version; `rainbow_minatar.PAPER_FINDINGS` says how), Rainbow's and the ablation's "
    "values in brackets; the paper trained ten times longer, and its y axis is the mean "
    "training return of the last 1M-frame iteration, not the final episodes used here"
)


def arm_configs(game: str, scale: str) -> dict[str, DQNConfig]:
    """Every arm's config at the scale's frame budget, ε's 250,000-step decay kept in steps."""
    frames = FRAMES[scale]
    epsilon_decay = {"exploration_fraction": min(1.0, DECAY_STEPS / frames)}
    # Each arm's seed group is the trainer's (``run.memory.choose_group_size``): on the CPU
    # it follows the arm's network (Rainbow's C51 heads alone, DQN's in 8), the fastest
    # measured for each (``benchmarks/group_size.py``), and the config alone decides it.
    shared = {"total_timesteps": frames}
    if scale == "tiny":
        shared.update(
            learning_starts=200, buffer_size=frames, target_update_interval=200, seed_group_size=2
        )
    dqn = presets.REVISITING_DQN[game].replace(**shared, **epsilon_decay)
    rainbow = presets.REVISITING_RAINBOW.replace(**shared)
    no_noisy_epsilon = {
        "random_warmup": True,
        "exploration_after_warmup": True,
        "exploration_initial_eps": 1.0,
        "exploration_final_eps": 0.01,
        **epsilon_decay,
    }
    return {
        "dqn": dqn,
        "rainbow": rainbow,
        "no_per": rainbow.replace(prioritized_replay=False),
        "no_n_step": rainbow.replace(n_steps=1),
        "no_c51": rainbow.replace(num_atoms=1, loss=dqn.loss, priority_exponent=1.0),
        "no_noisy": rainbow.replace(noisy=False, **no_noisy_epsilon),
        "no_dueling": rainbow.replace(dueling=False),
        "no_double": rainbow.replace(double_dqn=False),
    }


def resolve_options(
    game: str | None = None, arms: str | list[str] | None = None, first_seed: int | None = None
) -> dict:
    """The options ``run`` takes, checked before any work: ``game``, one of ``GAMES``;
    ``arms``, some of ``ARMS`` (a list, or one string with commas; default all), trained in
    ``ARMS``'s order; ``first_seed``, the first of the run's consecutive seeds (default 0).

    ``arms`` and ``first_seed`` make a part of a game: a game's arms over its seeds can be
    trained as several parts, on several machines, and ``combine`` joins them (a seed's bits
    do not depend on the seeds trained beside it)."""
    game = DEFAULT_GAME if game is None else game
    if game not in GAMES:
        raise ValueError(f"game must be one of {', '.join(GAMES)}, got {game!r}")
    chosen = list(ARMS) if arms is None else arms
    if isinstance(chosen, str):
        chosen = [a.strip() for a in chosen.split(",")]
    if not isinstance(chosen, list | tuple) or not chosen:
        raise ValueError(f"arms must name at least one of {', '.join(ARMS)}, got {arms!r}")
    unknown = [a for a in chosen if a not in ARMS]
    if unknown:
        raise ValueError(f"arms: {unknown[0]!r} is not an arm; the arms: {', '.join(ARMS)}")
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"arms: {arms!r} names an arm twice")
    first = 0 if first_seed is None else first_seed
    if isinstance(first, bool) or not isinstance(first, int) or not 0 <= first < 2**31:
        raise ValueError(f"first_seed must be an int in [0, 2**31), got {first_seed!r}")
    return {"game": game, "arms": [a for a in ARMS if a in chosen], "first_seed": first}


def seed_list(seeds: int, first_seed: int) -> list[int]:
    """The run's seeds, ``first_seed .. first_seed + seeds - 1``; refused past int32."""
    if first_seed + seeds > 2**31:
        raise ValueError(
            f"first_seed {first_seed} with seeds {seeds}: the last seed passes 2**31 - 1"
        )
    return list(range(first_seed, first_seed + seeds))


def run(
    out: Outputs,
    seeds: int,
    scale: str,
    progress: bool,
    game: str = DEFAULT_GAME,
    arms: list[str] | None = None,
    first_seed: int = 0,
) -> None:
    """Train every arm of ``arms`` (a finished one is loaded) over seeds ``first_seed ..``,
    writing ``per_seed.csv``, ``episodes.csv.gz``, ``curve.csv`` and ``curve.png`` again as
    each arm finishes (the finished arms so far: a game takes many hours on a CPU, and each
    arm can be read when it is done), then ``summary.md``, which marks the run finished
    (``summarize`` writes the same text for the arms finished so far).

    Each arm is saved under ``runs/<arm>`` as soon as it finishes, and checkpoints into
    ``checkpoints/<arm>`` while it trains, so ``--resume`` continues an interrupted run.
    """
    options = resolve_options(game, arms, first_seed)
    game, seeds = options["game"], seed_list(seeds, options["first_seed"])
    configs = {a: c for a, c in arm_configs(game, scale).items() if a in options["arms"]}
    environment = minatar.environment_record(game, **ENV_OVERRIDES)
    if out.record is not None:  # experiment.json, written again with each sub-run
        out.record["environment"] = environment
        out.record["measure"] = f"mean return of each seed's final {WINDOW} training episodes"
        out.record["paper_frames"] = PAPER_FRAMES
    results, curves = {}, {}
    for arm, config in configs.items():
        results[arm] = out.train_run(
            arm, lambda a=arm, c=config: train_arm(out, a, c, game, seeds, progress)
        )
        out.remove_checkpoint(f"checkpoints/{arm}")
        curves[arm] = minatar.moving_average_curves(results[arm])
        per_seed = per_seed_table(results)
        out.write_csv("per_seed.csv", per_seed)
        out.write_csv_gz("episodes.csv.gz", episode_table(results))
        frames = next(iter(curves.values()))[0]
        by_arm = {a: c for a, (_, c) in curves.items()}
        out.write_csv("curve.csv", curve_table(frames, by_arm))
        out.save_figure(curve_figure(game, frames, by_arm), "curve.png")
    _remove_empty(out.dir / "checkpoints")
    text = summary(game, scale, configs, per_seed, environment, arms=options["arms"])
    out.write_text("summary.md", text)


def train_arm(
    out: Outputs, arm: str, config: DQNConfig, game: str, seeds: list[int], progress: bool
):
    """One arm, checkpointed into ``checkpoints/<arm>`` (resumed from there if it holds one)."""
    checkpoint = out.dir / "checkpoints" / arm
    record(out.dir, [f"checkpoints/{arm}/"])
    return jaxdqn.train(
        config,
        minatar.make_env(game, **ENV_OVERRIDES),
        seeds,
        progress=progress,
        checkpoint_dir=checkpoint,
        resume=(checkpoint / "latest.json").exists(),
    )


def episode_table(results: dict) -> pd.DataFrame:
    """Every training episode of every arm: ``arm``, ``seed``, ``episode``, ``end_frame``,
    ``length``, ``return`` (what ``combine`` rebuilds the curves from)."""
    return pd.concat(
        [minatar._episodes(result).assign(arm=arm) for arm, result in results.items()],
        ignore_index=True,
    )[["arm", "seed", "episode", "end_frame", "length", "return"]]


def _remove_empty(directory: Path) -> None:
    try:
        directory.rmdir()
    except OSError:
        pass  # absent, or it holds a file jaxdqn did not write: it stays


def per_seed_table(results: dict) -> pd.DataFrame:
    """One row per arm and seed: the score (final ``WINDOW`` episodes), the whole run's mean
    (Revisiting Rainbow's iteration average at one 1M-step iteration), episodes, divergence."""
    rows = []
    for arm, result in results.items():
        finals = minatar.final_averages(result)
        for s, seed in enumerate(result.seeds):
            count = int(result.episode_counts[s])
            returns = np.asarray(result.episode_returns[s, :count], np.float64)
            rows.append(
                {
                    "arm": arm,
                    "seed": int(seed),
                    f"final_{WINDOW}_episodes_mean": float(finals[s]),
                    "all_episodes_mean": float(returns.mean()) if count else math.nan,
                    "train_episodes": count,
                    "diverged": bool(result.diverged[s]),
                    "wall_time_s": float(result.wall_time),
                }
            )
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# The rule
# --------------------------------------------------------------------------------------------


def paired_differences(ablation: pd.Series, rainbow: pd.Series) -> np.ndarray:
    """Ablation minus Rainbow on each seed both arms scored (each indexed by seed)."""
    both = pd.concat({"a": ablation, "r": rainbow}, axis=1, join="inner").dropna()
    return (both["a"] - both["r"]).to_numpy(np.float64)


def paired_difference(ablation: pd.Series, rainbow: pd.Series) -> tuple[float, float, float, int]:
    """``(mean, low, high, n)``: the mean of ``paired_differences``, its 95% bootstrap
    interval (nan under ``MIN_SEEDS``) and the number of seeds."""
    return _mean_interval(paired_differences(ablation, rainbow))


def _mean_interval(differences: np.ndarray) -> tuple[float, float, float, int]:
    if differences.size == 0:
        return math.nan, math.nan, math.nan, 0
    low, high = (
        stats.bootstrap_mean_ci(differences) if differences.size >= MIN_SEEDS else (math.nan,) * 2
    )
    return float(differences.mean()), low, high, int(differences.size)


def verdict(low: float, high: float) -> str:
    """What removing a component did to Rainbow's score, from the paired difference's 95%
    interval ``[low, high]`` (ablation minus Rainbow): "hurts" below 0, "helps" above 0,
    else "no difference detected"; "not compared" without an interval."""
    if not (math.isfinite(low) and math.isfinite(high)):
        return "not compared"
    if high < 0:
        return "hurts"
    if low > 0:
        return "helps"
    return "no difference detected"


def verdicts(per_seed: pd.DataFrame) -> pd.DataFrame:
    """One row per ablation: the paired difference from Rainbow, its interval and verdict,
    and Student's t interval of the same differences (``t95_low``, ``t95_high``: a check of
    the rule's interval at few seeds, not the rule)."""
    score = f"final_{WINDOW}_episodes_mean"
    by_arm = {arm: rows.set_index("seed")[score] for arm, rows in per_seed.groupby("arm")}
    rows = []
    for arm in ABLATIONS:
        if arm not in by_arm or "rainbow" not in by_arm:
            continue
        differences = paired_differences(by_arm[arm], by_arm["rainbow"])
        mean, low, high, n = _mean_interval(differences)
        t_low, t_high = stats.t_mean_ci(differences) if n >= MIN_SEEDS else (math.nan,) * 2
        rows.append(
            {"arm": arm, "difference": mean, "ci95_low": low, "ci95_high": high, "seeds": n,
             "verdict": verdict(low, high), "t95_low": t_low, "t95_high": t_high}
        )  # fmt: skip
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# Curves and the summary
# --------------------------------------------------------------------------------------------


def curve_table(frames: np.ndarray, curves: dict[str, np.ndarray]) -> pd.DataFrame:
    """``frames`` then, per arm, the mean over seeds of the 100-episode moving average and
    its 95% bootstrap interval."""
    table = {"frames": frames}
    for arm, values in curves.items():
        with warnings.catch_warnings():  # points before any seed's first episode are nan
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, low, high = plots.mean_and_interval(values)
        table.update({f"{arm}_mean": mean, f"{arm}_ci95_low": low, f"{arm}_ci95_high": high})
    return pd.DataFrame(table)


def curve_figure(game: str, frames: np.ndarray, curves: dict[str, np.ndarray]):
    fig, axes = plots.figure(width=8.0, height=5.0)
    ax = axes[0, 0]
    plot_seed_curves(
        ax, frames, {ARMS[a]: c for a, c in curves.items()}, xlabel="frames",
        ylabel=f"return, {WINDOW}-episode mean",
    )  # fmt: skip
    ax.set_title(f"{minatar.GAMES[game]}: Rainbow's ablations, mean over seeds, 95% interval")
    return fig


def summary(
    game: str,
    scale: str,
    configs: dict[str, DQNConfig],
    per_seed: pd.DataFrame,
    environment,
    parts: dict[str, dict] | None = None,
    arms: list[str] | None = None,
) -> str:
    """The game's ``summary.md``: one run's of ``arms`` (default all; ``parts`` None) or the
    parts' ``combine`` joined (``parts``: ``combined.json``'s, each part's arms, seeds and
    versions)."""
    score = f"final_{WINDOW}_episodes_mean"
    frames = next(iter(configs.values())).total_timesteps
    counts = per_seed.groupby("arm").size()
    arms = list(ARMS) if arms is None else arms
    missing = [ARMS[arm] for arm in arms if arm not in set(per_seed["arm"])]
    short = [f"{ARMS[a]} ({counts[a]})" for a in ARMS if a in counts and counts[a] < DEFAULT_SEEDS]
    arm_rows = [
        f"| {ARMS[arm]} | {len(rows)} | {minatar.spread(rows[score].to_numpy())} | "
        f"{minatar.spread(rows['all_episodes_mean'].to_numpy())} | {int(rows['diverged'].sum())} |"
        for arm in ARMS
        if len(rows := per_seed[per_seed["arm"] == arm])
    ]
    findings = PAPER_FINDINGS.get(game, {})
    ablations = [
        f"| {ARMS[row.arm]} | {row.difference:+.2f} | "
        + (
            f"[{row.ci95_low:+.2f}, {row.ci95_high:+.2f}]"
            if math.isfinite(row.ci95_low)
            else f"no interval under {MIN_SEEDS} seeds"
        )
        + f" | {row.seeds} | **{row.verdict}** | "
        + (f"[{row.t95_low:+.2f}, {row.t95_high:+.2f}]" if math.isfinite(row.t95_low) else "–")
        + f" | {findings.get(row.arm, 'not read')} |"
        for row in verdicts(per_seed).itertuples()
    ]
    budget = (
        f"{counts.iloc[0]} seeds × {frames:,} frames per arm"
        if counts.nunique() == 1
        else f"{frames:,} frames per arm, over the seeds the table gives"
    )
    rest = (
        "further parts (`--arms`, `--first-seed`) train the rest, and "
        "`rainbow_minatar.combine` adds them"
        if parts is not None
        else "`--resume` trains the rest"
    )
    lines = [
        f"# {minatar.GAMES[game]}: Revisiting Rainbow's ablation ({scale} scale)",
        "",
        f"{budget} (the paper ran {PAPER_FRAMES:,} frames). "
        f"Environment: `{environment['env_id']}` (gymnax {environment['gymnax']}), sticky "
        f"actions {environment['sticky_action_prob']}, all six actions, "
        f"`max_steps_in_episode={environment['max_steps_in_episode']:,}` (no cap). Configs: "
        "`presets.REVISITING_RAINBOW` and `presets.REVISITING_DQN` at this budget, each "
        "ablation one component off (`rainbow_minatar.arm_configs`; "
        f"`{'combined.json' if parts is not None else 'experiment.json'}` holds every arm's "
        "config).",
        *(
            [
                "",
                f"**Not trained yet:** {', '.join(missing)}. This summary is of the arms "
                f"above (`rainbow_minatar.summarize` on the game's directory); {rest}.",
            ]
            if missing
            else []
        ),
        *(
            [
                "",
                f"**Fewer than {DEFAULT_SEEDS} seeds yet:** {', '.join(short)}; {rest}.",
            ]
            if parts is not None and short
            else []
        ),
        *(
            [
                "",
                f"**A part of the game** (`--arms`): {', '.join(ARMS[a] for a in arms)}. "
                "`rainbow_minatar.combine` joins it to the game's other parts.",
            ]
            if parts is None and arms != list(ARMS)
            else []
        ),
        "",
        f"| arm | seeds | final {WINDOW} episodes, mean ± std [95% CI] | all episodes "
        "(Revisiting Rainbow's iteration mean) | diverged seeds |",
        "|---|---|---|---|---|",
        *arm_rows,
        "",
        "## Each component, removed from Rainbow",
        "",
        f"The rule (`rainbow_minatar.verdict`), fixed before any full run: the paired "
        f"difference of final scores (ablation minus Rainbow, the same seeds) with its 95% "
        f"bootstrap interval; below 0, removing the component **hurts**; above 0, it "
        f"**helps**; else **no difference detected**. The t column checks the rule's interval: "
        "Student's t interval of the same differences, added after the first verdicts; at a "
        "few seeds the percentile bootstrap is narrower than it should be, so a verdict whose "
        f"t interval holds 0 is marginal. The paper's column is {PAPER_READ}.",
        "",
        "| ablation | difference | 95% CI | seeds | verdict | t interval (check) | paper (read "
        "from its figure) |",
        "|---|---|---|---|---|---|---|",
        *ablations,
        "",
        "## Protocol differences",
        "",
        "- gymnax's ports of the games, not the `minatar` package the paper's runs used",
        f"- {frames:,} frames per arm, a tenth of the paper's {PAPER_FRAMES:,} at full scale",
        "- noise: jaxdqn draws fresh noise at every step; Revisiting Rainbow's `NoisyNetwork` "
        "keeps its first draw for the whole run (docs/algorithms/rainbow.md)",
        "- without C51: jaxdqn's expected-value DQN with the other components on, the squared "
        "loss and |δ| priorities, as Revisiting Rainbow's `JaxDQNAgentNew` would run it; the "
        "repository has no gin for this arm",
        "",
        _scale_note(scale),
        "",
        *(_parts_lines(parts) if parts is not None else []),
        "Files: "
        + (
            "`per_seed.csv` (every arm's seeds), `curve.csv` and `curve.png` (each arm's "
            "mean curve with its 95% interval), `combined.json` (each arm's config and "
            "seeds, each part's versions), `parts/<part>/` (each part's `experiment.json`, "
            "`per_seed.csv`, `episodes.csv.gz` and `summary.md`)."
            if parts is not None
            else "`per_seed.csv` (every arm's seeds), `episodes.csv.gz` (every training "
            "episode), `curve.csv` and `curve.png` (each arm's mean curve with its 95% "
            "interval), `experiment.json`, `runs/<arm>/`."
        ),
    ]
    return "\n".join(lines) + "\n"


def _parts_lines(parts: dict[str, dict]) -> list[str]:
    """The parts a joined game was trained as, with the machine and source of each."""
    rows = [
        f"| `{name}` | {', '.join(part['arms'])} | {_seed_range(part['seeds'])} | "
        f"{part['versions'].get('cpu', part['versions'].get('platform', '?'))} | "
        f"{part['versions'].get('jaxdqn_commit', part['versions'].get('jaxdqn', '?'))}"
        + (
            " (resumed; earlier processes ran other versions: `combined.json`)"
            if part.get("earlier_versions")
            else ""
        )
        + " |"
        for name, part in parts.items()
    ]
    return [
        "## Parts",
        "",
        "Trained as separate runs (`--arms`, `--first-seed`) and joined by "
        "`rainbow_minatar.combine`: a seed's bits do not depend on the seeds trained beside "
        "it, so parts of one commit on one kind of CPU equal one run over every seed; parts "
        "on other CPUs, or of a commit that changed how XLA compiles the arm "
        "(docs/algorithms/rainbow.md names them), may differ from it in the last bits, from "
        "which a seed's run drifts apart after its first updates.",
        "",
        "| part | arms | seeds | CPU (or platform) | jaxdqn commit |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


def _seed_range(seeds: list[int]) -> str:
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def _scale_note(scale: str) -> str:
    if scale == "full":
        return "Full scale: the verdicts hold at 1M frames; the paper's curves run to 10M."
    return (
        f"{scale.capitalize()} scale shows the pipeline, not the finding: the arms have "
        "barely left their first exploration."
    )


# --------------------------------------------------------------------------------------------
# Parts of a game, joined
# --------------------------------------------------------------------------------------------

#: What a part keeps of its run directory (not ``runs/``: the saved networks and buffers).
PART_FILES = ("experiment.json", "per_seed.csv", "episodes.csv.gz", "summary.md")


def part_name(record: dict) -> str:
    """A part's folder under ``parts/``: its arms (``all`` for every arm) and seeds."""
    arms = "all" if record["arms"] == list(ARMS) else "+".join(record["arms"])
    first = record["first_seed"]
    return f"{arms}-seeds{first}-{first + record['seeds'] - 1}"


def combine(directory: str | Path, *runs: str | Path) -> str:
    """Join the parts of one game in ``directory/parts/``, each a finished run of some arms
    over some seeds (``--arms``, ``--first-seed``), and write the game's ``per_seed.csv``,
    ``curve.csv``, ``curve.png``, ``combined.json`` and ``summary.md`` from all of them;
    returns the summary's text.

    Each finished run directory in ``runs`` is added first, as ``parts/<arms>-seeds<a>-<b>/``
    holding its ``PART_FILES``; ``combine(directory)`` alone writes the game's files again
    from the parts it holds (after an interruption, or with this version's rule). Refused, before anything is written: a run that is not a
    finished rainbow-minatar run, parts of another game or scale or environment, an arm
    whose config differs between parts, and an arm's seed in two parts. A seed's bits do
    not depend on the seeds beside it, so the parts equal one run over all of them (on one
    kind of CPU: another may differ in the last bits; ``combined.json`` records each part's
    platform and versions)."""
    directory = Path(directory)
    if (directory / "experiment.json").exists():
        raise ValueError(
            f"{directory}: holds one run (its experiment.json); combine writes a game's own "
            "directory, with the runs as its parts"
        )
    held = sorted(p for p in (directory / "parts").glob("*") if p.is_dir())
    parts = {p.name: _read_part(p) for p in held}
    new = {}
    for run in runs:
        part = _read_part(Path(run), finished_run=True)
        name = part_name(part["record"])
        held = parts.get(name) or new.get(name)
        if held is not None and not _same_part(held, part):
            raise ValueError(f"{run}: parts/{name} holds another run of the same arms and seeds")
        new[name] = part
    everything = parts | new
    if not everything:
        raise ValueError(f"{directory}: no parts (parts/ is empty and no run was given)")
    joined = _join(everything)
    for name, part in new.items():
        for file in PART_FILES:
            _write(directory / "parts" / name / file, part["bytes"][file])
    game, scale, configs, environment, per_seed, episodes = joined
    frames = next(iter(configs.values())).total_timesteps
    points = minatar.curve_frames(frames)
    curves = {}
    for arm in ARMS:
        rows = episodes[episodes["arm"] == arm]
        if arm in configs:
            curves[arm] = np.stack(
                [
                    minatar.moving_average_curve(e["end_frame"], e["return"], points)
                    for _, e in rows.groupby("seed", sort=True)
                ]
            )
    _write(directory / "per_seed.csv", per_seed.to_csv(index=False))
    _write(directory / "curve.csv", curve_table(points, curves).to_csv(index=False))
    _write(directory / "curve.png", png_bytes(curve_figure(game, points, curves)))
    combined = {
        "experiment": "rainbow-minatar",
        "game": game,
        "scale": scale,
        "environment": environment,
        "arms": {arm: {"seeds": sorted(int(s) for s in per_seed.loc[per_seed["arm"] == arm,
                                                                      "seed"]),
                       "config": configs[arm].to_dict()} for arm in configs},
        "parts": {name: {"arms": part["record"]["arms"],
                         "seeds": part["seeds"],
                         "versions": part["record"].get("versions", {}),
                         "earlier_versions": part["record"].get("earlier_versions", [])}
                  for name, part in sorted(everything.items())},
    }  # fmt: skip
    _write(directory / "combined.json", json.dumps(combined, indent=2, sort_keys=True))
    text = summary(game, scale, configs, per_seed, environment, parts=combined["parts"])
    _write(directory / "summary.md", text)
    return text


def _read_part(path: Path, finished_run: bool = False) -> dict:
    """A part's record, seeds, tables and file bytes; refused where it is not a finished
    rainbow-minatar run (each of ``PART_FILES`` present)."""
    missing = [f for f in PART_FILES if not (path / f).is_file()]
    if missing:
        kind = "a finished rainbow-minatar run" if finished_run else "a part"
        raise ValueError(f"{path}: not {kind} (no {', '.join(missing)})")
    data = {f: (path / f).read_bytes() for f in PART_FILES}
    record = json.loads(data["experiment.json"])
    if record.get("experiment") != "rainbow-minatar":
        raise ValueError(f"{path}: experiment {record.get('experiment')!r}, not rainbow-minatar")
    record.setdefault("arms", list(ARMS))  # a run from before parts: every arm, seeds 0 ..
    record.setdefault("first_seed", 0)
    per_seed = pd.read_csv(io.BytesIO(data["per_seed.csv"]))
    episodes = pd.read_csv(io.BytesIO(gzip.decompress(data["episodes.csv.gz"])))
    return {
        "path": path,
        "record": record,
        "seeds": sorted(int(s) for s in per_seed["seed"].unique()),
        "per_seed": per_seed,
        "episodes": episodes,
        "bytes": data,
    }


def _same_part(a: dict, b: dict) -> bool:
    return a["per_seed"].equals(b["per_seed"]) and a["episodes"].equals(b["episodes"])


def _join(parts: dict[str, dict]):
    """``(game, scale, configs, environment, per_seed, episodes)`` of every part, checked."""
    first_name, first = next(iter(parts.items()))
    configs: dict[str, DQNConfig] = {}
    seeds: dict[tuple[str, int], str] = {}
    for name, part in parts.items():
        record = part["record"]
        for key in ("game", "scale", "environment"):
            if record.get(key) != first["record"].get(key):
                raise ValueError(
                    f"parts/{name}: {key} {record.get(key)!r}, parts/{first_name}'s "
                    f"{first['record'].get(key)!r}: parts of one game share it"
                )
        for arm, entry in record["runs"].items():
            config = DQNConfig.from_dict(entry["config"])
            if arm in configs and configs[arm].to_dict() != config.to_dict():
                raise ValueError(
                    f"parts/{name}: arm {arm}'s config differs from another part's "
                    f"(fields {', '.join(_changed(configs[arm], config))})"
                )
            configs.setdefault(arm, config)
        for row in part["per_seed"][["arm", "seed"]].itertuples():
            if (row.arm, row.seed) in seeds:
                raise ValueError(
                    f"parts/{name}: {row.arm} seed {row.seed} is also in "
                    f"parts/{seeds[row.arm, row.seed]}"
                )
            seeds[row.arm, row.seed] = name
    order = {arm: i for i, arm in enumerate(ARMS)}

    def by_arm_and_seed(frame: pd.DataFrame, *then: str) -> pd.DataFrame:
        key = frame["arm"].map(order)
        return (
            frame.assign(_arm=key).sort_values(["_arm", "seed", *then], kind="stable")
            .drop(columns="_arm").reset_index(drop=True)
        )  # fmt: skip

    per_seed = by_arm_and_seed(pd.concat([p["per_seed"] for p in parts.values()]))
    episodes = by_arm_and_seed(pd.concat([p["episodes"] for p in parts.values()]), "episode")
    configs = {arm: configs[arm] for arm in ARMS if arm in configs}
    record = first["record"]
    return record["game"], record["scale"], configs, record["environment"], per_seed, episodes


def _changed(a: DQNConfig, b: DQNConfig) -> list[str]:
    """The fields two configs differ in (the seed group among them: a seed's numbers depend
    on it)."""
    x, y = a.to_dict(), b.to_dict()
    return [k for k in x if x[k] != y.get(k)]


def _write(path: Path, data: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data.encode() if isinstance(data, str) else data)


def summarize(directory: str | Path) -> str:
    """``summary.md``'s text from a game's ``experiment.json`` and ``per_seed.csv`` (this
    version's rule), without training; of the arms finished so far where the game is not."""
    directory = Path(directory)
    if not (directory / "experiment.json").exists() and (directory / "combined.json").exists():
        return combine(directory)  # a game joined from parts
    saved = json.loads((directory / "experiment.json").read_text())
    configs = {arm: DQNConfig.from_dict(run["config"]) for arm, run in saved["runs"].items()}
    per_seed = pd.read_csv(directory / "per_seed.csv")
    return summary(
        saved["game"], saved["scale"], configs, per_seed, saved["environment"],
        arms=saved.get("arms", list(ARMS)),
    )  # fmt: skip
