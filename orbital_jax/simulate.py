"""One control period (`step`) and a whole run (`rollout`) of a world (or of a batch, see below).

`step` follows docs/method.md line by line: perceptions (§2), Algorithm 1, Rule 1, Algorithm 2 with
eq. 12 and Rules 2–3, the two control laws, saturation, unicycle Euler integration, running metrics.
It is branch-free (`jnp.where` only, no `lax.cond`), so one compiled program serves every mode and
ablation, which are traced flags of `Params`.

Every function here takes one world's arrays with its own axes first (x/y components, obstacles) and
any batch axes after them: a pose is (3,) for one world and (3, slots) for a batch, an obstacle table
(N, 3) and (N, 3, slots). `rollout` runs one world (`vmap` it over worlds); the survey calls `step` on
its slots directly, so that per-obstacle arrays are (N, slots) with the slots contiguous and XLA
vectorises the obstacle pass and its reductions along them (under `vmap` they are (slots, N), and XLA
reduces the short last axis one world at a time; docs/benchmarks.md).
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp

from . import control, orbital, perception, plus, selection
from .safe import safe_divide
from .metrics import fold_clearance, initial_metrics, outcome, update_metrics
from .types import Outcome, Params, State, Trajectory, World


def init_state(world: World, params: Params) -> State:
    """State at t = 0: the start pose, no controller history."""
    dtype = jnp.result_type(world.start)
    pose = jnp.concatenate([world.start, world.heading[None]]).astype(dtype)
    zero = jnp.zeros(jnp.shape(world.heading), dtype)
    count = jnp.zeros(jnp.shape(zero), jnp.int32)
    return State(
        pose=pose,
        t=count,
        avoiding=jnp.zeros(jnp.shape(zero), bool),
        obstacle=count - 1,
        direction=zero,
        rc=zero,
        w_prev=zero,
        geometry=plus.geometry(world, params),
        metrics=initial_metrics(world, params),
    )


def finished(state: State, params: Params):
    """A world stops changing once it reached the target, used up t_max, or collided (if stopping)."""
    n_max = jnp.floor(params.t_max / params.dt + 0.5)
    m = state.metrics
    return m.reached | (state.t >= n_max) | (params.stop_on_collision & m.collided)


def _period(state: State, world: World, params: Params):
    """The decisions and the next state of one period (docs/method.md steps 1–12), plus its record."""
    p, theta = state.pose[:2], state.pose[2]

    geometry = state.geometry
    margin = jnp.where(params.tangent_orbits, geometry.margin, params.margin)
    d_ro, d_to, d_pro, d_seg, r_infl = perception.perceive(p, world, params, margin)
    # The safety check of the pose the robot stands on reuses D_RO (step 12 of method.md, moved here so
    # that no second pass over the obstacles is needed); a run stopping on collision halts right here.
    checked = fold_clearance(state.metrics, perception.clearance_from(d_ro, world, params), state.t)
    halt = params.stop_on_collision & checked.collided
    candidates = selection.constrained(d_ro, d_seg, r_infl, world.valid, params.orbital)
    # Tangent orbits scale Rule 3's offset ξ with each obstacle's margin, so that a narrowed orbit
    # R_c = R_I − ξ stays outside R_R + R_O, and Rule 1 ranks by the distance to that orbit.
    xi = jnp.where(params.tangent_orbits, params.xi * safe_divide(margin, params.margin), params.xi)
    nearness = d_ro - jnp.where(params.rule1_edge, r_infl - jnp.where(params.tangent_orbits, xi, 0.0), 0.0)
    k, avoid = selection.rule1(candidates, nearness, d_pro, d_to)
    centre, r_infl_k = selection.pick(world.obstacles[:, :2], k), selection.pick(r_infl, k)

    x_o, y_o = orbital.obstacle_frame(p, centre, world.target)
    same_obstacle = state.avoiding & (state.obstacle == k)
    previous = jnp.maximum(state.obstacle, 0)  # −1 (none) reads slot 0: only used while avoiding
    overlap = orbital.influences_overlap(centre, r_infl_k, selection.pick(world.obstacles[:, :2], previous),
                                         selection.pick(r_infl, previous))
    same_group = selection.pick(geometry.group, k) == selection.pick(geometry.group, previous)
    carried = jnp.where(params.group_rule2, same_group,
                        orbital.direction_carries_over(same_obstacle, overlap, params.rule2_overlap))
    side = orbital.side_of(y_o)
    fresh = jnp.where(params.lookahead, plus.lookahead_direction(p, world, geometry, k, params, side), side)
    direction = orbital.limit_cycle_direction(fresh, state.avoiding, state.direction, params.rule2, carried)
    # The outermost cycle: inside the lens of two orbits of one group, follow the member whose cycle turns
    # outward most (the next arc of the group's boundary in this direction), not the nearest one.
    rc_attract = r_infl - jnp.where(params.rule3, xi, 0.0)
    k = jnp.where(params.outermost_cycle, plus.outermost_cycle(p, world, geometry, k, direction, rc_attract), k)
    centre, r_infl_k = selection.pick(world.obstacles[:, :2], k), selection.pick(r_infl, k)
    x_o = orbital.obstacle_frame(p, centre, world.target)[0]
    # The group's phase: past k (x_O > 0), the cycle opens only once no other member of its group that
    # the robot has not passed yet constrains the way to the target; until then the robot stays on the
    # orbit (attractive phase).
    blocked = jnp.any(plus.members(world, geometry, k, exclude_k=True) & (d_seg <= r_infl)
                      & plus.not_passed(p, world), axis=0)
    x_o = jnp.where(params.group_phase & blocked, jnp.minimum(x_o, 0.0), x_o)
    same_obstacle = state.avoiding & (state.obstacle == k)
    rc = orbital.limit_cycle_radius(x_o, r_infl_k, same_obstacle, state.rc, selection.pick(xi, k), params)

    # One sine and cosine of θ per period: the barrier makes XLA compute them once; without it XLA copies
    # `trig.cos_sin` into every fusion that reads the heading (about 230 more element operations a period).
    heading = jax.lax.optimization_barrier(control.heading_vector(theta))
    # Safe tracking: a dead-beat heading loop (K_p dt ≤ 1 cannot overshoot the limit cycle's heading).
    k_p = jnp.where(params.safe_tracking, jnp.minimum(params.k_p, 1.0 / params.dt), params.k_p)
    v_av, w_av, theta_e = control.avoidance_law(p - centre, heading, rc, direction, params, k_p)
    w_tangent, theta_e_tangent = control.tangent_approach(p - centre, heading, rc, direction, params, k_p)
    approach = params.tangent_approach & (selection.pick(d_ro, k) > rc)
    w_av, theta_e = jnp.where(approach, w_tangent, w_av), jnp.where(approach, theta_e_tangent, theta_e)
    v_at, w_at, v1 = control.attraction_law(p, heading, world.target, params)
    # Step 9: the free attraction has no v bound; the constant-speed avoidance (and safe tracking, whose
    # speed bound keeps the obstacles out) clips v and w separately.
    v_max = jnp.where(avoid | params.attraction_saturated, params.v_max, jnp.inf)
    keep_ratio = jnp.logical_not(avoid & (params.avoidance_constant_speed | params.safe_tracking))
    v, w = control.saturate(jnp.where(avoid, v_av, v_at), jnp.where(avoid, w_av, w_at), v_max, params.w_max,
                            keep_ratio)
    v_safe, w_safe = plus.safe_speed(v, w, p, heading, jnp.where(avoid, direction, 0.0), world, params)
    v, w = jnp.where(params.safe_tracking, v_safe, v), jnp.where(params.safe_tracking, w_safe, w)

    dt = params.dt
    p_new = p + v * dt * heading
    zero = jnp.zeros_like(rc)
    new = State(
        pose=jnp.concatenate([p_new, (theta + w * dt)[None]]),
        t=state.t + 1,
        avoiding=avoid,
        obstacle=jnp.where(avoid, k, -1),
        direction=jnp.where(avoid, direction, zero),
        rc=jnp.where(avoid, rc, zero),
        w_prev=w,
        geometry=geometry,
        metrics=update_metrics(checked, state, p_new, avoid, w, world, params),
    )
    record = Trajectory(
        pose=state.pose,
        alive=jnp.bool_(True),
        avoid=avoid,
        obstacle=new.obstacle,
        direction=new.direction,
        rc=new.rc,
        v1=v1,
        v2=jnp.where(avoid, 0.5 * theta_e * theta_e, zero),
        v=v,
        w=w,
    )
    return _select(halt, dataclasses.replace(state, metrics=checked), new), record, halt


def _frozen_record(state: State, world: World, params: Params, record: Trajectory) -> Trajectory:
    """What a finished world records: its frozen pose and no controller."""
    zero = jnp.zeros_like(record.rc)
    _, _, v1 = control.attraction_law(state.pose[:2], control.heading_vector(state.pose[2]), world.target, params)
    return Trajectory(
        pose=state.pose,
        alive=jnp.bool_(False),
        avoid=jnp.bool_(False),
        obstacle=jnp.int32(-1),
        direction=zero,
        rc=zero,
        v1=v1,
        v2=zero,
        v=zero,
        w=zero,
    )


def _select(keep, old, new):
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), old, new)


def _step_with_record(state: State, world: World, params: Params):
    done = finished(state, params)
    new, record, halt = _period(state, world, params)
    frozen = _frozen_record(state, world, params, record)
    return _select(done, state, new), _select(done | halt, frozen, record)


def step(state: State, world: World, params: Params) -> State:
    """One control period of one world (a finished world is returned unchanged)."""
    done = finished(state, params)
    new, _, _ = _period(state, world, params)
    return _select(done, state, new)


@partial(jax.jit, static_argnames=("num_steps", "record"))
def rollout(world: World, params: Params, num_steps: int, record: bool = False):
    """Run one world for `num_steps` periods (`lax.scan`). Returns its `Outcome`, and with `record=True`
    also the per-period `Trajectory`. `vmap` it (or use `survey`) for many worlds."""
    state = init_state(world, params)
    if record:
        final, trajectory = jax.lax.scan(
            lambda s, _: _step_with_record(s, world, params), state, None, length=num_steps
        )
        return outcome(final, world, params), trajectory
    final = jax.lax.scan(lambda s, _: (step(s, world, params), None), state, None, length=num_steps)[0]
    return outcome(final, world, params)
