"""The MinAtar paper's step-size methodology over more seeds (issue 37, part 2): one game
under ``presets.MINATAR`` at α ∈ {2⁻⁹ … 2⁻¹³}, the learning rate vmapped inside one
``jaxdqn.sweep`` compilation, under the original's exact protocol: no frame cap, Freeway
ended as a terminal after 2,501 frames, sticky actions 0.1, the full action set.

Each α is a sub-run (``runs/log2_alpha-<k>/``) kept when it finishes, so ``--resume``
carries an interrupted game on; the summary says which α matches the paper's learning
curve (the digitised reference and ``minatar.verdict``), the α ordering against the
sensitivity figure, and the 2⁻¹² arm (the preset's step size) beside the committed
``docs/experiments/minatar-full/<game>/`` run.
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

import jaxdqn
from jaxdqn import plots, stats
from jaxdqn.config import DQNConfig
from jaxdqn.envs import record as env_record
from jaxdqn.experiments import minatar
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.experiments.rollout import config_changes
from jaxdqn.io.results import TrainResult, same_bits, trees_equal
from jaxdqn.io.rundir import atomic_write, record

#: Seeds per α: ``minatar.comparison`` gives an interval from 5 seeds (a bootstrap of fewer
#: is refused), so 5 is the fewest that can say which α matches the paper's curve; 6 costs
#: the same on a 2-core CPU (30 agents fill 32 rows in groups of 4 on 2 devices, 25 would
#: be padded to 32). The paper ran 30 at one α.
DEFAULT_SEEDS = 6
LOG2_ALPHAS = (-9, -10, -11, -12, -13)
MAIN_LOG2_ALPHA = -12  # presets.MINATAR's 2.5e-4 = 2^-11.97, the committed runs' step size
#: Frames per seed. Tiny holds one whole Freeway episode (2,501 frames), so that a test can
#: see the original's end.
FRAMES = {"full": 500_000, "quick": 40_000, "tiny": 2_600}
#: The learning-curve figure's frames the summary compares at (those the run reaches).
CURVE_FRAMES = (100_000, 250_000, 500_000)
#: The original never ends Breakout, Space Invaders or Asterix for time: gymnax's 1,000-frame
#: cap is lifted to int32's largest value (``jaxdqn.make`` accepts it for gymnax games).
NO_TIME_LIMIT = 2**31 - 1
#: Freeway in the original (kenjyoung/MinAtar ``freeway.py``): ``terminate_timer`` starts at
#: 2,500 and each ``act`` decrements it, ``terminal`` set once it is below 0, i.e. on the
#: 2,501st frame; ``examples/dqn.py`` does not bootstrap a terminal. gymnax counts
#: ``state.time`` up by one per step and truncates at ``time >= max_steps_in_episode``, so
#: ``max_steps_in_episode=2501`` ends the episode on the same frame, and
#: ``time_limit_as_terminal=True`` stores that end as a termination (no bootstrap). The
#: test suite checks the length and the flag (tests/experiments/test_minatar_sweep.py).
FREEWAY_END = 2_501
COMMITTED = Path(__file__).resolve().parents[3] / "docs/experiments/minatar-full"


def env_overrides(game: str) -> dict[str, int]:
    """``minatar.make_env``'s overrides giving the original's episode ends."""
    return {"max_steps_in_episode": FREEWAY_END if game == "freeway" else NO_TIME_LIMIT}


def sweep_config(scale: str, game: str) -> DQNConfig:
    """``presets.MINATAR`` at the scale's budget (``minatar.game_config``'s rules), Freeway's
    time limit stored as a terminal."""
    frames = FRAMES[scale]
    config = minatar.game_config(scale).replace(
        total_timesteps=frames,
        exploration_fraction=min(1.0, 100_000 / frames),
        time_limit_as_terminal=game == "freeway",
    )
    if scale == "tiny":  # one group of the five α for one seed; updates only at the end
        config = config.replace(
            seed_group_size=len(LOG2_ALPHAS),
            learning_starts=2_400,
            buffer_size=frames,
            target_update_interval=100,
        )
    return config


def run_name(log2_alpha: int) -> str:
    return f"log2_alpha{log2_alpha}"


def resolve_options(game: str | None = None) -> dict[str, str]:
    """``game``, one of ``minatar.GAMES``, checked before any work."""
    return minatar.resolve_options(game)


def run(
    out: Outputs, seeds: int, scale: str, progress: bool, game: str = minatar.DEFAULT_GAME
) -> None:
    """Train the five α of one game (kept sub-runs loaded), write ``per_seed.csv``,
    ``episodes.csv.gz``, ``curves/log2_alpha<k>.csv``, ``curve.png`` and ``summary.md``."""
    game = resolve_options(game)["game"]
    config = sweep_config(scale, game)
    overrides = env_overrides(game)
    environment = minatar.environment_record(game, **overrides)
    if out.record is not None:
        out.record.update(environment=environment, log2_alphas=list(LOG2_ALPHAS))
        out.write_json("experiment.json", out.record, with_versions=True)
    results = _train_all(out, config, game, overrides, seeds, progress)
    reference = minatar.load_reference()
    per_seed = pd.concat(
        [_per_seed(k, results[k], environment["max_steps_in_episode"]) for k in LOG2_ALPHAS],
        ignore_index=True,
    )
    out.write_csv("per_seed.csv", per_seed)
    episodes = pd.concat(
        [minatar._episodes(results[k]).assign(log2_alpha=k) for k in LOG2_ALPHAS],
        ignore_index=True,
    )
    out.write_csv_gz("episodes.csv.gz", episodes)
    curves = {}
    for k in LOG2_ALPHAS:
        frames, curves[k] = minatar.moving_average_curves(results[k])
        out.write_csv(
            f"curves/{run_name(k)}.csv", minatar._curve_table(game, frames, curves[k], reference)
        )
    out.save_figure(_figure(game, frames, curves, reference), "curve.png")
    first = minatar.load_reference(default=minatar.FIRST_VERSION_CSV)
    reused = (out.record or {}).get("reused")
    text = summary(
        game, scale, config, per_seed, frames, curves, environment, reference, first, reused
    )
    out.write_text("summary.md", text)


def summarize(directory: str | Path) -> str:
    """Rewrite one game's ``summary.md`` from the files ``run`` wrote there
    (``experiment.json``, ``per_seed.csv``, ``curves/``), with the references and rules of
    this version, without training; returns its text."""
    directory = Path(directory)
    record = json.loads((directory / "experiment.json").read_text())
    game, scale = record["game"], record["scale"]
    per_seed = pd.read_csv(directory / "per_seed.csv")
    curves = {}
    for k in LOG2_ALPHAS:
        table = pd.read_csv(directory / "curves" / f"{run_name(k)}.csv")
        frames = table["frames"].to_numpy(np.int64)
        curves[k] = table[[c for c in table.columns if c.startswith("seed_row_")]].to_numpy().T
    text = summary(
        game, scale, sweep_config(scale, game), per_seed, frames, curves,
        record["environment"], minatar.load_reference(),
        minatar.load_reference(default=minatar.FIRST_VERSION_CSV), record.get("reused"),
    )  # fmt: skip
    atomic_write(directory / "summary.md", text.encode())
    return text


def _train_all(
    out: Outputs, config: DQNConfig, game: str, overrides: dict, seeds: int, progress: bool
) -> dict[int, object]:
    """Every α's result: kept sub-runs loaded, the others trained in one ``jaxdqn.sweep``
    call where memory allows (its check refuses before compiling), else one call per α.

    Where this sweep replaces a finished one (``--overwrite``) whose sub-runs hold seeds
    ``0 .. m-1`` of the same setting and fewer than ``seeds``, only seeds ``m-1 ..`` train:
    seed ``m-1`` again, to check that it repeats the replaced run bit for bit (a seed's bits
    do not depend on its batch), then the two are joined; if it does not repeat (another
    CPU, another version), seeds ``0 .. m-2`` train too and nothing old is used."""
    kept = [k for k in LOG2_ALPHAS if (out.dir / "runs" / run_name(k) / "manifest.json").exists()]
    results = {k: out.train_run(run_name(k), _not_kept) for k in kept}
    missing = [k for k in LOG2_ALPHAS if k not in kept]
    previous = _reusable(out, config, game, overrides, seeds, missing)
    if previous:
        results |= _extend(out, config, game, overrides, seeds, previous, progress)
        missing = [k for k in missing if k not in previous]
    if len(missing) > 1:
        try:
            results |= _sweep(out, config, game, overrides, seeds, missing, progress)
            missing = []
        except MemoryError as error:
            print(f"jaxdqn: one sweep call for all α refused ({error}); one call per α")
    for k in missing:
        results |= _sweep(out, config, game, overrides, seeds, [k], progress)
    return {k: results[k] for k in LOG2_ALPHAS}


def _not_kept():
    raise AssertionError("a kept sub-run is loaded, never trained")


def _reusable(
    out: Outputs, config: DQNConfig, game: str, overrides: dict, seeds: int, missing: list[int]
) -> dict[int, TrainResult]:
    """The replaced sweep's sub-runs of ``missing`` that this one can extend: all or none,
    each of this setting (config, environment and its parameters) over one count ``m`` of
    seeds ``0 .. m-1``, ``2 <= m < seeds``."""
    if out.replaces is None or not missing:
        return {}
    env, params = minatar.make_env(game, **overrides)
    env_id = f"gymnax:{minatar.GAMES[game]}"
    record, state = env_record.describe(env_id, env, params)
    found = {}
    for k in missing:
        directory = out.replaces / "runs" / run_name(k)
        if not (directory / "manifest.json").is_file():
            return {}
        try:
            old = TrainResult.load(directory)
        except ValueError:
            return {}
        same = (
            old.config.to_dict() == config.replace(learning_rate=2.0**k).to_dict()
            and old.env == record
            and trees_equal(old.env_params, state)
            and old.seeds.tolist() == list(range(old.num_seeds))
            and 2 <= old.num_seeds < seeds
        )
        if not same:
            return {}
        found[k] = old
    if len({r.num_seeds for r in found.values()}) != 1:
        return {}
    return found


def _extend(
    out: Outputs,
    config: DQNConfig,
    game: str,
    overrides: dict,
    seeds: int,
    previous: dict[int, TrainResult],
    progress: bool,
) -> dict[int, TrainResult]:
    """Seeds ``m-1 .. seeds-1`` of ``previous``'s α trained and joined to its seeds
    ``0 .. m-2`` (``_train_all``); experiment.json records what was reused and checked."""
    alphas = sorted(previous, reverse=True)
    m = next(iter(previous.values())).num_seeds
    name = _checkpoint_name(alphas, list(range(m - 1, seeds)))
    new = _sweep_results(out, config, game, overrides, list(range(m - 1, seeds)), alphas, name,
                         progress)  # fmt: skip
    repeats = all(_same_seed(previous[k], new[k]) for k in alphas)
    if repeats:
        joined = {k: TrainResult.concatenate([previous[k], new[k].select(slice(1, None))])
                  for k in alphas}  # fmt: skip
    else:
        print(
            f"jaxdqn: seed {m - 1} trained again differs from the replaced sweep's (another "
            f"CPU or version?): seeds 0..{m - 2} train too, nothing of the replaced sweep is used"
        )
        rest_name = _checkpoint_name(alphas, list(range(m - 1)))
        rest = _sweep_results(out, config, game, overrides, list(range(m - 1)), alphas,
                              rest_name, progress)  # fmt: skip
        joined = {k: TrainResult.concatenate([rest[k], new[k]]) for k in alphas}
    saved = {k: out.train_run(run_name(k), lambda k=k: joined[k]) for k in alphas}
    if out.record is not None:
        out.record["reused"] = {
            run_name(k): {"seeds": list(range(m - 1)) if repeats else [],
                          "checked_seed": m - 1, "repeated": repeats}
            for k in alphas
        }  # fmt: skip
        out.write_json("experiment.json", out.record, with_versions=True)
    for used in {name, *([] if repeats else [rest_name])}:
        out.remove_checkpoint(used)
    _remove_empty_checkpoint_folder(out)
    return saved


def _same_seed(old: TrainResult, new: TrainResult) -> bool:
    """Whether ``old``'s last seed and ``new``'s first (the same seed) hold the same bits."""
    return same_bits(old.select(np.array([old.num_seeds - 1])), new.select(np.array([0])))


def _checkpoint_name(log2_alphas: list[int], seeds: int | list[int]) -> str:
    """A folder named for the α (and the seeds, where not ``0 .. n-1``) of one sweep call:
    a resume with another set never meets another call's checkpoint."""
    name = "checkpoint/alphas" + "_".join(str(-k) for k in log2_alphas)
    return name if isinstance(seeds, int) else f"{name}_seeds{seeds[0]}-{seeds[-1]}"


