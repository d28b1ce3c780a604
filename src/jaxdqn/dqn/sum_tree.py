"""A sum tree over one seed's replay entries: proportional prioritized sampling (Schaul et
al., 2016) in ``O(log L)`` per draw, as pure functions of a ``SumTree`` the buffer carries.

The layout is flashbax's (``flashbax/buffers/sum_tree.py``): one flat array, the root at 0,
the nodes of depth ``d`` at ``2**d - 1 ...``, leaf ``i`` at ``L - 1 + i``. Sampling is
stratified, as flashbax's and Schaul's are (Dopamine's JAX sampler draws i.i.d. targets).
Writes differ: flashbax adds each leaf's change to its ancestors (``set_batch_bincount``: a
``bincount`` of length ``L`` per update, and rounding that accumulates over millions of
updates); here each ancestor is recomputed from its two children, so the tree is always
the exact float32 sum of its leaves and a write costs ``O(K log L)`` for ``K`` leaves.
At flashbax's benchmark sizes its tree is as fast or up to 1.5× faster; jaxdqn keeps this
one, sized per seed and checkpointed with the buffer, because at Rainbow's sizes the tree is
not where the time goes (docs/benchmarks.md#rainbow, ``benchmarks/rainbow_throughput.py``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class SumTree:
    nodes: jax.Array  # [2L - 1] float32: every node the sum of its two children
    max_priority: jax.Array  # float32: the largest priority ever written (new entries get it)
    depth: int = struct.field(pytree_node=False, default=0)

    @property
    def num_leaves(self) -> int:
        return 2**self.depth


def init(capacity: int) -> SumTree:
    """An all-zero tree over ``capacity`` leaves (rounded up to a power of two)."""
    depth = max(1, math.ceil(math.log2(max(capacity, 2))))
    return SumTree(
        nodes=jnp.zeros((2 ** (depth + 1) - 1,), jnp.float32),
        max_priority=jnp.float32(1.0),
        depth=depth,
    )


def total(tree: SumTree) -> jax.Array:
    return tree.nodes[0]


def get(tree: SumTree, index: jax.Array) -> jax.Array:
    """The priorities of leaves ``index [K]``."""
    return tree.nodes[tree.num_leaves - 1 + index]


def set_priorities(tree: SumTree, index: jax.Array, priority: jax.Array) -> SumTree:
    """Leaves ``index [K]`` set to ``priority [K]`` (repeated indices must carry equal
    values), and every ancestor recomputed from its children."""
    position = tree.num_leaves - 1 + index
    nodes = tree.nodes.at[position].set(priority.astype(jnp.float32))

    def parents(_, carry):
        nodes, position = carry
        position = (position - 1) // 2
        return nodes.at[position].set(nodes[2 * position + 1] + nodes[2 * position + 2]), position

    # A loop, not unrolled levels: XLA then updates the nodes in place (measured 2x faster).
    nodes, _ = jax.lax.fori_loop(0, tree.depth, parents, (nodes, position))
    return tree.replace(nodes=nodes)


def query(tree: SumTree, target: jax.Array) -> jax.Array:
    """The leaves ``[K]`` whose prefix-sum intervals hold ``target [K]`` (in ``[0, total)``).

    A step never goes into an empty subtree, so float rounding at the top of the range
    cannot pick a zero-priority leaf."""

    def descend(_, carry):
        position, target = carry
        left = 2 * position + 1
        # Both children in one gather: half the cost of two (and of flashbax's guardless step's
        # gather plus ours), measured at 500k leaves and 256 draws.
        pair = tree.nodes[left[..., None] + jnp.arange(2)]
        left_sum, right_sum = pair[..., 0], pair[..., 1]
        go_left = (target < left_sum) | (right_sum <= 0.0)
        return jnp.where(go_left, left, left + 1), jnp.where(go_left, target, target - left_sum)

    start = (jnp.zeros(target.shape, jnp.int32), target)
    position, _ = jax.lax.fori_loop(0, tree.depth, descend, start)
    return position - (tree.num_leaves - 1)


def stratified_sample(tree: SumTree, key: jax.Array, batch_size: int) -> jax.Array:
    """``batch_size`` leaves, one from each of ``batch_size`` equal slices of ``[0, total)``:
    leaf ``i`` is drawn with probability ``p_i / total`` on average over the slices."""
    uniform = jax.random.uniform(key, (batch_size,), jnp.float32)
    target = (jnp.arange(batch_size, dtype=jnp.float32) + uniform) / batch_size * total(tree)
    return query(tree, target)
