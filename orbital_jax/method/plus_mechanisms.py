"""The mechanisms of the `orbital-plus` and `reactive-plus` modes (docs/method.md, "Beyond the paper").

Each is a traced switch of `Params`, off in the paper-faithful modes (`simulate._period` applies them):
- `tangent_orbits`: neighbouring obstacles the robot can pass between get orbits at most tangent to each
  other (their margin reduced); `geometry` computes the reduced margins once per world.
- `group_rule2`: obstacles the robot cannot pass between (surface gap < 2 R_R + `pass_clearance`) form a
  group (`geometry`); Rule 2 keeps the direction only across obstacles of one group.
- `group_phase`: the repulsive phase waits while a member of the group not yet passed (`not_passed`,
  `members`) constrains the way.
- `lookahead`: a fresh direction is the side of the whole group that gives the shorter way to the target,
  through the tangent point of its outermost member on that side (`lookahead_direction`), instead of the
  sign of y_O alone.
- `tangent_approach` (`control.tangent_approach`): outside the orbit, head for its tangent point.
- `safe_tracking`: a dead-beat heading gain, the bound on w alone during avoidance, and a speed no larger
  than what keeps the next position outside every obstacle (`safe_speed`): the robot never enters an
  obstacle, by construction of the Euler step.

Per-obstacle arrays have the obstacle axis first and any batch axes after it (see `simulate`); pairwise
arrays are (N, N, ...).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orbital_jax.core import trig
from orbital_jax.core.safe import safe_hypot
from orbital_jax.core.types import Geometry, Params, World
from orbital_jax.method import selection
from orbital_jax.method.control import CLOCKWISE, COUNTER_CLOCKWISE


def _pairs(world: World):
    """The surface gaps of every pair of obstacles, (N, N, ...), and which pairs are two different valid
    obstacles."""
    x, y, r = world.obstacles[:, 0], world.obstacles[:, 1], world.obstacles[:, 2]
    d = safe_hypot(x[:, None] - x[None], y[:, None] - y[None])
    n = world.valid.shape[0]
    eye = jnp.eye(n, dtype=bool).reshape((n, n) + (1,) * (world.valid.ndim - 1))
    pair = world.valid[:, None] & world.valid[None] & ~eye
    return d - r[:, None] - r[None], pair


def no_geometry(world: World, params: Params) -> Geometry:
    """What `geometry` stands in for in an extended step that runs on a paper planner's memory (its params
    concrete, every mechanism off, when the run began): every obstacle its own group, the paper's margin."""
    n = world.valid.shape[0]
    index = jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (world.valid.ndim - 1))
    margin = jnp.broadcast_to(params.margin, world.valid.shape).astype(world.obstacles.dtype)
    return Geometry(group=jnp.broadcast_to(index, world.valid.shape), margin=margin)


def geometry(world: World, params: Params) -> Geometry:
    """The world's groups and orbit margins, computed once per run.

    Two obstacles are *joined* when their surfaces are less than 2 R_R + pass_clearance apart: the robot
    cannot pass between them. A group is a connected component of the joined pairs, labelled by its
    lowest slot index (min-label propagation, N − 1 rounds at most, stopped when no label changes).
    The margin of obstacle i is the paper's margin, reduced to half the room that the robot leaves in the
    gap to each neighbour it can pass: min(margin, (gap_ij − 2 R_R) / 2), so the two circles of influence
    (and the orbits inside them) are at most tangent."""
    gap, pair = _pairs(world)
    joined = pair & (gap < 2.0 * params.robot_radius + params.pass_clearance)
    n = world.valid.shape[0]
    index = jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (world.valid.ndim - 1)),
                             world.valid.shape)

    def spread(carry):
        label, _, rounds = carry
        neighbour = jnp.min(jnp.where(joined, label[None], n), axis=1)
        new = jnp.minimum(label, neighbour)
        return new, jnp.any(new != label), rounds + 1

    label = jax.lax.while_loop(lambda c: c[1] & (c[2] < n), spread, (index, jnp.array(True), 0))[0]
    room = jnp.where(pair & ~joined, 0.5 * (gap - 2.0 * params.robot_radius), jnp.inf)
    return Geometry(group=label, margin=jnp.minimum(params.margin, jnp.min(room, axis=1)))


def tangent_point_cost(p, target, centre, radius):
    """Length of the way p → q → T past a disc (centre, radius) on each side, q the tangent point from p
    (the way leaves the disc on its left, turning clockwise round it, or on its right); both the length
    of the straight way when p lies inside the disc. Returns (cost passing left, cost passing right)."""
    rx, ry = centre[0] - p[0], centre[1] - p[1]
    d2 = rx * rx + ry * ry
    outside = d2 > radius * radius
    reach = jnp.sqrt(jnp.where(outside, d2 - radius * radius, 1.0))  # |p − q| (outside)
    # q − p = reach · R(±β) r/d with cos β = reach/d, sin β = radius/d: (reach/d²)(reach r ∓ radius r⊥),
    # one division for both sides.
    scale = reach / jnp.where(outside, d2, 1.0)
    ax, ay = scale * reach * rx, scale * reach * ry  # along the line of sight
    bx, by = -scale * radius * ry, scale * radius * rx  # across it, to the left
    ex, ey = target[0] - p[0], target[1] - p[1]

    def cost(sign):  # sign +1: q on the left of the line of sight (turn counter-clockwise to it)
        return reach + safe_hypot(ex - ax - sign * bx, ey - ay - sign * by)

    straight = safe_hypot(ex, ey)
    return jnp.where(outside, cost(1.0), straight), jnp.where(outside, cost(-1.0), straight)


