"""MinAtar under the MinAtar paper's protocol (Young & Tian 2019; ``kenjyoung/MinAtar``,
``examples/dqn.py``): ``presets.MINATAR`` on gymnax's ports of the games, with sticky actions
0.1 and the full six-action set, scored as the paper scores: the returns of the training
episodes themselves (ε 0.1 after the decay), as a moving average over 100 episodes, and the
average of each seed's final 100 episodes.

One game per run (``game=``, the CLI's ``--game``), into its own directory, so that each
game's results can be kept as soon as it finishes; ``overview`` writes the table over the
game directories beside each other, and ``summarize`` rewrites a game's summary from its
committed files. The paper's curve is the digitised reference of
``docs/experiments/minatar-reference/`` (``benchmarks/minatar_reference.py``), and ``verdict``
is the one rule that compares the two, fixed before any run it judges.
"""

from __future__ import annotations

import io
import json
import math
import warnings
from importlib import metadata
from pathlib import Path

import jax
import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, presets, stats
from jaxdqn.config import DQNConfig
from jaxdqn.experiments.outputs import Outputs, write_overview
from jaxdqn.experiments.rollout import config_changes
from jaxdqn.io.rundir import atomic_write, record

DEFAULT_SEEDS = 16
#: jaxdqn's name of each game, and gymnax's id.
GAMES: dict[str, str] = {
    "breakout": "Breakout-MinAtar",
    "space_invaders": "SpaceInvaders-MinAtar",
    "asterix": "Asterix-MinAtar",
    "freeway": "Freeway-MinAtar",
}
DEFAULT_GAME = "breakout"
#: The options of ``make_env``: MinAtar's own defaults. gymnax's ``max_steps_in_episode`` is
#: left at its default (1,000 frames; Freeway 2,500); ``max_steps_in_episode=2**31 - 1``
#: removes the cap, and Freeway's 2,501 with ``time_limit_as_terminal=True`` is the
#: original's end.
ENV_OPTIONS = {"sticky_action_prob": 0.1, "use_minimal_action_set": False}
#: The digitised DQN curves of the paper's figure (benchmarks/minatar_reference.py). The
#: package does not ship them: they live beside the script that makes them, and a checkout
#: (or ``pip install -e .``) finds them here. Where they are absent (an installed wheel)
#: every function that compares takes ``reference=`` a copy's path, and says "not compared"
#: without one.
REFERENCE_CSV = (
    Path(__file__).resolve().parents[3] / "docs/experiments/minatar-reference/learning_curves.csv"
)
#: The same digitisation of the paper's first version's figure: its DQN curves at the one
#: step size of the paper's script, ``presets.MINATAR``'s 2.5e-4 (the later figure's curves
#: are most likely each game's best step size; docs/experiments/minatar-reference/).
FIRST_VERSION_CSV = REFERENCE_CSV.with_name("learning_curves_first_version.csv")
PAPER_RUNS = 30
#: The equivalence margin of ``verdict``, per game: a tenth of the paper's DQN at 5M frames
#: (the digitised curve's end: 10.09, 43.45, 17.30, 50.21), rounded to 0.1. Fixed before
#: any run it judges.
EQUIVALENCE_MARGIN: dict[str, float] = {
    "breakout": 1.0,
    "space_invaders": 4.3,
    "asterix": 1.7,
    "freeway": 5.0,
}
Z95 = 1.959963984540054  # the normal's two-sided 95% quantile
#: The sensitivity figure's best log2 step size per game, and those whose point lies within
#: the drawn widths of the learning curve's 5M end (docs/experiments/minatar-reference/,
#: *Checks*): the step sizes the paper's learning curve can show.
PAPER_STEP_SIZES: dict[str, tuple[int, tuple[int, ...]]] = {
    "breakout": (-9, (-11, -10, -9)),
    "space_invaders": (-12, (-14, -13, -12, -11)),
    "asterix": (-13, (-13,)),
    "freeway": (-11, (-14, -13, -12, -11)),
}
PRESET_LOG2_STEP = -12  # presets.MINATAR's 2.5e-4 = 2^-11.97
FRAMES = {"full": 500_000, "quick": 40_000, "tiny": 1_500}
#: Seeds per vmapped group on the CPU: 4, not the trainer's 8, because the paper's network
#: trains faster in groups of 4 on 2 cores (6.49× the paper's script against 5.70×;
#: ``benchmarks/minatar_throughput.py``, docs/benchmarks.md, *MinAtar*). A fixed number, so that a seed's numbers do not depend on how many seeds run.
#: On a GPU or TPU the trainer chooses (``seed_group_size=None``).
CPU_GROUP_SIZE = 4
WINDOW = 100  # episodes in the paper's moving average and in its final average
GRID_POINTS = 50


