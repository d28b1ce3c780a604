"""The MinAtar experiment: its measures on hand-made episodes, the paper's reading, and one
tiny game end to end (gymnax's Breakout)."""

from __future__ import annotations

import json
import types

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from jaxdqn.experiments import minatar, run_experiment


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


def test_the_verdict_uses_the_paper_reading_and_its_error():
    assert "within" in minatar.verdict("breakout", 8.0, 500_000)  # 8.5 ± 1
    assert "below" in minatar.verdict("breakout", 7.0, 500_000)
    assert "above" in minatar.verdict("space_invaders", 40.0, 500_000)  # 25 ± 3
    assert "not compared" in minatar.verdict("asterix", 1.0, 40_000)
    assert minatar.paper_at("freeway", np.array([375_000]))[0] == pytest.approx(23.75)


def test_spread_gives_no_interval_under_five_values():
    assert minatar.spread(np.array([1.0, 2.0])) == "values 1.00, 2.00 (no interval under 5)"
    assert "[" in minatar.spread(np.arange(6.0))


def test_the_verdict_judges_the_mean_the_table_prints():
    # Freeway's eight finals: their float32 mean is 18.114999..., their float64 mean 18.115.
    finals = np.array([1.48, 10.81, 21.04, 32.61, 0.1, 19.94, 30.63, 28.31], np.float32)
    assert f"{float(np.nanmean(finals)):.2f}" == "18.11"
    assert minatar.spread(finals).startswith("18.12 ± ")
    assert minatar.verdict("freeway", minatar.final_mean(finals), 500_000).startswith("18.12 ")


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
    assert list(curve.columns[:5]) == ["frames", "mean", "ci95_low", "ci95_high", "paper_read"]
    assert curve["frames"].iloc[-1] == 1_500
    with Image.open(out / "curve.png") as image:
        assert image.format == "PNG"
    with Image.open(out / "agent.gif") as image:
        assert getattr(image, "n_frames", 1) > 1
    text = (out / "summary.md").read_text()
    assert "no interval under 5" in text and "## Protocol differences" in text
    assert not (out / "checkpoint").exists()
    record = json.loads((out / "experiment.json").read_text())  # the resolved settings
    assert record["game"] == "breakout" and record["runs"]["breakout"]["seeds"] == [0, 1]
    assert record["runs"]["breakout"]["config"]["total_timesteps"] == 1_500
    overview = minatar.overview(tmp_path / "minatar")
    assert "| Breakout-MinAtar | 2 × 1,500 |" in overview
    assert "| Asterix-MinAtar | not run |" in overview
