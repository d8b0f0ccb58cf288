"""Hierarchical action selection (Algorithm 1) and the choice of the obstacle to avoid (Rule 1).

Per-obstacle arrays have the obstacle axis first and any batch axes after it (see `simulate`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def constrained(d_ro, d_seg, r_infl, valid, orbital):
    """Algorithm 1: obstacle i constrains the robot when its segment distance (orbital, anticipative) or
    its distance D_RO (reactive baseline) is within R_I,i. `orbital` is a traced flag."""
    distance = jnp.where(orbital, d_seg, d_ro)
    return valid & (distance <= r_infl)


def rule1(candidates, nearness, d_pro, d_to):
    """Rule 1 (Algorithm 3): index of the candidate with the smallest `nearness` (D_RO, or D_RO − R_I with
    `rule1_edge`, see README); exact ties go to the smallest D_PRO, then the smallest D_TO, then the lowest
    index. Returns (index, whether there is a candidate); the index is 0 when there is none.

    Four plain minimum reductions over the obstacle axis, each over the candidates that tie on the keys
    before it. XLA vectorises a plain minimum along the batch axis that follows the obstacle axis; a
    single lexicographic `lax.reduce` over the four keys, which reads the obstacles once, is not
    vectorised (a custom comparator) and ran 2.3× slower (docs/benchmarks.md). The choice is discrete:
    its keys carry no derivative (`stop_gradient`)."""
    inf = jnp.array(jnp.inf, nearness.dtype)
    tie = candidates
    for key in (nearness, d_pro, d_to):
        key = jax.lax.stop_gradient(jnp.where(tie, key, inf))
        tie = tie & (key == jnp.min(key, axis=0))
    k = first_index(tie)
    return k, jnp.any(candidates, axis=0)


def first_index(mask):
    """The lowest index along the obstacle axis where `mask` holds, for each world of the batch (0 where
    it holds nowhere)."""
    n = mask.shape[0]
    index = jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (mask.ndim - 1))
    k = jnp.min(jnp.where(mask, index, n), axis=0)
    return jnp.where(k < n, k, 0)


def pick(values, k):
    """values[k] along the obstacle axis, for each world of the batch: `values` is (N, ...) with the batch
    axes last, `k` has the batch shape (Rule 1's k is always a valid slot, so no bounds handling)."""
    index = jnp.reshape(k, (1,) * (jnp.ndim(values) - jnp.ndim(k)) + jnp.shape(k))
    return jnp.take_along_axis(values, index, axis=0, mode="promise_in_bounds")[0]