def game_config(scale: str) -> DQNConfig:
    """``presets.MINATAR`` at the scale's frame budget: the random warm-up and the 100,000
    decay frames kept where the budget holds them (quick and tiny decay over the whole run)."""
    frames = FRAMES[scale]
    config = presets.MINATAR.replace(
        total_timesteps=frames,
        exploration_fraction=min(1.0, 100_000 / frames),
        seed_group_size=CPU_GROUP_SIZE if jax.default_backend() == "cpu" else None,
    )
    if scale == "tiny":
        config = config.replace(
            learning_starts=200, buffer_size=1_500, target_update_interval=200, seed_group_size=2
        )
    return config


def make_env(game: str, **overrides):
    """``jaxdqn.make`` of the game with ``ENV_OPTIONS``, and ``overrides`` on top
    (``max_steps_in_episode=2**31 - 1``: no time limit)."""
    return jaxdqn.make(f"gymnax:{GAMES[game]}", **{**ENV_OPTIONS, **overrides})


def environment_record(game: str, **overrides) -> dict:
    """What ``experiment.json`` records of ``make_env(game, **overrides)``: the full id,
    gymnax's version and every option, gymnax's time limit included."""
    _, params = make_env(game, **overrides)
    return {
        "env_id": f"gymnax:{GAMES[game]}",
        "gymnax": metadata.version("gymnax"),
        **ENV_OPTIONS,
        **overrides,
        "max_steps_in_episode": int(params.max_steps_in_episode),
    }


def resolve_options(game: str | None = None) -> dict[str, str]:
    """The options ``run`` takes, checked before any work: ``game``, one of ``GAMES``."""
    game = DEFAULT_GAME if game is None else game
    if game not in GAMES:
        raise ValueError(f"game must be one of {', '.join(GAMES)}, got {game!r}")
    return {"game": game}


def run(out: Outputs, seeds: int, scale: str, progress: bool, game: str = DEFAULT_GAME) -> None:
    """Train one game, write ``per_seed.csv``, ``episodes.csv.gz``, ``curve.csv``,
    ``curve.png``, ``agent.gif`` and ``summary.md``.

    Training checkpoints into ``checkpoint/`` after every chunk; a resumed run (``--resume``)
    continues from there, bit for bit.
    """
    game = resolve_options(game)["game"]
    config = game_config(scale)
    environment = environment_record(game)
    if out.record is not None:  # experiment.json, written again with each sub-run
        out.record["environment"] = environment
    result = out.train_run(game, lambda: _train(out, config, game, seeds, progress))
    out.remove_checkpoint()  # a file jaxdqn did not write in it stays
    frames, curves = moving_average_curves(result)
    per_seed = _per_seed(result, environment["max_steps_in_episode"])
    out.write_csv("per_seed.csv", per_seed)
    out.write_csv_gz("episodes.csv.gz", _episodes(result))
    reference = load_reference()
    out.write_csv("curve.csv", _curve_table(game, frames, curves, reference))
    out.save_figure(_curve_figure(game, frames, curves, reference), "curve.png")
    _write_gif(out, game, result)
    first = load_reference(default=FIRST_VERSION_CSV)
    text = _summary(game, scale, config, per_seed, frames[-1], environment, True, reference, first)
    out.write_text("summary.md", text)


def _train(out: Outputs, config: DQNConfig, game: str, seeds: int, progress: bool):
    checkpoint = out.dir / "checkpoint"
    record(out.dir, ["checkpoint/"])
    return jaxdqn.train(
        config,
        make_env(game),
        seeds,
        progress=progress,
        checkpoint_dir=checkpoint,
        resume=(checkpoint / "latest.json").exists(),
    )


