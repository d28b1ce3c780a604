"""The MinAtar experiment: its measures on hand-made episodes, the rule that compares it with
the paper's digitised curve, and one tiny game end to end (gymnax's Breakout)."""

from __future__ import annotations

import json
import shutil
import types
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy import stats as scipy_stats

from jaxdqn import stats
from jaxdqn.experiments import minatar, run_experiment

# An experiment (or benchmark) run end to end: in the slow part of the suite, which CI runs.
pytestmark = pytest.mark.slow


def _episodes(returns, ends, total=1_000):
    return types.SimpleNamespace(
        num_seeds=len(returns),
        config=types.SimpleNamespace(total_timesteps=total),
        episode_counts=np.array([len(r) for r in returns]),
        episode_returns=np.array(returns, np.float64),
        episode_end_steps=np.array(ends),
    )


def test_the_moving_average_at_a_frame_counts_the_episodes_finished_by_then():
    returns = [np.arange(150, dtype=float)]
    ends = [np.arange(1, 151) * 6]  # episode k ends at frame 6k
    frames, curves = minatar.moving_average_curves(_episodes(returns, ends), num_points=10)
    np.testing.assert_array_equal(frames, np.arange(100, 1001, 100))
    # By frame 100, episodes 0..15 ended: their mean; by 900 the last 100 of 0..149.
    assert curves[0, 0] == np.mean(np.arange(16))
    assert curves[0, -2] == np.mean(np.arange(50, 150))
    assert minatar.final_averages(_episodes(returns, ends))[0] == np.mean(np.arange(50, 150))


def test_the_rule_combines_both_sides_standard_errors():
    # jaxdqn's SE 1.0 (its 95% interval ±1.96), the paper's band ±0.75 (1 SE): SE 1.25.
    d, low, high = minatar.difference_interval(10.0, (8.04, 11.96), 8.0, 0.75)
    assert d == pytest.approx(2.0)
    assert (low, high) == pytest.approx((2.0 - 1.96 * 1.25, 2.0 + 1.96 * 1.25), abs=1e-3)


def test_the_t_check_is_students_interval_of_the_difference():
    finals = np.array([5.9, 7.4, 6.1, 6.8, 7.7, 6.2])
    # No spread on the paper's side: Welch's degrees of freedom are the seeds' n - 1, and the
    # interval is the t interval of jaxdqn's mean, shifted by the paper's value.
    t_low, t_high = stats.t_mean_ci(finals)
    found = minatar.t_difference_interval(finals, 6.0, 0.0)
    assert found == pytest.approx((finals.mean() - 6.0, t_low - 6.0, t_high - 6.0))
    # Equal standard errors, 6 seeds against the paper's 30 runs: df = 4 / (1/5 + 1/29).
    se = finals.std(ddof=1) / np.sqrt(6)
    d, low, high = minatar.t_difference_interval(finals, 6.0, se)
    half = scipy_stats.t.ppf(0.975, 4 / (1 / 5 + 1 / 29)) * np.sqrt(2) * se
    assert (low, high) == pytest.approx((d - half, d + half))
    # Wider than the rule's interval from the bootstrap at 6 seeds.
    _, rule_low, rule_high = minatar.difference_interval(
        finals.mean(), stats.bootstrap_mean_ci(finals), 6.0, se
    )
    assert low < rule_low and rule_high < high


@pytest.mark.parametrize(
    ("jaxdqn_mean", "ci", "paper", "half", "margin", "expected"),
    [
        (8.2, (8.0, 8.4), 8.0, 0.1, 1.0, "agrees"),  # [−0.02, +0.42] inside ±1
        (8.5, (8.3, 8.7), 8.0, 0.05, 1.0, "agrees"),  # excludes 0, but inside ±1
        (6.8, (6.5, 7.2), 8.3, 0.4, 1.0, "differs"),  # Breakout at 500k: [−2.3, −0.7]
        (18.1, (10.0, 25.7), 34.5, 1.7, 5.0, "differs"),  # Freeway at 500k
        (9.0, (6.0, 12.0), 8.0, 0.5, 1.0, "cannot tell"),  # holds 0, reaches past ±1
        (9.0, (8.0, 10.0), float("nan"), 0.5, 1.0, "not compared"),  # no reading
        (9.0, (float("nan"), float("nan")), 8.0, 0.5, 1.0, "not compared"),  # < 5 seeds
    ],
)
def test_the_verdict_hand_cases(jaxdqn_mean, ci, paper, half, margin, expected):
    assert minatar.verdict(jaxdqn_mean, ci, paper, half, margin) == expected


def test_the_paper_is_the_digitised_reference():
    reference = minatar.load_reference()
    mean, low, high = minatar.paper_at("freeway", np.array([500_000, 505_000]), reference)
    assert mean[0] == pytest.approx(34.458) and low[0] < mean[0] < high[0]
    assert 34.458 < mean[1] < float(minatar.paper_at("freeway", [510_000], reference)[0][0])
    # Where the digitiser could not read the line (under other curves), and past 5M: nan.
    assert np.isnan(minatar.paper_at("asterix", np.array([100_000]), reference)[0][0])
    assert np.isnan(minatar.paper_at("breakout", np.array([6_000_000]), reference)[0][0])
    assert np.isnan(minatar.paper_at("breakout", np.array([500_000]), None)[0][0])
    found = minatar.comparison("asterix", np.full(8, 1.0), 40_000, reference)
    assert found["verdict"] == "not compared" and "no reading at 40,000" in found["reason"]


