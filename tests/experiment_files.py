"""What the tank, acrobot and reach-er-tn experiments promise to write, and its checks.

Each experiment runs end to end at the "tiny" scale in its own test module
(`tests/experiments/test_experiment_{tank,acrobot,reach}.py`), so that pytest-xdist, which
gives a worker one file at a time, runs the three on both workers.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from PIL import Image

from jaxdqn.experiments import run_experiment

SEEDS = 2

PROMISED: dict[str, dict[str, list[str]]] = {
    "tank": {
        "png": [
            "level_random.png",
            "level_trained.png",
            "setpoint_change.png",
            "learning_curve.png",
        ],
        "gif": ["trained_episode.gif"],
    },
    "acrobot": {
        "png": [
            f"{prefix}{name}.png"
            for prefix in ("", "example_")
            for name in ("score_per_episode", "learning_curve", "performance_profile")
        ],
        "gif": [],
    },
    "reach-er-tn": {
        "png": [
            "vec_reward_comparison.png",
            "image_reward_comparison.png",
            "final_returns.png",
            "reward_functions.png",
        ],
        "gif": [
            f"{kind}_trajectories_ER_{er}_TN_{tn}.gif"
            for kind in ("vec", "image")
            for er in (True, False)
            for tn in (True, False)
        ],
    },
}
#: per_seed.csv's rows. Acrobot: two configs (Keras-RL's defaults and its example's) × two
#: explorations; reach-er-tn: the ER × TN cells for vectors and images.
CSV_ROWS = {"tank": SEEDS, "acrobot": 4 * SEEDS, "reach-er-tn": 8 * SEEDS}
#: Cached sub-runs. reach-er-tn: 8 cells, and one run per reward function (one budget at
#: tiny scale).
SUB_RUNS = {"reach-er-tn": 8 + 3}


def run_tiny(name: str, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("experiments") / name
    run_experiment(name, out, seeds=SEEDS, scale="tiny", progress=False)
    return out


def check_figures_open(name: str, out: Path) -> None:
    for file in PROMISED[name]["png"]:
        with Image.open(out / file) as image:
            assert image.format == "PNG", file
            assert image.size[0] > 100 and image.size[1] > 100, file
    for file in PROMISED[name]["gif"]:
        with Image.open(out / file) as image:
            assert image.format == "GIF", file
            assert getattr(image, "n_frames", 1) > 1, file


def check_per_seed_csv(name: str, out: Path) -> None:
    frame = pd.read_csv(out / "per_seed.csv")
    assert len(frame) == CSV_ROWS[name]
    assert "seed" in frame.columns
    assert frame.select_dtypes("number").notna().all().all()


def check_summary_has_table_and_finding(out: Path) -> None:
    text = (out / "summary.md").read_text()
    assert text.strip()
    assert "|---" in text, "summary.md has no table"
    assert "## Finding" in text
    finding = text.split("## Finding")[1].split("Figures:")[0]
    assert len(finding.strip()) > 100, "the finding is not stated in words"


def check_finished_sub_runs_are_kept(name: str, out: Path) -> None:
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs, "no cached sub-runs"
    assert all((out / "runs" / run / "manifest.json").exists() for run in runs)
    if name in SUB_RUNS:
        assert len(runs) == SUB_RUNS[name]


def check_promised_files(name: str, out: Path) -> None:
    """Every check above, in one test per experiment: its figures, per_seed.csv, summary and
    cached sub-runs."""
    check_figures_open(name, out)
    check_per_seed_csv(name, out)
    check_summary_has_table_and_finding(out)
    check_finished_sub_runs_are_kept(name, out)