def _sweep(
    out: Outputs,
    config: DQNConfig,
    game: str,
    overrides: dict,
    seeds: int,
    log2_alphas: list[int],
    progress: bool,
) -> dict[int, object]:
    """``jaxdqn.sweep`` over ``log2_alphas``, each α saved as its sub-run; the checkpoint
    folder is removed once every result is saved."""
    name = _checkpoint_name(log2_alphas, seeds)
    by_alpha = _sweep_results(out, config, game, overrides, seeds, log2_alphas, name, progress)
    saved = {k: out.train_run(run_name(k), lambda k=k: by_alpha[k]) for k in log2_alphas}
    out.remove_checkpoint(name)  # once every result is saved
    _remove_empty_checkpoint_folder(out)
    return saved


def _sweep_results(
    out: Outputs,
    config: DQNConfig,
    game: str,
    overrides: dict,
    seeds: int | list[int],
    log2_alphas: list[int],
    name: str,
    progress: bool,
) -> dict[int, TrainResult]:
    """``jaxdqn.sweep`` over ``log2_alphas`` checkpointed in ``out.dir/name`` (resumed from
    it where it holds one), by α; nothing saved."""
    checkpoint = out.dir / name
    record(out.dir, ["checkpoint/"])
    found = jaxdqn.sweep(
        config,
        minatar.make_env(game, **overrides),
        seeds,
        grid={"learning_rate": [2.0**k for k in log2_alphas]},
        progress=progress,
        checkpoint_dir=checkpoint,
        resume=(checkpoint / "latest.json").exists(),
    )
    return {round(math.log2(setting["learning_rate"])): r for setting, r in found}


