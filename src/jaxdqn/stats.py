"""Statistics over seeds: mean, median and interquartile mean (IQM) with 95% bootstrap
intervals, by rliable's definitions, written here because rliable 1.2.0 fails on import beside
pandas 3 (its dependency ``arch`` 7.2.0 calls pandas' ``deprecate_kwarg`` with the pandas-2
signature: ``TypeError: deprecate_kwarg() missing 1 required positional argument:
'new_arg_name'``)."""

from __future__ import annotations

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


def _resamples(size: int, resamples: int, seed: int) -> np.ndarray:
    """Indices ``[resamples, size]`` of the seeds drawn with replacement (a fixed generator)."""
    return np.random.default_rng(seed).integers(0, size, size=(resamples, size))


def _percentile_interval(estimates: np.ndarray, level: float) -> tuple[float, float]:
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(estimates, [tail, 1.0 - tail])
    return float(low), float(high)
