"""Comparing training results bit for bit (shared by the trainer tests)."""

from __future__ import annotations

import chex
import jax
import numpy as np

import jaxdqn


def assert_same_run(a: jaxdqn.TrainResult, i: int, b: jaxdqn.TrainResult, j: int) -> None:
    np.testing.assert_array_equal(
        a.episode_returns[i, : a.episode_counts[i]], b.episode_returns[j, : b.episode_counts[j]]
    )
    np.testing.assert_array_equal(a.loss[i], b.loss[j])
    # Same tree structure, shapes, dtypes and every bit of every leaf.
    chex.assert_trees_all_equal(
        jax.tree.map(lambda x: x[i], a.params), jax.tree.map(lambda y: y[j], b.params)
    )
