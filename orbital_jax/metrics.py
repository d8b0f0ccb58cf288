"""Running metrics of SPEC §8, reduced inside the scan, and the per-world outcome derived from them."""

from __future__ import annotations

import jax.numpy as jnp

from .perception import clearance
from .safe import safe_norm
from .types import Metrics, Outcome, Params, State, World


def initial_metrics(world: World, params: Params) -> Metrics:
    """Metrics of the start pose: its clearance, a collision or a reached target at period 0."""
    gap = clearance(world.start, world, params)
    reached = safe_norm(world.start - world.target) <= world.target_radius
    collided = gap < 0
    zero = jnp.zeros_like(gap)
    return Metrics(
        reached=reached,
        reach_step=jnp.where(reached, 0, -1).astype(jnp.int32),
        collided=collided,
        collision_step=jnp.where(collided, 0, -1).astype(jnp.int32),
        penetration=jnp.maximum(zero, -gap),
        min_clearance=gap,
        path_length=zero,
        switches=jnp.int32(0),
        avoid_steps=jnp.int32(0),
        abs_w=zero,
        abs_dw=zero,
    )


def update_metrics(m: Metrics, state: State, p_new, avoid, w, world: World, params: Params) -> Metrics:
    """Fold one period (from `state` to the new position `p_new`, controller `avoid`, input `w`) in."""
    t_new = state.t + 1
    gap = clearance(p_new, world, params)
    colliding = gap < 0
    reached_now = safe_norm(p_new - world.target) <= world.target_radius
    not_first = state.t > 0
    return Metrics(
        reached=m.reached | reached_now,
        reach_step=jnp.where(~m.reached & reached_now, t_new, m.reach_step),
        collided=m.collided | colliding,
        collision_step=jnp.where(~m.collided & colliding, t_new, m.collision_step),
        penetration=jnp.maximum(m.penetration, jnp.where(colliding, -gap, 0.0)),
        min_clearance=jnp.minimum(m.min_clearance, gap),
        path_length=m.path_length + safe_norm(p_new - state.pose[:2]),
        switches=m.switches + (not_first & (avoid != state.avoiding)).astype(jnp.int32),
        avoid_steps=m.avoid_steps + avoid.astype(jnp.int32),
        abs_w=m.abs_w + jnp.abs(w) * params.dt,
        abs_dw=m.abs_dw + jnp.where(not_first, jnp.abs(w - state.w_prev), 0.0),
    )


def outcome(state: State, world: World, params: Params) -> Outcome:
    """Per-world results of a finished rollout; times in seconds, −1 where the event did not happen."""
    m = state.metrics
    dt = params.dt
    return Outcome(
        reached=m.reached,
        collided=m.collided,
        timed_out=~m.reached & ~m.collided,
        success=m.reached & ~m.collided,
        time_to_target=jnp.where(m.reached, m.reach_step * dt, -1.0),
        collision_time=jnp.where(m.collided, m.collision_step * dt, -1.0),
        penetration=m.penetration,
        path_length=m.path_length,
        min_clearance=m.min_clearance,
        switches=m.switches,
        time_avoiding=m.avoid_steps * dt,
        abs_w=m.abs_w,
        abs_dw=m.abs_dw,
        final_distance=safe_norm(state.pose[:2] - world.target),
        steps=state.t,
    )
