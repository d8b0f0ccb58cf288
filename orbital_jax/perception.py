"""Perceptions of fig. 1 (SPEC §2): D_RO, D_TO, D_PRO, the segment distance and R_I, for all obstacles."""

from __future__ import annotations

import jax.numpy as jnp

from .safe import safe_divide, safe_norm
from .types import Params, World


def influence_radius(world: World, params: Params):
    """R_I,i = R_R + R_O,i + margin (§II)."""
    return params.robot_radius + world.obstacles[:, 2] + params.margin


def clearance_from(d_ro, world: World, params: Params):
    """min over valid obstacles of D_RO,i − R_R − R_O,i (+inf when there is none); < 0 is a collision."""
    return jnp.min(jnp.where(world.valid, d_ro - params.robot_radius - world.obstacles[:, 2], jnp.inf))


def clearance(p, world: World, params: Params):
    """The clearance of position p (see `clearance_from`)."""
    return clearance_from(safe_norm(p - world.obstacles[:, :2]), world, params)


def perceive(p, world: World, params: Params):
    """Per-obstacle (N,) perceptions: d_ro, d_to, d_pro (to the line (l)), d_seg (to the segment [p, T])
    and r_infl. At p = T the line is undefined: d_pro falls back to d_ro and the segment is the point p."""
    c = world.obstacles[:, :2]
    u = world.target - p
    rel = c - p
    length2 = jnp.dot(u, u)
    d_ro = safe_norm(rel)
    d_to = safe_norm(world.target - c)
    cross = jnp.abs(u[0] * rel[:, 1] - u[1] * rel[:, 0])
    d_pro = safe_divide(cross, jnp.sqrt(length2), fallback=d_ro)
    lam = jnp.clip(safe_divide(rel @ u, length2), 0.0, 1.0)
    d_seg = safe_norm(rel - lam[:, None] * u)
    return d_ro, d_to, d_pro, d_seg, influence_radius(world, params)
