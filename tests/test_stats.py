"""``jaxdqn.stats``: the statistics every summary reports, against their definitions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as scipy_stats

from jaxdqn import stats


def test_iqm_is_the_mean_of_the_middle_half():
    values = np.array([100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -100.0])
    # Sorted: -100, 1, 2, 3, 4, 5, 6, 100; the middle half is 2, 3, 4, 5.
    assert stats.iqm(values) == pytest.approx(3.5)
    rows = np.stack([values, values + 1])
    np.testing.assert_allclose(stats.iqm(rows, axis=1), [3.5, 4.5])


def test_bootstrap_interval_is_the_percentiles_of_resampled_statistics():
    values = np.random.default_rng(1).normal(size=40)
    low, high = stats.bootstrap_ci(values, np.mean, resamples=500, seed=3)
    picks = np.random.default_rng(3).integers(0, 40, size=(500, 40))
    expected = np.quantile(values[picks].mean(axis=1), [0.025, 0.975])
    np.testing.assert_allclose([low, high], expected)
    assert stats.bootstrap_mean_ci(values, resamples=500, seed=3) == (low, high)
    # Row-wise statistics and the one-call-per-resample path give the same numbers.
    per_call = stats.bootstrap_ci(values, lambda x: float(np.median(x)), resamples=500, seed=3)
    assert per_call == stats.bootstrap_ci(values, np.median, resamples=500, seed=3)


def test_a_normal_mean_interval_covers_about_95_percent():
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(200):
        sample = rng.normal(size=30)
        low, high = stats.bootstrap_mean_ci(sample, resamples=400, seed=int(rng.integers(1e9)))
        covered += low <= 0.0 <= high
    assert 0.88 <= covered / 200 <= 0.99


def test_the_t_interval_is_students_and_wider_than_the_bootstrap_at_eight_seeds():
    """At 8 normal seeds the t interval covers about 95%, the percentile bootstrap less: the
    reason the rainbow-minatar summary shows both."""
    values = np.array([1.2, -0.3, 0.8, 2.1, 0.4, 1.7, -0.6, 0.9])
    low, high = stats.t_mean_ci(values)
    half = scipy_stats.t.ppf(0.975, 7) * values.std(ddof=1) / np.sqrt(8)
    np.testing.assert_allclose([low, high], [values.mean() - half, values.mean() + half])
    rng = np.random.default_rng(2)
    t_covered = boot_covered = 0
    for _ in range(400):
        sample = rng.normal(size=8)
        low, high = stats.t_mean_ci(sample)
        t_covered += low <= 0.0 <= high
        low, high = stats.bootstrap_mean_ci(sample, resamples=400, seed=int(rng.integers(1e9)))
        boot_covered += low <= 0.0 <= high
    assert 0.92 <= t_covered / 400 <= 0.98
    assert boot_covered < t_covered
    assert all(np.isnan(stats.t_mean_ci(np.array([1.0]))))


def test_welchs_interval_is_the_difference_with_welch_satterthwaite_degrees_of_freedom():
    a, b = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), np.array([2.0, 2.5, 3.0, 10.0])
    va, vb = a.var(ddof=1) / 6, b.var(ddof=1) / 4
    df = (va + vb) ** 2 / (va**2 / 5 + vb**2 / 3)
    half = scipy_stats.t.ppf(0.975, df) * np.sqrt(va + vb)
    d = a.mean() - b.mean()
    np.testing.assert_allclose(stats.welch_t_difference_ci(a, b), [d - half, d + half])
    assert all(np.isnan(stats.welch_t_difference_ci(a, np.array([1.0]))))
    # From the two sides' summaries (a paper known by its band): the same interval.
    sides = ((np.sqrt(va), 6), (np.sqrt(vb), 4))
    np.testing.assert_allclose(stats.welch_t_interval(d, sides), [d - half, d + half])
    assert stats.welch_t_interval(1.5, ((0.0, 8), (0.0, 30))) == (1.5, 1.5)


def test_fewer_than_two_values_have_no_interval():
    assert all(np.isnan(stats.bootstrap_mean_ci(np.array([1.0]))))
    summary = stats.summarize(np.array([2.0]))
    assert summary["mean"] == 2.0 and all(np.isnan(summary["mean_ci"]))


def test_summarize_reports_each_statistic_with_its_interval():
    values = np.arange(16, dtype=np.float64)
    summary = stats.summarize(values)
    assert summary["mean"] == 7.5 and summary["median"] == 7.5 and summary["num_seeds"] == 16
    assert summary["q25"] == pytest.approx(3.75) and summary["q75"] == pytest.approx(11.25)
    for key in ("mean", "median", "iqm"):
        low, high = summary[f"{key}_ci"]
        assert low < summary[key] < high


def test_max_t_is_welchs_statistic_at_the_most_different_point():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(6, 5)), rng.normal(size=(7, 5)) + np.array([0, 0, 3, 0, 0])
    welch = scipy_stats.ttest_ind(a, b, axis=0, equal_var=False).statistic
    assert stats.max_t(a, b) == pytest.approx(np.abs(welch).max())
    a[:5, 2] = np.nan  # one value left at that point: it no longer counts
    assert stats.max_t(a, b) == pytest.approx(np.abs(np.delete(welch, 2)).max())


def test_the_permutation_test_rejects_shifted_curves_and_not_equal_ones():
    rng = np.random.default_rng(4)
    same = stats.curves_permutation_test(
        rng.normal(size=(10, 8)), rng.normal(size=(10, 8)), permutations=400
    )
    shifted = stats.curves_permutation_test(
        rng.normal(size=(10, 8)), rng.normal(size=(10, 8)) + 2.0, permutations=400
    )
    assert same[1] > 0.05
    assert shifted[1] < 0.01  # no permutation of 400 comes near a shift of 2 SD