def _remove_empty_checkpoint_folder(out: Outputs) -> None:
    if (out.dir / "checkpoint").is_dir() and not any((out.dir / "checkpoint").iterdir()):
        (out.dir / "checkpoint").rmdir()


def _per_seed(log2_alpha: int, result, time_limit: int) -> pd.DataFrame:
    table = minatar._per_seed(result, time_limit)
    table.insert(0, "log2_alpha", log2_alpha)
    table.insert(0, "alpha", 2.0**log2_alpha)
    return table


# --------------------------------------------------------------------------------------------
# The summary
# --------------------------------------------------------------------------------------------


def _at_frames(frames: np.ndarray, curves: np.ndarray, target: int) -> np.ndarray | None:
    """Each seed's curve at ``target`` frames, or None where the grid has no such point."""
    hits = np.flatnonzero(frames == target)
    return None if hits.size == 0 else curves[:, hits[0]]


def curve_matches(game: str, frames, curves: dict, reference) -> list[dict]:
    """Per compared frame count: each α's comparison with the paper's learning curve
    (``minatar.comparison``) and the α that agree."""
    targets = [f for f in CURVE_FRAMES if f <= frames[-1]] or [int(frames[-1])]
    rows = []
    for target in targets:
        found = {}
        for k in LOG2_ALPHAS:
            values = _at_frames(frames, curves[k], target)
            if values is not None:
                found[k] = minatar.comparison(game, values, target, reference)
        rows.append({"frames": target, "by_alpha": found})
    return rows


