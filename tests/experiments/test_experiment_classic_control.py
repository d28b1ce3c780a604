"""The classic-control experiment: its consistency rule, and every arm end to end at the
tiny scale (the host-stepped Gymnasium arm included)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from PIL import Image

from jaxdqn import presets
from jaxdqn.experiments import classic_control, run_experiment


def test_the_consistency_rule_is_two_standard_errors_of_the_difference():
    values = np.array([490.0, 500.0, 500.0, 480.0, 500.0, 495.0])
    difference, bound, ok = classic_control.consistent(values, 498.38, 2.29)
    expected = 2 * np.sqrt(values.var(ddof=1) / 6 + 2.29**2 / 3)
    assert difference == values.mean() - 498.38 and bound == expected and ok
    assert not classic_control.consistent(values - 100, 498.38, 2.29)[2]


def test_the_full_scale_is_cleanrls_run():
    assert classic_control.arm_config("full") == presets.CLEANRL


def test_every_arm_end_to_end(tmp_path):
    out = tmp_path / "cc"
    run_experiment("classic-control", out, seeds=2, scale="tiny", progress=False)
    per_seed = pd.read_csv(out / "per_seed.csv")
    assert sorted(per_seed["arm"].unique()) == sorted(classic_control.ARMS)
    assert len(per_seed) == 2 * len(classic_control.ARMS)
    curves = pd.read_csv(out / "curves.csv")
    assert set(curves["arm"]) == set(classic_control.ARMS)
    with Image.open(out / "learning_curves.png") as image:
        assert image.format == "PNG"
    text = (out / "summary.md").read_text()
    assert text.count("| CartPole-v1") == 2 and "(under 5 seeds)" in text
