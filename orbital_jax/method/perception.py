"""Perceptions of fig. 1: D_RO, D_TO, D_PRO, the segment distance and R_I, for all obstacles.

Per-obstacle arrays have the obstacle axis first and the world's batch axes (if any) after it, see
`simulate`: (N,) for one world, (N, slots) in the survey.
"""

from __future__ import annotations

import jax.numpy as jnp

from orbital_jax.core.safe import safe_divide, safe_hypot
from orbital_jax.core.types import Params, World


def influence_radius(world: World, params: Params, margin=None):
    """R_I,i = R_R + R_O,i + margin (§II); `margin` (default `params.margin`) may be one per obstacle."""
    return params.robot_radius + world.obstacles[:, 2] + (params.margin if margin is None else margin)


def clearance_from(d_ro, world: World, params: Params):
    """min over valid obstacles of D_RO,i − R_R − R_O,i (+inf when there is none); < 0 is a collision."""
    return jnp.min(jnp.where(world.valid, d_ro - params.robot_radius - world.obstacles[:, 2], jnp.inf), axis=0)


def distances(p, world: World):
    """D_RO,i = |c_i − p| of every obstacle slot: what every planner perceives (`simulate`)."""
    return safe_hypot(world.obstacles[:, 0] - p[0], world.obstacles[:, 1] - p[1])


def clearance(p, world: World, params: Params):
    """The clearance of position p (see `clearance_from`)."""
    return clearance_from(distances(p, world), world, params)


def _fraction(rx, ry, ux, uy, length2):
    """λ ∈ [0, 1] of the point p + λ u of the segment [p, p + u] nearest the centres at r (relative to p)."""
    return jnp.clip(safe_divide(rx * ux + ry * uy, length2), 0.0, 1.0)


def segment_fraction(p, world: World):
    """λ_i ∈ [0, 1]: p + λ_i (T − p) is the point of [p, T] nearest centre i (0 at p = T)."""
    ux, uy = world.target[0] - p[0], world.target[1] - p[1]
    return _fraction(world.obstacles[:, 0] - p[0], world.obstacles[:, 1] - p[1], ux, uy, ux * ux + uy * uy)


def perceive(p, world: World, params: Params, margin=None):
    """Per-obstacle perceptions: d_ro, d_to, d_pro (to the line (l)), d_seg (to the segment [p, T])
    and r_infl. At p = T the line is undefined: d_pro falls back to d_ro and the segment is the point p.
    Written on x and y components separately, so that each quantity is one array over the obstacles."""
    cx, cy = world.obstacles[:, 0], world.obstacles[:, 1]
    ux, uy = world.target[0] - p[0], world.target[1] - p[1]  # u = T − p
    rx, ry = cx - p[0], cy - p[1]  # centre relative to the robot
    length2 = ux * ux + uy * uy
    d_ro = safe_hypot(rx, ry)
    d_to = safe_hypot(world.target[0] - cx, world.target[1] - cy)
    d_pro = safe_divide(jnp.abs(ux * ry - uy * rx), jnp.sqrt(length2), fallback=d_ro)
    lam = _fraction(rx, ry, ux, uy, length2)
    d_seg = safe_hypot(rx - lam * ux, ry - lam * uy)
    return d_ro, d_to, d_pro, d_seg, influence_radius(world, params, margin)
