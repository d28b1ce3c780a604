"""Statistics over seeds: mean, median and interquartile mean (IQM) with 95% bootstrap
intervals, by rliable's definitions, written here because rliable 1.2.0 fails on import beside
pandas 3 (its dependency ``arch`` 7.2.0 calls pandas' ``deprecate_kwarg`` with the pandas-2
signature: ``TypeError: deprecate_kwarg() missing 1 required positional argument:
'new_arg_name'``)."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as scipy_stats


def iqm(values: np.ndarray, axis: int | None = None) -> float | np.ndarray:
    """The mean of the middle 50% of seeds (scipy's ``trim_mean(x, 0.25)``, as rliable);
    along ``axis`` if given, else over all values."""
    result = scipy_stats.trim_mean(np.asarray(values, np.float64), 0.25, axis=axis)
    return float(result) if axis is None else result


# Statistics that take ``axis=``: a bootstrap computes them for every resample in one call
# (2,000 calls of scipy's trim_mean took 0.7 s; one call over the rows gives equal floats).
_ROW_WISE = (np.mean, np.median, iqm)


def bootstrap_ci(
    values: np.ndarray, statistic, *, resamples: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    values = np.asarray(values, np.float64)
    if values.size < 2:
        return float("nan"), float("nan")
    picks = _resamples(values.size, resamples, seed)
    if statistic in _ROW_WISE:  # one call over all resamples, the same numbers bit for bit
        estimates = statistic(values[picks], axis=1)
    else:
        estimates = np.array([statistic(values[p]) for p in picks])
    return _percentile_interval(estimates, level)


def summarize(per_seed: np.ndarray) -> dict:
    """Mean, median, IQM (each with a 95% bootstrap interval) and quartiles of ``per_seed``.

    For one setting (one task), the stratified bootstrap of Agarwal et al. (2021) reduces to
    resampling seeds with replacement, which is what this does, with a fixed generator so
    that a summary is reproducible.
    """
    per_seed = np.asarray(per_seed, np.float64)
    out = {
        "mean": float(per_seed.mean()),
        "median": float(np.median(per_seed)),
        "iqm": iqm(per_seed),
        "q25": float(np.quantile(per_seed, 0.25)),
        "q75": float(np.quantile(per_seed, 0.75)),
        "num_seeds": int(per_seed.size),
    }
    out["mean_ci"] = bootstrap_ci(per_seed, np.mean)
    out["median_ci"] = bootstrap_ci(per_seed, np.median)
    out["iqm_ci"] = bootstrap_ci(per_seed, iqm)
    return out


def bootstrap_mean_ci(
    values: np.ndarray, *, resamples: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """``bootstrap_ci(values, np.mean)``, vectorised: the same resamples, the same interval."""
    values = np.asarray(values, np.float64)
    if values.size < 2:
        return float("nan"), float("nan")
    return _percentile_interval(
        values[_resamples(values.size, resamples, seed)].mean(axis=1), level
    )


def t_mean_ci(values: np.ndarray, *, level: float = 0.95) -> tuple[float, float]:
    """Student's t interval for the mean of ``values``: wider than the percentile bootstrap
    at a few seeds, where the bootstrap covers less than its level."""
    values = np.asarray(values, np.float64)
    if values.size < 2:
        return float("nan"), float("nan")
    half = scipy_stats.t.ppf(0.5 + level / 2, values.size - 1) * scipy_stats.sem(values)
    return float(values.mean() - half), float(values.mean() + half)


def welch_t_difference_ci(
    a: np.ndarray, b: np.ndarray, *, level: float = 0.95
) -> tuple[float, float]:
    """Welch's t interval for ``mean(a) - mean(b)`` (scipy's unequal-variance ``ttest_ind``);
    nan with fewer than 2 values on a side."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    found = scipy_stats.ttest_ind(a, b, equal_var=False).confidence_interval(level)
    return float(found.low), float(found.high)


def welch_t_interval(
    difference: float, sides: tuple[tuple[float, int], tuple[float, int]], *, level: float = 0.95
) -> tuple[float, float]:
    """Welch's t interval around ``difference`` from each side's ``(standard error, count)``:
    ``welch_t_difference_ci`` where a side is known only by its summary (a paper's band).
    Both standard errors 0: the interval is the difference itself."""
    se = math.hypot(sides[0][0], sides[1][0])
    if se == 0.0:
        return float(difference), float(difference)
    df = se**4 / sum(e**4 / (n - 1) for e, n in sides)
    half = float(scipy_stats.t.ppf(0.5 + level / 2, df)) * se
    return float(difference - half), float(difference + half)


def _resamples(size: int, resamples: int, seed: int) -> np.ndarray:
    """Indices ``[resamples, size]`` of the seeds drawn with replacement (a fixed generator)."""
    return np.random.default_rng(seed).integers(0, size, size=(resamples, size))


def _percentile_interval(estimates: np.ndarray, level: float) -> tuple[float, float]:
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(estimates, [tail, 1.0 - tail])
    return float(low), float(high)


def max_t(a: np.ndarray, b: np.ndarray, *, min_seeds: int = 2) -> np.ndarray:
    """The largest over points of Welch's |t| between two sets of curves, ``a [..., Sa, P]``
    and ``b [..., Sb, P]`` (nan: a seed has no value at that point): ``|mean a − mean b|``
    over its standard error, at the points where each side has ``min_seeds`` values and the
    error is positive. ``[...]``; -inf where no point qualifies."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)

    def moments(x):
        seen = np.isfinite(x)
        count = seen.sum(axis=-2)
        values = np.where(seen, x, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = values.sum(axis=-2) / count
            spread = np.where(seen, values - mean[..., None, :], 0.0)
            var = (spread**2).sum(axis=-2) / (count - 1)
        return count, mean, var

    (na, ma, va), (nb, mb, vb) = moments(a), moments(b)
    with np.errstate(invalid="ignore", divide="ignore"):
        error = np.sqrt(va / na + vb / nb)
        t = np.abs(ma - mb) / error
    valid = (na >= min_seeds) & (nb >= min_seeds) & (error > 0)
    return np.where(valid, t, -np.inf).max(axis=-1)


def curves_permutation_test(
    a: np.ndarray, b: np.ndarray, *, permutations: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """Are two sets of learning curves, ``a [Sa, P]`` and ``b [Sb, P]`` (one row per seed, nan
    where a seed has no value), draws of one distribution? ``(statistic, p_value)``.

    The statistic is ``max_t``: the largest Welch |t| over the P points. Its null
    distribution comes from scipy's ``permutation_test``: the seeds' whole curves are
    reassigned between the two sets at random, ``permutations`` times, so the dependence of
    the points through shared seeds is kept, and no correction for the P points is needed.
    The p-value is scipy's, ``(1 + #{permuted ≥ observed}) / (1 + permutations)``. nan when no
    point has two values on each side.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    pooled = np.concatenate([a, b])
    observed = float(max_t(a, b))
    if not np.isfinite(observed):
        return float("nan"), float("nan")

    def statistic(x, y, axis):  # seed indices [..., Sa] and [..., Sb] -> [...]
        rows = lambda i: pooled[np.moveaxis(i, axis, -1).astype(np.int64)]  # noqa: E731
        return max_t(rows(x), rows(y))

    result = scipy_stats.permutation_test(
        (np.arange(len(a)), np.arange(len(a), len(pooled))),
        statistic,
        permutation_type="independent",
        vectorized=True,
        n_resamples=permutations,
        alternative="greater",
        batch=500,
        rng=np.random.default_rng(seed),
    )
    return observed, float(result.pvalue)