def normal_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """``(mean(a) - mean(b), low, high)``: the 95% normal interval from both standard errors
    (nan with fewer than 2 values on a side)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = float(np.nanmean(a) - np.nanmean(b))
    if a.size < 2 or b.size < 2:
        return d, math.nan, math.nan
    se = math.hypot(
        np.nanstd(a, ddof=1) / math.sqrt(a.size), np.nanstd(b, ddof=1) / math.sqrt(b.size)
    )
    return d, d - minatar.Z95 * se, d + minatar.Z95 * se


def load_sensitivity(game: str) -> pd.DataFrame | None:
    path = minatar.REFERENCE_CSV.with_name("sensitivity.csv")
    if not path.is_file():
        return None
    table = pd.read_csv(path)
    return table[table["game"] == game].set_index("log2_step_size")


def sensitivity_pairs(game: str, per_seed: pd.DataFrame) -> list[dict]:
    """Each neighbouring pair of α: the difference of final scores here with its 95% interval,
    the order it says (or "cannot tell"), and the paper's order at 5M frames. Two checks
    beside it: Welch's t interval of the same unpaired difference, and the paired t interval
    of the per-seed differences (a seed has the same keys at every α, so its two scores are
    a pair)."""
    paper = load_sensitivity(game)
    column = f"final_{minatar.WINDOW}_episodes_mean"
    by_seed = per_seed.pivot(index="seed", columns="log2_alpha", values=column)
    rows = []
    for larger, smaller in itertools.pairwise(LOG2_ALPHAS):
        a = per_seed.loc[per_seed["log2_alpha"] == larger, column].to_numpy()
        b = per_seed.loc[per_seed["log2_alpha"] == smaller, column].to_numpy()
        d, low, high = normal_difference(a, b)
        here = _order(low, high)
        t_low, t_high = stats.welch_t_difference_ci(a, b)
        paired = (
            (by_seed[larger] - by_seed[smaller]).dropna().to_numpy()
            if {larger, smaller} <= set(by_seed.columns)
            else np.array([])
        )
        p_low, p_high = stats.t_mean_ci(paired)
        there = None
        if paper is not None and {larger, smaller} <= set(paper.index):
            gap = paper.loc[larger, "final_mean"] - paper.loc[smaller, "final_mean"]
            there = ">" if gap > 0 else "<"
        rows.append(
            {"pair": (larger, smaller), "difference": (d, low, high), "here": here,
             "paper": there, "t_interval": (t_low, t_high), "t_here": _order(t_low, t_high),
             "paired_interval": (p_low, p_high), "paired_here": _order(p_low, p_high)}
        )  # fmt: skip
    return rows


def _order(low: float, high: float) -> str:
    """The order a difference's interval says: ">" above 0, "<" below, else "cannot tell"."""
    return ">" if low > 0 else "<" if high < 0 else "cannot tell"


