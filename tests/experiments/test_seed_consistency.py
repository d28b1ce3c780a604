"""The Lunar Lander seed-consistency experiment at the tiny scale, and its solve readings."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from jaxdqn.experiments import run_experiment
from jaxdqn.experiments.acrobot_gym_vs_jax import LABELS, VARIANTS, curve_differences
from jaxdqn.experiments.seed_consistency import (
    LEARNING_STARTS,
    TRAIN_FREQS,
    episodes_to_solve,
    median_to_solve,
    open_setting,
    solved_text,
)
from jaxdqn.stats import curves_permutation_test, max_t


def test_episodes_to_solve_readings():
    returns = np.concatenate([np.full(50, 0.0), [250.0], np.full(149, 210.0)])
    avg100, first200 = episodes_to_solve(returns)
    assert first200 == 51
    # avg100 is the last episode of the first 100-episode window whose mean reaches 200.
    window = np.convolve(returns, np.ones(100) / 100, mode="valid")
    assert avg100 == np.flatnonzero(window >= 200)[0] + 100
    assert math.isnan(episodes_to_solve(np.full(300, 100.0))[0])
    assert math.isnan(episodes_to_solve(np.full(50, 300.0))[0])  # fewer than 100 episodes


def test_unsolved_seeds_count_above_the_solved_and_few_values_get_no_interval():
    nan = math.nan
    # 6 of 10 solved: the median over all ten is the 5th and 6th smallest, both solved.
    six = np.array([300, 400, nan, 500, 600, nan, 700, nan, 800, nan], np.float64)
    assert median_to_solve(six) == 750  # (700 + 800) / 2
    # 5 of 10: the 6th smallest is a seed that never solved, so the median is not reached.
    assert median_to_solve(np.array([1, 2, 3, 4, 5, nan, nan, nan, nan, nan])) == math.inf
    assert solved_text(np.array([791.0, nan, 1119.0])) == "values 791, 1119"
    assert solved_text(np.array([nan, 904.0])) == "value 904"
    assert solved_text(np.array([nan, nan])) == "–"
    assert solved_text(six).startswith("mean 550 [")


@pytest.mark.skipif(
    importlib.util.find_spec("Box2D") is None, reason="Box2D is not installed (gymnasium[box2d])"
)
def test_tiny_experiment_writes_every_file(tmp_path):
    out = tmp_path / "lunar"
    run_experiment("seed-consistency", out, seeds=2, scale="tiny", progress=False)
    for name in ("score_per_episode.png", "episodes_to_solve.png", "epsilon_per_episode.png"):
        with Image.open(out / name) as image:
            assert image.format == "PNG" and image.size[0] > 100
    frame = pd.read_csv(out / "per_seed.csv")
    assert list(frame.seed) == [0, 1] and (frame.episodes > 0).all()
    # Every open setting, each with the statistics' seeds and the report's seed 42 beside them.
    sensitivity = pd.read_csv(out / "sensitivity.csv")
    cells = sensitivity.groupby(["train_freq", "learning_starts"]).seed.apply(list)
    assert dict(cells) == {(tf, ls): [0, 1, 42] for tf in TRAIN_FREQS for ls in LEARNING_STARTS}
    main = sensitivity[(sensitivity.train_freq == 4) & (sensitivity.learning_starts == 64)]
    assert main.episodes.tolist()[:2] == frame.episodes.tolist()
    # A setting is a different run: learning every step changes what the seeds do.
    other = sensitivity[(sensitivity.train_freq == 1) & (sensitivity.learning_starts == 64)]
    assert not np.array_equal(main.best_return, other.best_return)
    summary = (out / "summary.md").read_text()
    assert "first episode ≥ 200" in summary and "0/2 seeds" in summary
    assert "## The open settings" in summary and "Seed 42" in summary


def test_curve_differences_see_a_shift_and_not_noise():
    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 1.0, (32, 5))
    same = curve_differences(a, a[::-1])  # the same seeds' values in another order
    shifted = curve_differences(a, a[::-1] + 3.0)
    assert np.allclose(same[:, 0], 0.0) and ((same[:, 1] < 0) & (0 < same[:, 2])).all()
    assert np.allclose(shifted[:, 0], -3.0) and (shifted[:, 2] < 0).all()
    a[:, 0] = np.nan  # a bin no seed reached has no interval
    assert np.isnan(curve_differences(a, a)[0]).all()


def test_curves_permutation_test_holds_its_level_and_sees_a_shift():
    rng = np.random.default_rng(0)
    # Under the null (one distribution, points correlated through shared seeds), p < 0.05 in
    # about 5% of experiments: 400 experiments put the rate within [2%, 8.5%] unless the test
    # is off (binomial, 99.9%).
    p_values = []
    for trial in range(400):
        seeds = rng.normal(0.0, 1.0, (20, 1)) + rng.normal(0.0, 0.5, (20, 6))
        p_values.append(
            curves_permutation_test(seeds[:8], seeds[8:], permutations=99, seed=trial)[1]
        )
    assert 0.02 <= np.mean(np.array(p_values) < 0.05) <= 0.085
    a, b = rng.normal(0.0, 1.0, (16, 6)), rng.normal(0.0, 1.0, (40, 6))
    b[:, 3] += 2.0  # one point shifted by two standard deviations
    statistic, p = curves_permutation_test(a, b, permutations=999)
    assert statistic == max_t(a, b) > 4 and p == 1 / 1000
    a[:, 0] = np.nan  # a point one side never reached is left out, not a nan statistic
    assert max_t(a, b) == statistic
    assert np.isnan(curves_permutation_test(a[:, :1], b[:, :1])).all()


def test_tiny_acrobot_both_ways_writes_every_file(tmp_path):
    out = tmp_path / "acrobot"
    run_experiment("acrobot-gym-vs-jax", out, seeds=2, scale="tiny", progress=False)
    for name in ("learning_curves.png", "episodes_to_solve.png"):
        with Image.open(out / name) as image:
            assert image.format == "PNG" and image.size[0] > 100
    frame = pd.read_csv(out / "per_seed.csv")
    assert sorted(frame.env.unique()) == sorted(["gymnasium", "jax", *VARIANTS])
    # Every seed of every arm: Gymnasium 2 × 2, the port 5 × 2, each variant 2.
    expected = {"gymnasium": 4, "jax": 10, **dict.fromkeys(VARIANTS, 2)}
    for arm, count in expected.items():
        assert list(frame[frame.env == arm].seed) == list(range(count)), arm
    assert (frame.episodes > 0).all() and frame.final_return.notna().all()
    # Same dynamics, different random streams: the seeds' runs are not copies of each other.
    assert not np.array_equal(
        frame[frame.env == "jax"].final_return, frame[frame.env == "gymnasium"].final_return
    )
    summary = (out / "summary.md").read_text()
    assert "## Finding" in summary
    for arm in ("jax", *VARIANTS):
        assert f"| {LABELS[arm]} |" in summary
    assert "The rule, fixed before the full run" in summary
    assert (
        "| Gymnasium (host-stepped) | 4 |" in summary and "| jaxdqn pure-JAX port | 10 |" in summary
    )


def test_open_setting_keeps_the_soft_update_at_every_learning_step():
    from jaxdqn.experiments.seed_consistency import BUDGETS

    config = open_setting(BUDGETS["full"], train_freq=1, learning_starts=1_000)
    assert (config.train_freq, config.target_update_interval, config.learning_starts) == (
        1,
        1,
        1_000,
    )
    assert config.tau == BUDGETS["full"].tau and config.total_timesteps == 600_000
