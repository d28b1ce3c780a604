"""The committed digitisation of the MinAtar paper's figures (docs/experiments/minatar-reference/,
written by benchmarks/minatar_reference.py): its readings agree with what a reader can check
without the figures' pixels, on the committed CSVs alone."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "docs" / "experiments" / "minatar-reference"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location(
        "minatar_reference", ROOT / "benchmarks" / "minatar_reference.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def readings(script):
    return (
        script.read_csv(REFERENCE / "learning_curves.csv"),
        script.read_csv(REFERENCE / "sensitivity.csv"),
    )


def test_the_committed_readings_pass_the_scripts_check(script, readings):
    """Each curve's 5M end equals the sensitivity figure's point at the game's best step size
    within the drawn widths, and the hand readings hold (Freeway 34.6 at 500k)."""
    assert script.check(*readings) == []


def test_each_curves_end_is_the_best_step_size_not_the_presets_for_three_games(script, readings):
    ends = {e["game"]: e for e in script.end_points(*readings)}
    assert set(ends) == set(script.GAMES)
    for game in ("seaquest", "breakout", "asterix"):
        assert script.PRESET_LOG2_STEP not in ends[game]["within"], game
    assert int(ends["breakout"]["best"]["log2_step_size"]) == -9
    assert int(ends["asterix"]["best"]["log2_step_size"]) == -13


def test_every_reading_lies_in_its_drawn_extent(readings):
    for rows in readings:
        for row in rows:
            value = float(row.get("mean", row.get("final_mean")))
            assert float(row["band_low"]) <= value <= float(row["band_high"]), row


def test_the_learning_curves_sit_on_the_10k_grid_and_freeway_is_read_throughout(readings):
    learning, _ = readings
    frames = np.array([int(r["frames"]) for r in learning if r["game"] == "freeway"])
    np.testing.assert_array_equal(frames, np.arange(10_000, 5_000_001, 10_000))
    at_500k = [r for r in learning if r["game"] == "freeway" and int(r["frames"]) == 500_000]
    assert 32.0 < float(at_500k[0]["band_low"]) < float(at_500k[0]["band_high"]) < 37.0


def test_the_experiments_constants_are_the_readings(script, readings):
    """``minatar.PAPER_STEP_SIZES`` and ``EQUIVALENCE_MARGIN`` (a tenth of the curve's 5M end)
    are copied from these readings; a new reading that changes them fails here."""
    from jaxdqn.experiments import minatar

    ends = {e["game"]: e for e in script.end_points(*readings)}
    for game in minatar.GAMES:
        best, within = minatar.PAPER_STEP_SIZES[game]
        assert best == int(ends[game]["best"]["log2_step_size"]), game
        assert within == tuple(ends[game]["within"]), game
        margin = round(0.1 * float(ends[game]["end"]["mean"]), 1)
        assert minatar.EQUIVALENCE_MARGIN[game] == margin, game
    assert minatar.REFERENCE_CSV == REFERENCE / "learning_curves.csv"


def test_the_first_versions_curves_end_at_the_presets_step_size(script, readings):
    """The first version's figure (``learning_curves_first_version.csv``) is at the preset's
    step size: where the sweep separates 2^-12 from the later curves' step size (Seaquest,
    Asterix) its ends lie nearest 2^-12, and the later curves' ends lie far from them."""
    learning, sensitivity = readings
    first = script.read_csv(REFERENCE / "learning_curves_first_version.csv")
    assert script.check(learning, sensitivity, first) == []
    ends = {e["game"]: e for e in script.first_version_ends(first, sensitivity)}
    for game in ("seaquest", "asterix"):
        assert int(ends[game]["nearest"]["log2_step_size"]) == script.PRESET_LOG2_STEP
        later = script.learning_at(learning, game, 5_000_000)
        assert float(later["mean"]) - float(ends[game]["end"]["mean"]) > 3, game
    for row in first:
        assert float(row["band_low"]) <= float(row["mean"]) <= float(row["band_high"]), row
