"""Hierarchical action selection (Algorithm 1) and the choice of the obstacle to avoid (Rule 1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def constrained(d_ro, d_seg, r_infl, valid, orbital):
    """Algorithm 1: obstacle i constrains the robot when its segment distance (orbital, anticipative) or
    its distance D_RO (reactive baseline) is within R_I,i. `orbital` is a traced flag."""
    distance = jnp.where(orbital, d_seg, d_ro)
    return valid & (distance <= r_infl)


def _lexicographic_min(a, b):
    """Of two key tuples, the one that comes first in lexicographic order. The last key is a unique
    index, so the order is total and the reduction associative and commutative, as XLA requires."""
    a_first, equal = jnp.bool_(False), jnp.bool_(True)
    for x, y in zip(a, b):
        a_first = a_first | (equal & (x < y))
        equal = equal & (x == y)
    return tuple(jnp.where(a_first, x, y) for x, y in zip(a, b))


def rule1(candidates, nearness, d_pro, d_to):
    """Rule 1 (Algorithm 3): index of the candidate with the smallest `nearness` (D_RO, or D_RO − R_I with
    `rule1_edge`, see README); exact ties go to the smallest D_PRO, then the smallest D_TO, then the lowest
    index. Returns (index, whether there is a candidate); the index is 0 when there is none.

    One lexicographic reduction over the obstacles (`lax.reduce` on a tuple of operands), where a
    round of min-and-compare per key would read the obstacles four times. The choice is discrete: its
    keys carry no derivative (`stop_gradient`, which also keeps `lax.reduce` out of differentiation)."""
    inf = jnp.array(jnp.inf, nearness.dtype)
    keys = tuple(jax.lax.stop_gradient(jnp.where(candidates, key, inf)) for key in (nearness, d_pro, d_to))
    index = jnp.arange(candidates.shape[-1], dtype=jnp.int32)
    init = (inf, inf, inf, jnp.int32(jnp.iinfo(jnp.int32).max))
    best = jax.lax.reduce((*keys, index), init, _lexicographic_min, (candidates.ndim - 1,))
    found = best[0] < inf  # a candidate's nearness is finite
    return jnp.where(found, best[3], 0), found
