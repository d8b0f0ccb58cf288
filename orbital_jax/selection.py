"""Hierarchical action selection (Algorithm 1) and the choice of the obstacle to avoid (Rule 1)."""

from __future__ import annotations

import jax.numpy as jnp


def constrained(d_ro, d_seg, r_infl, valid, orbital):
    """Algorithm 1: obstacle i constrains the robot when its segment distance (orbital, anticipative) or
    its distance D_RO (reactive baseline) is within R_I,i. `orbital` is a traced flag."""
    distance = jnp.where(orbital, d_seg, d_ro)
    return valid & (distance <= r_infl)


def rule1(candidates, nearness, d_pro, d_to):
    """Rule 1 (Algorithm 3): index of the candidate with the smallest `nearness` (D_RO, or D_RO − R_I with
    `rule1_edge`, see README); exact ties go to the smallest D_PRO, then the smallest D_TO, then the lowest
    index. Branch-free: each key narrows the candidate set
    to the entries equal to its minimum. Returns 0 when there is no candidate."""
    for key in (nearness, d_pro, d_to):
        best = jnp.min(jnp.where(candidates, key, jnp.inf))
        candidates = candidates & (key == best)
    return jnp.argmax(candidates)