def moving_average_curves(result, num_points: int = GRID_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(frames [P], curves [S, P])``: at each frame count, the mean return of each seed's
    last ``WINDOW`` training episodes finished by then (fewer at the start; nan before its
    first)."""
    frames = curve_frames(result.config.total_timesteps, num_points)
    curves = np.full((result.num_seeds, num_points), np.nan)
    for s in range(result.num_seeds):
        count = int(result.episode_counts[s])
        curves[s] = moving_average_curve(
            result.episode_end_steps[s, :count], result.episode_returns[s, :count], frames
        )
    return frames, curves


def curve_frames(total_timesteps: int, num_points: int = GRID_POINTS) -> np.ndarray:
    """The frame counts a curve is read at: ``num_points`` evenly to ``total_timesteps``."""
    return np.linspace(0, total_timesteps, num_points + 1)[1:].astype(np.int64)


def moving_average_curve(ends, returns, frames: np.ndarray) -> np.ndarray:
    """One seed's curve at ``frames``: the mean return of its last ``WINDOW`` episodes
    finished by each (its episodes' end frames ``ends`` and ``returns``, in order)."""
    smooth = plots.moving_average(np.asarray(returns), WINDOW)
    finished = np.searchsorted(np.asarray(ends), frames, side="right")  # ended by each frame
    return np.where(finished > 0, smooth[np.maximum(finished - 1, 0)], np.nan)


def final_averages(result) -> np.ndarray:
    """The mean return of each seed's final ``WINDOW`` training episodes, ``[S]``."""
    return np.array(
        [
            np.mean(result.episode_returns[s, max(0, c - WINDOW) : c]) if c else np.nan
            for s, c in enumerate(result.episode_counts)
        ]
    )


def _per_seed(result, time_limit: int) -> pd.DataFrame:
    counts = result.episode_counts
    lengths = [np.asarray(result.episode_lengths[s, :c]) for s, c in enumerate(counts)]
    return pd.DataFrame(
        {
            "seed": result.seeds,
            f"final_{WINDOW}_episodes_mean": final_averages(result),
            "train_episodes": counts,
            "longest_episode": [int(x.max()) if x.size else 0 for x in lengths],
            "episodes_at_time_limit": [int(np.sum(x >= time_limit)) for x in lengths],
            "diverged": result.diverged,
            "wall_time_s": result.wall_time,
        }
    )


def _episodes(result) -> pd.DataFrame:
    """Every training episode: its seed, its index, the frame it ended at, its length and
    its return."""
    rows = [
        pd.DataFrame(
            {
                "seed": int(seed),
                "episode": np.arange(count),
                "end_frame": np.asarray(result.episode_end_steps[s, :count]),
                "length": np.asarray(result.episode_lengths[s, :count]),
                "return": np.asarray(result.episode_returns[s, :count]),
            }
        )
        for s, (seed, count) in enumerate(zip(result.seeds, result.episode_counts, strict=True))
    ]
    return pd.concat(rows, ignore_index=True)


# --------------------------------------------------------------------------------------------
# The paper's reference and the rule
# --------------------------------------------------------------------------------------------


def load_reference(
    path: str | Path | None = None, default: Path = REFERENCE_CSV
) -> pd.DataFrame | None:
    """The digitised learning curves (``game, frames, mean, band_low, band_high, ...``) from
    ``path``, by default ``default`` (``REFERENCE_CSV``, or ``FIRST_VERSION_CSV``); None where
    the default is absent."""
    if path is None:
        if not default.is_file():
            return None
        path = default
    return pd.read_csv(path)


def paper_at(
    game: str, frames: np.ndarray, reference: pd.DataFrame | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean, band_low, band_high)`` of the paper's DQN curve at ``frames``, linear between
    the reference's rows (every 10,000 frames), nan where it has none (before the line can
    be read, and without a reference)."""
    frames = np.asarray(frames, np.float64)
    if reference is None:
        return tuple(np.full(frames.shape, np.nan) for _ in range(3))
    rows = reference[reference["game"] == game].sort_values("frames")
    x = rows["frames"].to_numpy(np.float64)
    if x.size == 0:
        return tuple(np.full(frames.shape, np.nan) for _ in range(3))
    inside = (frames >= x[0]) & (frames <= x[-1])
    # The reference's rows are consecutive 10,000-frame points where the line is read; a
    # frame between two rows more than 10,000 apart falls in a stretch it could not read.
    gaps = np.diff(x) > 10_000
    if gaps.any():
        after = np.searchsorted(x, frames, side="right")
        inside &= ~np.r_[False, gaps, False][np.clip(after, 0, x.size)]
    return tuple(
        np.where(inside, np.interp(frames, x, rows[c].to_numpy(np.float64)), np.nan)
        for c in ("mean", "band_low", "band_high")
    )


def difference_interval(
    jaxdqn_mean: float, jaxdqn_ci95: tuple[float, float], paper_mean: float, paper_band_half: float
) -> tuple[float, float, float]:
    """``(difference, low, high)``: jaxdqn's mean minus the paper's and its 95% interval.

    Both sides' standard errors, under the normal approximation: jaxdqn's is its 95%
    bootstrap interval's width over 2 × 1.96; the paper's is its band's half-width, since
    the band is seaborn tsplot's default 68% bootstrap interval over 30 runs, ±1 SE (where
    the band hides under the line the half-width read is the line's, an upper bound). The
    two add in quadrature, and the interval is the difference ± 1.96 of their sum.
    """
    jaxdqn_se = (jaxdqn_ci95[1] - jaxdqn_ci95[0]) / (2 * Z95)
    se = math.hypot(jaxdqn_se, paper_band_half)
    difference = jaxdqn_mean - paper_mean
    return difference, difference - Z95 * se, difference + Z95 * se


def verdict(
    jaxdqn_mean: float,
    jaxdqn_ci95: tuple[float, float],
    paper_mean: float,
    paper_band_half: float,
    margin: float,
) -> str:
    """ "agrees", "differs" or "cannot tell": the one rule that compares jaxdqn with the paper.

    The 95% interval of the difference (``difference_interval``) is set against ``margin``
    (``EQUIVALENCE_MARGIN``, a tenth of the paper's score at 5M frames): inside ±margin, the
    two agree (any difference is smaller than the margin, the two one-sided tests at 2.5%);
    else, if it excludes 0, they differ; else (it holds 0 and reaches past the margin) the
    seeds cannot tell. Any nan input gives "not compared".
    """
    values = (jaxdqn_mean, *jaxdqn_ci95, paper_mean, paper_band_half, margin)
    if not all(np.isfinite(values)):
        return "not compared"
    _, low, high = difference_interval(jaxdqn_mean, jaxdqn_ci95, paper_mean, paper_band_half)
    return judge(low, high, margin)


def judge(low: float, high: float, margin: float) -> str:
    """``verdict``'s reading of a difference's interval ``[low, high]`` against ``margin``."""
    if -margin <= low and high <= margin:
        return "agrees"
    if low > 0 or high < 0:
        return "differs"
    return "cannot tell"


def t_difference_interval(
    final: np.ndarray, paper_mean: float, paper_band_half: float
) -> tuple[float, float, float]:
    """``(difference, low, high)`` as ``difference_interval``, by Student's t: jaxdqn's
    standard error from its seeds' sample deviation, the paper's its band's half-width (1 SE
    over its ``PAPER_RUNS`` runs), Welch–Satterthwaite's degrees of freedom.

    A check of the rule, added after its first verdicts: at 6–16 seeds the percentile
    bootstrap's interval is narrower than a 95% one (``tests/test_stats.py`` shows it) and
    the normal quantile is smaller than t's, so the rule's "agrees" and "differs" come easier
    than they should; a verdict this interval does not repeat is marginal.
    """
    final = np.asarray(final, np.float64)
    ours = float(final.std(ddof=1)) / math.sqrt(final.size)
    difference = final_mean(final) - paper_mean
    sides = ((ours, final.size), (paper_band_half, PAPER_RUNS))
    return difference, *stats.welch_t_interval(difference, sides)


def comparison(game: str, final: np.ndarray, frames: int, reference: pd.DataFrame | None) -> dict:
    """Everything the summaries say of one game at ``frames``: jaxdqn's mean and interval,
    the paper's reading and band, the difference's interval and the verdict (with a reason
    where it is "not compared")."""
    final = np.asarray(final, np.float64)
    mean = final_mean(final)
    ci = stats.bootstrap_mean_ci(final) if final.size >= 5 else (math.nan, math.nan)
    paper, low, high = (float(v[0]) for v in paper_at(game, np.array([frames]), reference))
    found = {"mean": mean, "ci": ci, "paper": paper, "paper_half": (high - low) / 2}
    found["margin"] = EQUIVALENCE_MARGIN[game]
    found["verdict"] = verdict(mean, ci, paper, found["paper_half"], found["margin"])
    if reference is None:
        found["reason"] = "no digitised reference (docs/experiments/minatar-reference/)"
    elif not math.isfinite(paper):
        found["reason"] = f"the digitised figure has no reading at {frames:,} frames"
    elif final.size < 5:
        found["reason"] = "no interval under 5 seeds"
    if found["verdict"] != "not compared":
        found["difference"] = difference_interval(mean, ci, paper, found["paper_half"])
        found["t_difference"] = t_difference_interval(final, paper, found["paper_half"])
        found["t_verdict"] = judge(*found["t_difference"][1:], found["margin"])
    return found


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def _curve_table(game: str, frames, curves, reference) -> pd.DataFrame:
    """``curve.csv``: jaxdqn's curve over seeds with its interval, the paper's digitised
    curve and band, and each seed's curve."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # points before some seeds' first end
        mean, low, high = plots.mean_and_interval(curves)
    paper, paper_low, paper_high = paper_at(game, frames, reference)
    frame = pd.DataFrame(
        {
            "frames": frames,
            "mean": mean,
            "ci95_low": low,
            "ci95_high": high,
            "paper_mean": paper,
            "paper_band_low": paper_low,
            "paper_band_high": paper_high,
        }
    )
    for s in range(curves.shape[0]):
        frame[f"seed_row_{s}"] = curves[s]
    return frame


def _curve_figure(game: str, frames, curves, reference):
    """``curve.png``'s figure: jaxdqn's curve and the paper's digitised one."""
    from jaxdqn.experiments.rollout import plot_seed_curves

    fig, axes = plots.figure()
    ax = axes[0, 0]
    plot_seed_curves(
        ax, frames, {"jaxdqn": curves}, xlabel="frames", ylabel=f"return, {WINDOW}-episode mean"
    )
    rows = None if reference is None else reference[reference["game"] == game]
    if rows is not None and len(rows := rows[rows["frames"] <= frames[-1]]):
        x = rows["frames"].to_numpy()
        gaps = np.r_[False, np.diff(x) > 10_000]  # stretches the digitiser could not read
        split = np.flatnonzero(gaps)
        for i, part in enumerate(np.split(np.arange(x.size), split)):
            part_rows = rows.iloc[part]
            (line,) = ax.plot(
                part_rows["frames"], part_rows["mean"], "k--",
                label="paper's DQN (digitised from its figure)" if i == 0 else None,
            )  # fmt: skip
            ax.fill_between(
                part_rows["frames"], part_rows["band_low"], part_rows["band_high"],
                color=line.get_color(), alpha=0.15,
            )  # fmt: skip
    ax.legend(fontsize=8)
    ax.set_title(f"{GAMES[game]}: training returns, mean over seeds, 95% bootstrap interval")
    return fig


def _write_gif(out: Outputs, game: str, result) -> None:
    """One greedy episode of the seed with the best final average, from its reset."""
    best = int(np.nanargmax(final_averages(result)))
    frames = greedy_episode_frames(result, game, best)
    out.save_gif(frames, "agent.gif", fps=15)


def greedy_episode_frames(result, game: str, row: int, max_frames: int = 1_000) -> np.ndarray:
    """uint8 ``[T, 160, 160, 3]``: the channels of each observation in MinAtar's colours
    (its GUI's cubehelix palette), 16 pixels a cell, until the episode ends."""
    import jax
    from matplotlib import colormaps

    env, params = make_env(game)
    act = jaxdqn.policy(result, int(result.seeds[row]), env=(env, params))
    step = jax.jit(env.step)
    key = jax.random.key(int(result.seeds[row]))
    obs, state = env.reset(key, params)
    channels = obs.shape[-1]
    palette = np.asarray(colormaps["cubehelix"](np.linspace(0, 1, channels + 2))[1:-1, :3])
    images = []
    for _ in range(max_frames):
        cells = np.asarray(obs)
        picture = np.zeros((*cells.shape[:2], 3))
        for c in range(channels):
            picture[cells[..., c] > 0] = palette[c]
        images.append(np.kron(picture * 255, np.ones((16, 16, 1))).astype(np.uint8))
        key, key_step = jax.random.split(key)
        obs, state, _, terminated, truncated, _ = step(key_step, state, act(obs), params)
        if bool(terminated | truncated):
            break
    return np.stack(images)


# --------------------------------------------------------------------------------------------
# Summaries
# --------------------------------------------------------------------------------------------


def final_mean(values: np.ndarray) -> float:
    """The mean over seeds that ``spread`` prints and ``verdict`` judges, in float64 (a
    float32 mean can round the other way: 18.115 printed as 18.11 beside 18.12)."""
    return float(np.nanmean(np.asarray(values, np.float64)))


def spread(values: np.ndarray) -> str:
    """``mean ± std [95% bootstrap interval]`` over seeds; under 5 values, the values."""
    values = np.asarray(values, np.float64)
    if values.size < 5:
        return "values " + ", ".join(f"{v:.2f}" for v in values) + " (no interval under 5)"
    low, high = stats.bootstrap_mean_ci(values)
    return f"{final_mean(values):.2f} ± {values.std(ddof=1):.2f} [{low:.2f}, {high:.2f}]"


def describe_comparison(found: dict, frames: int) -> str:
    """The comparison in one sentence."""
    if found["verdict"] == "not compared":
        return f"not compared: {found['reason']}."
    difference, low, high = found["difference"]
    return (
        f"the paper's DQN at {frames:,} frames is {found['paper']:.2f} (drawn band "
        f"±{found['paper_half']:.2f}, read as 1 SE over its {PAPER_RUNS} runs); jaxdqn's "
        f"mean {found['mean']:.2f} [95% CI {found['ci'][0]:.2f}, {found['ci'][1]:.2f}] is "
        f"{difference:+.2f} from it [95% CI {low:+.2f}, {high:+.2f}], against an equivalence "
        f"margin of ±{found['margin']:g}: **{found['verdict']}**. {describe_check(found)}"
    )


def describe_check(found: dict) -> str:
    """The t check of a compared verdict (``t_difference_interval``) in one sentence."""
    _, low, high = found["t_difference"]
    check = found["t_verdict"]
    return (
        f"Student's t interval of the difference, a check added after the first verdicts, "
        f"is [{low:+.2f}, {high:+.2f}]: "
        + (
            "the same verdict."
            if check == found["verdict"]
            else f"{check}, so the verdict is marginal."
        )
    )


def protocol_differences(game: str, frames: int, seeds: int) -> list[str]:
    """What differs from the paper's runs, said in every summary."""
    time_limit = (
        "gymnax ends Freeway at 2,500 frames as a truncation, which jaxdqn bootstraps through; "
        "the original ends it as a terminal after 2,501 frames, which the paper's script does "
        'not bootstrap (`minatar.make_env("freeway", max_steps_in_episode=2501)` with '
        "`time_limit_as_terminal=True` gives the original's end)"
        if game == "freeway"
        else f"gymnax truncates {GAMES[game]} at 1,000 frames (`max_steps_in_episode`), where "
        "the original never ends an episode for time; jaxdqn bootstraps through a truncation "
        f'(`minatar.make_env("{game}", max_steps_in_episode=2**31 - 1)` removes the cap)'
    )
    best, within = PAPER_STEP_SIZES[game]
    if PRESET_LOG2_STEP in within:
        step_size = (
            "the paper's learning curves most likely show each game's best step size from its "
            f"sweep; for this game the sweep is flat around the preset's 2^{PRESET_LOG2_STEP} "
            f"(the curve's 5M end lies within the drawn widths of 2^{within[0]} to "
            f"2^{within[-1]}; docs/experiments/minatar-reference/), so the figure does not say "
            "which of them the curve shows; this run uses the preset's 2.5e-4"
        )
    else:
        step_size = (
            "the paper's learning curve most likely shows the best step size of its sweep, "
            f"2^{best}: its 5M end lies within the drawn widths of the sensitivity figure's "
            + ("point there" if len(within) == 1 else f"points at 2^{within[0]} to 2^{within[-1]}")
            + f", not of the preset's 2^{PRESET_LOG2_STEP} (docs/experiments/minatar-reference/); "
            "this run uses the preset's 2.5e-4"
        )
    return [
        "gymnax's ports of the games, not the `minatar` package",
        time_limit,
        step_size,
        f"the paper ran 5,000,000 frames and {PAPER_RUNS} runs per game; here {frames:,} "
        f"frames and {seeds} seeds, so the comparison is with the paper's curve at "
        f"{frames:,} frames",
        "the paper's plot (`examples/plot_return.py`) fills every frame before a run's first "
        f"full {WINDOW}-episode window with that window's mean; jaxdqn's curve averages the "
        "episodes finished so far: the two differ before each run's 100th episode",
        "the replay buffer samples uniformly with replacement (the script: `random.sample`, "
        "without replacement within a batch); the target is copied every "
        "`target_update_interval` steps once learning starts, which is the script's count of "
        "updates",
    ]


def _summary(
    game: str,
    scale: str,
    config: DQNConfig,
    per_seed: pd.DataFrame,
    frames: int,
    environment: dict | None,
    has_episodes: bool,
    reference: pd.DataFrame | None,
    first_version: pd.DataFrame | None = None,
) -> str:
    final = per_seed[f"final_{WINDOW}_episodes_mean"].to_numpy(np.float64)
    seeds, episodes = len(per_seed), per_seed["train_episodes"].to_numpy()
    found = comparison(game, final, frames, reference)
    at_preset = comparison(game, final, frames, first_version)
    if first_version is None:
        at_preset["reason"] = "no digitised first version (docs/experiments/minatar-reference/)"
    differences = "\n".join(f"- {d}" for d in protocol_differences(game, frames, seeds))
    if environment is None:
        env_line = (
            f"Environment: `gymnax:{GAMES[game]}`, sticky actions 0.1, all six actions, "
            "gymnax's default time limit (`make_env`); this run's `experiment.json` records "
            "neither gymnax's version nor these options."
        )
    else:
        env_line = (
            f"Environment: `{environment['env_id']}` (gymnax {environment['gymnax']}), sticky "
            f"actions {environment['sticky_action_prob']}, "
            + (
                "all six actions"
                if not environment["use_minimal_action_set"]
                else "the minimal action set"
            )
            + f", `max_steps_in_episode={environment['max_steps_in_episode']:,}`."
        )
    if has_episodes:
        at_limit = int(per_seed["episodes_at_time_limit"].sum())
        lengths = (
            f"Every episode's length is in `episodes.csv.gz`: the longest lasted "
            f"{int(per_seed['longest_episode'].max()):,} frames, and {at_limit:,} of "
            f"{int(episodes.sum()):,} reached the time limit."
        )
    else:
        lengths = (
            "This run's files hold no episode lengths (`run` writes them to "
            "`episodes.csv.gz`): whether the time limit cut any episode cannot be shown "
            "without a rerun."
        )
    lines = [
        f"# {GAMES[game]}: DQN under the MinAtar paper's protocol ({scale} scale)",
        "",
        f"{seeds} seeds × {frames:,} frames, `presets.MINATAR` at this budget: "
        f"`{config_changes(config)}`. {env_line}",
        "",
        f"| measure | over {seeds} seeds |",
        "|---|---|",
        f"| mean return of the final {WINDOW} training episodes | {spread(final)} |",
        f"| training episodes per seed | {int(episodes.min()):,} – {int(episodes.max()):,} |",
        f"| diverged seeds | {int(per_seed['diverged'].sum())} |",
        "",
        f"**Against the paper:** {describe_comparison(found, frames)} The rule "
        "(`minatar.verdict`): the difference's 95% interval inside the margin, agrees; "
        "else excluding 0, differs; else cannot tell.",
        "",
        "**Against the paper's first version**, whose figure shows DQN at the preset's step "
        "size (the later figure's curves most likely each game's best; "
        "docs/experiments/minatar-reference/), by the same rule: "
        f"{describe_comparison(at_preset, frames)}",
        "",
        _scale_note(scale, config),
        "",
        "## Protocol differences",
        "",
        differences,
        "",
        lengths,
        "",
        f"Training took {float(per_seed['wall_time_s'].max()):.0f} s (all seeds together). "
        "Files: `per_seed.csv`, `curve.csv` (the curve over seeds and each seed's, with the "
        "paper's digitised curve and band), `curve.png`, `agent.gif` (one greedy episode of "
        "the seed with the best final average)" + (", `episodes.csv.gz`." if has_episodes else "."),
    ]
    return "\n".join(lines) + "\n"


def _scale_note(scale: str, config: DQNConfig) -> str:
    if scale == "full":
        return (
            "Full scale: the paper's protocol at a tenth of its frames; the comparison holds at "
            "this frame count only."
        )
    return (
        f"{scale.capitalize()} scale shows the pipeline, not the finding: "
        f"{config.total_timesteps:,} frames end while ε is still decaying from 1.0 (the "
        "paper's decay runs over 100,000 frames after the 5,000 random ones)."
    )


def summarize(
    directory: str | Path,
    reference: str | Path | None = None,
    first_version: str | Path | None = None,
) -> str:
    """Rewrite one game's ``summary.md``, ``curve.csv`` and ``curve.png`` from the files
    ``run`` wrote there (``experiment.json``, ``per_seed.csv``, ``curve.csv``), with the
    references (the paper's figure and its first version's) and the rule of this version,
    without training; returns the summary's text."""
    directory = Path(directory)
    record_ = json.loads((directory / "experiment.json").read_text())
    game = record_["game"]
    config = DQNConfig.from_dict(record_["runs"][game]["config"])
    per_seed = pd.read_csv(directory / "per_seed.csv")
    curve = pd.read_csv(directory / "curve.csv")
    frames = curve["frames"].to_numpy(np.int64)
    seeds = curve[[c for c in curve.columns if c.startswith("seed_row_")]].to_numpy().T
    table = load_reference(reference)
    first = load_reference(first_version, default=FIRST_VERSION_CSV)
    # Plain writes: a committed copy of a run has no ``.jaxdqn-files`` to record them in.
    atomic_write(
        directory / "curve.csv",
        _curve_table(game, frames, seeds, table).to_csv(index=False).encode(),
    )
    atomic_write(directory / "curve.png", _png(_curve_figure(game, frames, seeds, table)))
    text = _summary(
        game, record_["scale"], config, per_seed, int(frames[-1]), record_.get("environment"),
        (directory / "episodes.csv.gz").is_file(), table, first,
    )  # fmt: skip
    atomic_write(directory / "summary.md", text.encode())
    return text


def _png(figure) -> bytes:
    """``figure`` as ``Outputs.save_figure`` writes it (then closed)."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def overview(
    directory: str | Path,
    reference: str | Path | None = None,
    first_version: str | Path | None = None,
) -> str:
    """``summary.md`` of a folder holding one directory per game (``<directory>/<game>/``,
    each written by ``run``): the games side by side, against the paper's figure and against
    its first version's; returns its text."""
    directory = Path(directory)
    later = _overview_rows(directory, load_reference(reference))
    first = _overview_rows(directory, load_reference(first_version, default=FIRST_VERSION_CSV))
    text = "\n".join(
        [
            "# MinAtar under the paper's protocol: the games side by side",
            "",
            "Each game's directory holds its `summary.md`, curves and per-seed numbers. The "
            "paper's DQN is its learning curve at the same frame count, digitised from its "
            "figure (docs/experiments/minatar-reference/), with the drawn band, seaborn's "
            f"68% interval over {PAPER_RUNS} runs (±1 SE). The verdict (`minatar.verdict`): "
            "the difference's 95% interval, both sides' standard errors combined, inside the "
            "equivalence margin (a tenth of the paper's score at 5M frames), agrees; else "
            "excluding 0, differs; else cannot tell. The t column checks the rule's interval "
            "(`minatar.t_difference_interval`, added after the first verdicts): Student's t "
            "with Welch's degrees of freedom, wider than the rule's at a few seeds; a verdict "
            "it does not repeat is marginal.",
            "",
            "Against the paper's figure (its curves most likely at each game's best step size):",
            "",
            *later,
            "",
            "Against the figure of the paper's first version, whose curves are at the "
            "preset's step size, 2.5e-4 (read the same way; where another curve covers its "
            "DQN line there is no reading):",
            "",
            *first,
            "",
        ]
    )
    write_overview(directory, text)  # refuses a user's summary.md and a game's directory
    return text


def _overview_rows(directory: Path, table: pd.DataFrame | None) -> list[str]:
    """The overview's table of every game in ``directory`` against ``table``."""
    rows = ["| game | seeds × frames | final 100 episodes, mean ± std [95% CI] | paper's DQN "
            "(drawn band) | difference [95% CI] | verdict | t interval (check) |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for game in GAMES:
        per_seed, curve = directory / game / "per_seed.csv", directory / game / "curve.csv"
        if not per_seed.is_file() or not curve.is_file():
            rows.append(f"| {GAMES[game]} | not run | | | | | |")
            continue
        final = pd.read_csv(per_seed)[f"final_{WINDOW}_episodes_mean"].to_numpy()
        frames = int(pd.read_csv(curve)["frames"].iloc[-1])
        found = comparison(game, final, frames, table)
        if found["verdict"] == "not compared":
            paper, difference, word, check = "", "", f"not compared: {found['reason']}", ""
        else:
            d, low, high = found["difference"]
            paper = f"{found['paper']:.2f} ± {found['paper_half']:.2f}"
            difference = f"{d:+.2f} [{low:+.2f}, {high:+.2f}]"
            word = f"{found['verdict']} (margin ±{found['margin']:g})"
            _, t_low, t_high = found["t_difference"]
            check = f"[{t_low:+.2f}, {t_high:+.2f}]: {found['t_verdict']}"
        rows.append(
            f"| {GAMES[game]} | {final.size} × {frames:,} | {spread(final)} | {paper} | "
            f"{difference} | {word} | {check} |"
        )
    return rows