def _alpha(k: int) -> str:
    return f"2^{k}"


def summary(
    game: str,
    scale: str,
    config: DQNConfig,
    per_seed: pd.DataFrame,
    frames: np.ndarray,
    curves: dict,
    environment: dict,
    reference,
    first_version=None,
    reused: dict | None = None,
) -> str:
    """``summary.md``: the table per α, the curve and sensitivity comparisons, and the
    preset's arm beside the committed run and the paper's first version (``first_version``:
    its digitised curves, ``minatar.FIRST_VERSION_CSV``; None: not compared); ``reused``:
    experiment.json's record of seeds taken from a replaced sweep (``_extend``)."""
    column = f"final_{minatar.WINDOW}_episodes_mean"
    seeds = int((per_seed["log2_alpha"] == MAIN_LOG2_ALPHA).sum())
    name = minatar.GAMES[game]
    limit = environment["max_steps_in_episode"]
    end = (
        f"Freeway ends as a terminal after {FREEWAY_END:,} frames, not bootstrapped (the "
        f"original's end: `max_steps_in_episode={FREEWAY_END}`, `time_limit_as_terminal=True`)"
        if game == "freeway"
        else f"no time limit (`max_steps_in_episode={limit:,}`), as in the original"
    )
    lines = [
        f"# {name}: the MinAtar paper's step-size sweep ({scale} scale)",
        "",
        f"{seeds} seeds per α × {int(frames[-1]):,} frames, `presets.MINATAR` at this budget "
        f"(`{config_changes(config)}`), the learning rate vmapped in one `jaxdqn.sweep` "
        f"compilation where memory allows. Environment: `{environment['env_id']}` (gymnax "
        f"{environment['gymnax']}), sticky actions {environment['sticky_action_prob']}, all "
        f"six actions, {end}.{_reused_sentence(reused)}",
        "",
        f"| α | mean return of the final {minatar.WINDOW} training episodes | episodes per "
        "seed | diverged |",
        "|---|---|---|---|",
    ]
    for k in LOG2_ALPHAS:
        rows = per_seed[per_seed["log2_alpha"] == k]
        episodes = rows["train_episodes"]
        lines.append(
            f"| {_alpha(k)}{' (preset)' if k == MAIN_LOG2_ALPHA else ''} | "
            f"{minatar.spread(rows[column].to_numpy())} | {int(episodes.min()):,} – "
            f"{int(episodes.max()):,} | {int(rows['diverged'].sum())} |"
        )
    lines += ["", "## Which α matches the paper's learning curve", ""]
    lines.append(
        "Each α's curve (the mean of each seed's last 100 training episodes by then, as "
        "`minatar.moving_average_curves`) against the digitised curve "
        "(docs/experiments/minatar-reference/), judged by `minatar.verdict`:"
    )
    lines.append("")
    lines.append("| frames | " + " | ".join(_alpha(k) for k in LOG2_ALPHAS) + " | agrees |")
    lines.append("|---|" + "---|" * (len(LOG2_ALPHAS) + 1))
    for row in curve_matches(game, frames, curves, reference):
        cells, agree = [], []
        for k in LOG2_ALPHAS:
            found = row["by_alpha"].get(k)
            if found is None or found["verdict"] == "not compared":
                cells.append("not compared")
                continue
            check = "" if found["t_verdict"] == found["verdict"] else f" (t: {found['t_verdict']})"
            cells.append(
                f"{found['mean']:.2f} ({found['difference'][0]:+.2f}): {found['verdict']}{check}"
            )
            if found["verdict"] == "agrees":
                agree.append(_alpha(k))
        compared = any(c != "not compared" for c in cells)
        word = ", ".join(agree) if agree else ("none" if compared else "not compared")
        lines.append(f"| {row['frames']:,} | " + " | ".join(cells) + f" | {word} |")
    first = next(
        iter(curve_matches(game, frames, curves, reference)[-1]["by_alpha"].values()), None
    )
    if first is not None and first["verdict"] == "not compared":
        lines += ["", f"Not compared: {first['reason']}."]
    lines += [
        "",
        "In brackets where it reads otherwise: the verdict of Student's t interval of the "
        "same difference (`minatar.t_difference_interval`), a check added after the first "
        f"verdicts; the rule's interval is narrower at {seeds} seeds, so such a verdict is "
        "marginal.",
    ]
    lines += ["", "## The sensitivity curve's shape", ""]
    lines.append(
        "The paper's sensitivity figure is the mean of the final 100 episodes at **5M frames**; "
        f"this run's are at {int(frames[-1]):,}, so its order of the α can differ for that "
        "reason alone. Each neighbouring pair: the difference of final scores (normal 95% "
        "interval from both standard errors), the order it says, two checks added after the "
        "first orders — Welch's t interval of the same difference, and the paired t interval "
        "of the seeds' own differences (a seed has the same keys at every α) — each with its "
        "order (an order a check does not repeat is marginal; one only a check finds is not the "
        "rule's), and the figure's:"
    )
    lines += [
        "",
        "| pair | difference [95% CI] | here | Welch's t (check) | paired t (check) "
        "| paper at 5M |",
        "|---|---|---|---|---|---|",
    ]
    for row in sensitivity_pairs(game, per_seed):
        d, low, high = row["difference"]
        interval = f"{d:+.2f} [{low:+.2f}, {high:+.2f}]" if np.isfinite(low) else f"{d:+.2f}"
        t_low, t_high = row["t_interval"]
        checks = " | ".join(
            f"[{c_low:+.2f}, {c_high:+.2f}]: {row[order]}" if np.isfinite(c_low) else "–"
            for (c_low, c_high), order in (
                (row["t_interval"], "t_here"), (row["paired_interval"], "paired_here")
            )
        )  # fmt: skip
        pair = f"{_alpha(row['pair'][0])} vs {_alpha(row['pair'][1])}"
        lines.append(
            f"| {pair} | {interval} | {row['here']} | {checks} | {row['paper'] or 'not in figure'} |"
        )
    means = per_seed.groupby("log2_alpha")[column].mean()
    paper = load_sensitivity(game)
    best_here = int(means.idxmax())
    best_paper = (
        "not in figure"
        if paper is None
        else _alpha(int(paper.loc[paper.index.isin(LOG2_ALPHAS), "final_mean"].idxmax()))
    )
    lines += [
        "",
        f"Best α here (highest mean): {_alpha(best_here)}; the figure's best of these five at "
        f"5M: {best_paper}.",
        "",
        "## The main result: 2^-12 beside the committed run",
        "",
        _beside_committed(game, per_seed[per_seed["log2_alpha"] == MAIN_LOG2_ALPHA][column]),
        "",
        "Against the paper's first version's figure, whose DQN curves are at the preset's "
        "step size (docs/experiments/minatar-reference/), by `minatar.verdict`: "
        + minatar.describe_comparison(
            minatar.comparison(
                game,
                per_seed[per_seed["log2_alpha"] == MAIN_LOG2_ALPHA][column].to_numpy(),
                int(frames[-1]),
                first_version,
            ),
            int(frames[-1]),
        ),
        "",
        "Files: `per_seed.csv` (alpha, log2_alpha, seed, final score, episodes, ...), "
        "`episodes.csv.gz` (every training episode with its α), `curves/log2_alpha<k>.csv` "
        "(each α's curve over seeds and each seed's, with the paper's digitised curve), "
        "`curve.png`, `runs/` (each α's saved run).",
    ]
    return "\n".join(lines) + "\n"


