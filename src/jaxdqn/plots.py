"""Figures shared by the experiments: curves over seeds with 95% intervals, moving averages."""

from __future__ import annotations

# No backend is forced: a notebook keeps its inline figures, and a machine without a display
# falls back to Agg by itself; experiments only save figures and close them.
import matplotlib.pyplot as plt
import numpy as np


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` points along the last axis (shorter at the start)."""
    values = np.asarray(values, np.float64)
    cumsum = np.nancumsum(values, axis=-1)
    counts = np.cumsum(np.isfinite(values), axis=-1)
    shifted = np.concatenate([np.zeros_like(cumsum[..., :1]), cumsum], axis=-1)
    shifted_counts = np.concatenate([np.zeros_like(counts[..., :1]), counts], axis=-1)
    n = values.shape[-1]
    start = np.maximum(np.arange(n) + 1 - window, 0)
    total = shifted[..., 1:] - shifted[..., start]
    count = shifted_counts[..., 1:] - shifted_counts[..., start]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def mean_and_interval(curves: np.ndarray, resamples: int = 1000, seed: int = 0):
    """Mean over seeds (axis 0) and its 95% percentile-bootstrap interval, per point."""
    curves = np.asarray(curves, np.float64)
    mean = np.nanmean(curves, axis=0)
    if curves.shape[0] < 2:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, curves.shape[0], size=(resamples, curves.shape[0]))
    with np.errstate(invalid="ignore"):
        boots = np.nanmean(curves[picks], axis=1)
    low, high = np.nanquantile(boots, [0.025, 0.975], axis=0)
    return mean, low, high


def plot_curves(ax, x: np.ndarray, curves: dict[str, np.ndarray], *, xlabel: str, ylabel: str):
    """One line per label: the mean over seeds with a shaded 95% interval."""
    for label, values in curves.items():
        mean, low, high = mean_and_interval(values)
        (line,) = ax.plot(x, mean, label=f"{label} (n={np.asarray(values).shape[0]})")
        ax.fill_between(x, low, high, color=line.get_color(), alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def figure(width: float = 6.4, height: float = 4.0, ncols: int = 1, nrows: int = 1):
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)
    return fig, axes


def returns_by_episode(result, episodes: int | None = None) -> np.ndarray:
    """``[S, episodes]`` episode returns (nan-padded), cut to ``episodes`` if given."""
    values = np.asarray(result.episode_returns, np.float64)
    return values if episodes is None else values[:, :episodes]


def returns_on_grid(result, num_points: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Mean return of the episodes finished in each of ``num_points`` equal step bins.

    Returns ``(steps [P], curves [S, P])``; a bin without a finished episode is nan.
    """
    total = result.config.total_timesteps
    edges = np.linspace(0, total, num_points + 1)
    curves = np.full((result.num_seeds, num_points), np.nan)
    for s in range(result.num_seeds):
        count = int(result.episode_counts[s])
        ends = result.episode_end_steps[s, :count]
        rets = result.episode_returns[s, :count]
        index = np.clip(np.searchsorted(edges, ends, side="left") - 1, 0, num_points - 1)
        sums = np.bincount(index, weights=rets, minlength=num_points)
        counts = np.bincount(index, minlength=num_points)
        with np.errstate(invalid="ignore", divide="ignore"):
            curves[s] = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return edges[1:], curves