def lookahead_direction(p, world: World, geom: Geometry, k, params: Params, tie):
    """The direction round the group of obstacle k that gives the shorter way to the target (PELC*'s
    comparison of both ways, with each way summarised by the tangent point of the group's outermost
    member on that side): clockwise passes the group on the robot's left; `tie` where both are equal.
    Each member's disc is its collision disc R_O + R_R; a way's cost is the longest of its members'."""
    group = members(world, geom, k)
    left, right = tangent_point_cost(p, world.target, (world.obstacles[:, 0], world.obstacles[:, 1]),
                                     world.obstacles[:, 2] + params.robot_radius)
    cost_left = jnp.max(jnp.where(group, left, -jnp.inf), axis=0)
    cost_right = jnp.max(jnp.where(group, right, -jnp.inf), axis=0)
    return jnp.where(cost_left < cost_right, CLOCKWISE, jnp.where(cost_right < cost_left, COUNTER_CLOCKWISE, tie))


def members(world: World, geom: Geometry, k, exclude_k: bool = False):
    """The (N, ...) mask of the valid obstacles of k's group, k itself left out with `exclude_k`."""
    same = world.valid & (geom.group == selection.pick(geom.group, k))
    if not exclude_k:
        return same
    index = jnp.arange(world.valid.shape[0]).reshape((-1,) + (1,) * (world.valid.ndim - 1))
    return same & (index != k)


def not_passed(p, world: World):
    """(N, ...) whether the robot has not passed each obstacle yet: x_O ≤ 0 in its eq. 12 frame, i.e.
    (p − c) · (T − c) ≤ 0."""
    cx, cy = world.obstacles[:, 0], world.obstacles[:, 1]
    return (p[0] - cx) * (world.target[0] - cx) + (p[1] - cy) * (world.target[1] - cy) <= 0


def safe_speed(v, w, p, heading, direction, world: World, params: Params, inside_blocks: bool = False):
    """Step 9b: |v| bounded so that the Euler step p + v dt h ends outside every obstacle disc inflated by
    R_R, with `pass_clearance`/4 to spare (the step is a straight segment, so it then never crosses one):
    along the motion's ray, the first entry into a disc lies at b − √(b² − (d² − ρ²)), b the projection
    of the centre on the ray. A robot already inside a disc is not bounded by it, unless `inside_blocks`
    (static; the robust planner, whose discs grow with their uncertainty and move): then it may not move
    toward that disc's centre (b > 0), and turns halfway between the tangent below and straight out of
    the disc. Where the bound cuts the speed, the robot is *blocked*: its heading then
    turns (dead-beat, within w_max) to the tangent of the blocking disc that keeps the disc on the side
    `direction` circles (on the right for clockwise; when not avoiding, on the side it already lies), so
    that it slides along the obstacle instead of standing still. Returns (v, w)."""
    sign = jnp.where(v < 0, -1.0, 1.0)
    rx, ry = world.obstacles[:, 0] - p[0], world.obstacles[:, 1] - p[1]
    rho = world.obstacles[:, 2] + params.robot_radius
    b = sign * (rx * heading[0] + ry * heading[1])
    c = rx * rx + ry * ry - rho * rho  # > 0 outside the disc
    disc = b * b - c
    hits = world.valid & (b > 0) & (disc > 0) & (c > 0)
    entry = jnp.where(hits, b - jnp.sqrt(jnp.where(hits, disc, 1.0)), jnp.inf)
    if inside_blocks:
        entry = jnp.where(world.valid & (b > 0) & (c <= 0), 0.0, entry)
    first = jnp.min(entry, axis=0)
    v_safe = jnp.maximum(first - 0.25 * params.pass_clearance, 0.0) / params.dt
    blocked = jnp.abs(v) > v_safe
    j = selection.first_index(entry == first)
    ux, uy = selection.pick(rx, j), selection.pick(ry, j)  # toward the blocking centre (length irrelevant)
    across = heading[0] * uy - heading[1] * ux  # > 0: the centre lies on the robot's left
    side = jnp.where(direction != 0, direction, jnp.where(across < 0, CLOCKWISE, COUNTER_CLOCKWISE))
    # The tangent keeping the disc on the right (side +1) or left (−1); the heading itself where the robot
    # stands on the blocking centre (never blocked there: it is inside that disc), so atan2 stays regular.
    on_centre = (ux == 0) & (uy == 0)
    tx, ty = jnp.where(on_centre, heading[0], -side * uy), jnp.where(on_centre, heading[1], side * ux)
    if inside_blocks:  # inside the blocking disc: halfway between its tangent and straight out, so the step leaves it
        inside = selection.pick(c, j) <= 0
        tx, ty = jnp.where(inside & ~on_centre, tx - ux, tx), jnp.where(inside & ~on_centre, ty - uy, ty)
    turn = trig.atan2(heading[0] * ty - heading[1] * tx, heading[0] * tx + heading[1] * ty) / params.dt
    w_slide = jnp.clip(turn, -params.w_max, params.w_max)
    return sign * jnp.minimum(jnp.abs(v), v_safe), jnp.where(blocked, w_slide, w)
