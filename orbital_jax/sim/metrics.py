"""Running metrics (docs/reference.md lists them with units), reduced inside the scan, and the per-world
outcome derived from them."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from orbital_jax.core.safe import safe_hypot
from orbital_jax.core.types import Metrics, Outcome, Params, State, World
from orbital_jax.method.perception import clearance_from, distances
from orbital_jax.sim.motion import world_at


def _distance(a, b):
    """|a − b| of two points (x, y first, batch axes after)."""
    return safe_hypot(a[0] - b[0], a[1] - b[1])


def initial_metrics(world: World, params: Params) -> Metrics:
    """Metrics before the first period: the start may already be in the target. Its clearance is folded
    in by the first period (or by `outcome` if no period runs)."""
    reached = _distance(world.start, world.target) <= world.target_radius
    zero = jnp.zeros_like(world.heading)
    count = jnp.zeros(jnp.shape(zero), jnp.int32)
    return Metrics(
        reached=reached,
        reach_step=jnp.where(reached, 0, -1).astype(jnp.int32),
        collided=jnp.zeros_like(reached),
        collision_step=count - 1,
        collision_at_fault=jnp.zeros_like(reached),
        penetration=zero,
        min_clearance=jnp.full_like(zero, jnp.inf),
        path_length=zero,
        switches=count,
        avoid_steps=count,
        abs_w=zero,
        abs_dw=zero,
    )


def own_contact(p, p_prev, d_ro, world: World, params: Params):
    """Whether the robot at p touches an obstacle (of `world`, where the obstacles stand now; D_RO `d_ro` from
    p) that its position one period ago, p_prev, would not touch where that obstacle stands now: its own
    step brought it into contact (docs/reference.md, `collision_at_fault`). None where p_prev is None
    (standing obstacles: a first contact after t = 0 is always the robot's own step)."""
    if p_prev is None:
        return None
    reach = params.robot_radius + world.obstacles[:, 2]
    before = safe_hypot(world.obstacles[:, 0] - p_prev[0], world.obstacles[:, 1] - p_prev[1])
    return jnp.any(world.valid & (d_ro - reach < 0) & (before - reach >= 0), axis=0)


def fold_clearance(m: Metrics, gap, t, own=None) -> Metrics:
    """Fold the clearance `gap` of the pose reached after `t` periods in (docs/method.md, step 12). Every pose of a run is
    folded once: the pose at the start of each period by that period (reusing its perceptions), the
    final pose by `outcome`; folding the same pose twice changes nothing. A first collision is at fault
    where `own` (`own_contact`) holds, or, without it (standing obstacles), after t = 0."""
    colliding = gap < 0
    first = ~m.collided & colliding
    return dataclasses.replace(
        m,
        collided=m.collided | colliding,
        collision_step=jnp.where(first, t, m.collision_step),
        collision_at_fault=jnp.where(first, (t > 0) if own is None else own, m.collision_at_fault),
        penetration=jnp.maximum(m.penetration, jnp.where(colliding, -gap, 0.0)),
        min_clearance=jnp.minimum(m.min_clearance, gap),
    )


def update_metrics(m: Metrics, state: State, p_new, avoid, w, world: World, params: Params) -> Metrics:
    """Fold the motion of one period (from `state` to the new position `p_new`, controller `avoid`,
    input `w`) in."""
    reached_now = _distance(p_new, world.target) <= world.target_radius
    not_first = state.t > 0
    return dataclasses.replace(
        m,
        reached=m.reached | reached_now,
        reach_step=jnp.where(~m.reached & reached_now, state.t + 1, m.reach_step),
        path_length=m.path_length + _distance(p_new, state.pose[:2]),
        switches=m.switches + (not_first & (avoid != state.avoiding)).astype(jnp.int32),
        avoid_steps=m.avoid_steps + avoid.astype(jnp.int32),
        abs_w=m.abs_w + jnp.abs(w) * params.dt,
        abs_dw=m.abs_dw + jnp.where(not_first, jnp.abs(w - state.w_prev), 0.0),
    )


def outcome(state: State, world: World, params: Params) -> Outcome:
    """Per-world results of a finished rollout; times in seconds, NaN where the event did not happen
    (a naive mean over every world is then NaN, not a plausible number with −1s mixed in)."""
    # The final pose against the obstacles where they stand then (`motion`).
    now = world_at(world, state.t, params.dt)
    d_ro = distances(state.pose[:2], now)
    m = fold_clearance(state.metrics, clearance_from(d_ro, now, params), state.t,
                       own_contact(state.pose[:2], state.p_prev, d_ro, now, params))
    dt = params.dt
    return Outcome(
        reached=m.reached,
        collided=m.collided,
        collision_at_fault=m.collision_at_fault,  # set at the first collision only
        timed_out=~m.reached & ~m.collided,
        success=m.reached & ~m.collided,
        time_to_target=jnp.where(m.reached, m.reach_step * dt, jnp.nan),
        collision_time=jnp.where(m.collided, m.collision_step * dt, jnp.nan),
        penetration=m.penetration,
        path_length=m.path_length,
        min_clearance=m.min_clearance,
        switches=m.switches,
        time_avoiding=m.avoid_steps * dt,
        abs_w=m.abs_w,
        abs_dw=m.abs_dw,
        final_distance=_distance(state.pose[:2], world.target),
        steps=state.t,
    )