def test_spread_gives_no_interval_under_five_values():
    assert minatar.spread(np.array([1.0, 2.0])) == "values 1.00, 2.00 (no interval under 5)"
    assert "[" in minatar.spread(np.arange(6.0))


def test_the_verdict_judges_the_mean_the_table_prints():
    # Freeway's eight finals: their float32 mean is 18.114999..., their float64 mean 18.115.
    finals = np.array([1.48, 10.81, 21.04, 32.61, 0.1, 19.94, 30.63, 28.31], np.float32)
    assert f"{float(np.nanmean(finals)):.2f}" == "18.11"
    assert minatar.spread(finals).startswith("18.12 ± ")
    found = minatar.comparison("freeway", finals, 500_000, minatar.load_reference())
    assert found["mean"] == minatar.final_mean(finals) and f"{found['mean']:.2f}" == "18.12"
    assert found["verdict"] == "differs"


def test_game_is_refused_for_other_experiments_and_checked(tmp_path):
    with pytest.raises(ValueError, match="experiment 'tank' takes no game"):
        run_experiment("tank", tmp_path / "t", scale="tiny", game="breakout")
    with pytest.raises(ValueError, match="game must be one of breakout"):
        run_experiment("minatar", tmp_path / "m", scale="tiny", game="pong")
    assert not (tmp_path / "m").exists()


def test_a_tiny_game_end_to_end_and_the_overview(tmp_path):
    pytest.importorskip("gymnax")
    out = tmp_path / "minatar" / "breakout"
    run_experiment("minatar", out, seeds=2, scale="tiny", progress=False, game="breakout")
    per_seed = pd.read_csv(out / "per_seed.csv")
    assert len(per_seed) == 2 and per_seed.notna().all().all()
    curve = pd.read_csv(out / "curve.csv")
    assert list(curve.columns[:7]) == [
        "frames", "mean", "ci95_low", "ci95_high", "paper_mean", "paper_band_low",
        "paper_band_high",
    ]  # fmt: skip
    assert curve["frames"].iloc[-1] == 1_500
    episodes = pd.read_csv(out / "episodes.csv.gz")
    assert list(episodes.columns) == ["seed", "episode", "end_frame", "length", "return"]
    assert sorted(episodes["seed"].unique()) == [0, 1]
    assert (episodes.groupby("seed").size().to_numpy() == per_seed["train_episodes"]).all()
    assert (per_seed["longest_episode"] == episodes.groupby("seed")["length"].max()).all()
    with Image.open(out / "curve.png") as image:
        assert image.format == "PNG"
    with Image.open(out / "agent.gif") as image:
        assert getattr(image, "n_frames", 1) > 1
    text = (out / "summary.md").read_text()
    assert "no interval under 5" in text and "## Protocol differences" in text
    assert not (out / "checkpoint").exists()
    record = json.loads((out / "experiment.json").read_text())  # the resolved settings
    assert record["game"] == "breakout" and record["runs"]["breakout"]["seeds"] == [0, 1]
    assert record["environment"] == {
        "env_id": "gymnax:Breakout-MinAtar",
        "gymnax": metadata.version("gymnax"),
        "sticky_action_prob": 0.1,
        "use_minimal_action_set": False,
        "max_steps_in_episode": 1000,
    }
    assert "`gymnax:Breakout-MinAtar` (gymnax " in text and "reached the time limit" in text
    assert "not compared: the digitised figure has no reading at 1,500 frames" in text
    assert record["runs"]["breakout"]["config"]["total_timesteps"] == 1_500
    overview = minatar.overview(tmp_path / "minatar")
    assert "| Breakout-MinAtar | 2 × 1,500 |" in overview
    assert "| Asterix-MinAtar | not run |" in overview


def test_the_committed_summaries_are_what_their_files_give(tmp_path):
    """docs/experiments/minatar-full: each game's summary.md and the overview, rewritten from
    the committed per_seed.csv, curve.csv and experiment.json with this version's reference
    and rule, equal the committed ones."""
    committed = Path(__file__).resolve().parents[2] / "docs" / "experiments" / "minatar-full"
    copy = tmp_path / "minatar-full"
    shutil.copytree(committed, copy)
    for game in minatar.GAMES:
        text = minatar.summarize(copy / game)
        assert text == (committed / game / "summary.md").read_text(), game
    overview = minatar.overview(copy)
    assert overview == (committed / "summary.md").read_text()
    assert "| Freeway-MinAtar | 8 × 500,000 |" in overview and "| 34.46 ± 1.74 |" in overview
    # The first version's figure, at the preset's step size: Breakout agrees there.
    assert "| 6.72 ± 0.20 | +0.11 [-0.40, +0.62] | agrees (margin ±1) |" in overview
    # The t check: Space Invaders' agreement is marginal, the docs say so.
    assert "| agrees (margin ±4.3) | [-1.43, +4.32]: cannot tell |" in overview
