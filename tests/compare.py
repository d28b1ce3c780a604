"""Comparing training results bit for bit (shared by the trainer tests)."""

from __future__ import annotations

import jax
import numpy as np

import jaxdqn


def assert_same_run(a: jaxdqn.TrainResult, i: int, b: jaxdqn.TrainResult, j: int) -> None:
    np.testing.assert_array_equal(
        a.episode_returns[i, : a.episode_counts[i]], b.episode_returns[j, : b.episode_counts[j]]
    )
    np.testing.assert_array_equal(a.loss[i], b.loss[j])
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params), strict=True):
        np.testing.assert_array_equal(x[i], y[j])