def _reused_sentence(reused: dict | None) -> str:
    """What the summary says of seeds taken from a replaced sweep (none: nothing)."""
    if not reused:
        return ""
    entry = next(iter(reused.values()))
    if not entry["repeated"]:
        return (
            f" Every seed trained here: seed {entry['checked_seed']} did not repeat the replaced "
            "sweep's bits, so none of its seeds was used."
        )
    taken = entry["seeds"]
    which = f"Seed {taken[0]} is" if len(taken) == 1 else f"Seeds {taken[0]}–{taken[-1]} are"
    return (
        f" {which} the replaced sweep's, reused: seed "
        f"{entry['checked_seed']} trained again beside the new seeds repeated its run bit for "
        "bit at every α (`experiment.json`'s `reused`)."
    )


def _beside_committed(game: str, main: pd.Series) -> str:
    committed = COMMITTED / game / "per_seed.csv"
    here = f"Here, 2^-12 over {main.size} seeds: {minatar.spread(main.to_numpy())}."
    if not committed.is_file():
        return here + f" No committed run to set it beside ({committed} is absent)."
    theirs = pd.read_csv(committed)[f"final_{minatar.WINDOW}_episodes_mean"].to_numpy()
    d, low, high = normal_difference(main.to_numpy(), theirs)
    interval = f" [95% CI {low:+.2f}, {high:+.2f}]" if np.isfinite(low) else ""
    return (
        here + f" The committed docs/experiments/minatar-full/{game}/ (the preset's 2.5e-4 under "
        "gymnax's default time limit, truncations bootstrapped) over "
        f"{theirs.size} seeds: {minatar.spread(theirs)}; the difference {d:+.2f}{interval}. "
        "Where this run has fewer frames than 500,000 the two are not at the same budget."
    )


def _figure(game: str, frames, curves: dict, reference):
    """``curve.png``: each α's curve over seeds (mean, 95% interval) and the paper's."""
    fig, axes = plots.figure()
    ax = axes[0, 0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for k in LOG2_ALPHAS:
            mean, low, high = plots.mean_and_interval(curves[k])
            (line,) = ax.plot(
                frames, mean, label=f"α = {_alpha(k)}", lw=2 if k == MAIN_LOG2_ALPHA else 1
            )
            ax.fill_between(frames, low, high, color=line.get_color(), alpha=0.15)
    paper, paper_low, paper_high = minatar.paper_at(game, frames, reference)
    if np.isfinite(paper).any():
        ax.plot(frames, paper, "k--", label="paper's DQN (digitised)")
        ax.fill_between(frames, paper_low, paper_high, color="k", alpha=0.1)
    ax.set_xlabel("frames")
    ax.set_ylabel(f"return, {minatar.WINDOW}-episode mean")
    ax.set_title(f"{minatar.GAMES[game]}: the step-size sweep")
    ax.legend(fontsize=8)
    return fig
