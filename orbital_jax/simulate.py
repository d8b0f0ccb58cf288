"""One control period (`step`) and a whole run (`rollout`) of a world (or of a batch, see below).

`step` follows docs/method.md line by line: perceptions (§2), Algorithm 1, Rule 1, Algorithm 2 with
eq. 12 and Rules 2–3, the two control laws, saturation, unicycle Euler integration, running metrics.
It is branch-free (`jnp.where` only, no `lax.cond`), so one compiled program serves every mode and
ablation, which are traced flags of `Params`. The orbital-plus mechanisms (docs/method.md, "Beyond the
paper") are compiled in only with the static `extended` (default: when the params switch one on), so
the paper's modes do not pay for them; within an extended program they are traced flags too.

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
import numpy as np

from . import control, orbital, perception, plus, selection
from .safe import safe_divide
from .metrics import fold_clearance, initial_metrics, outcome, update_metrics
from .types import PLUS_MECHANISMS, Outcome, Params, State, Trajectory, World


def init_state(world: World, params: Params, extended: bool | None = None) -> State:
    """State at t = 0: the start pose, no controller history, and the world's `plus.geometry` (`extended`,
    static, default `uses_plus(params)`; otherwise a placeholder, see `step`)."""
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
        geometry=(plus.geometry if _extended(extended, params) else plus.no_geometry)(world, params),
        metrics=initial_metrics(world, params),
    )


def finished(state: State, params: Params):
    """A world stops changing once it reached the target, used up t_max, or collided (if stopping)."""
    n_max = jnp.floor(params.t_max / params.dt + 0.5)
    m = state.metrics
    return m.reached | (state.t >= n_max) | (params.stop_on_collision & m.collided)


def _period(state: State, world: World, params: Params, extended: bool):
    """The decisions and the next state of one period (docs/method.md steps 1–12), plus its record.
    `extended` (static) traces the orbital-plus mechanisms in (`plus`, each where its switch is on);
    without it the period is the paper's alone (`_any_period` picks)."""
    p, theta = state.pose[:2], state.pose[2]
    geometry = state.geometry

    def switch(flag, plus_value, paper_value):
        """`plus_value()` where the mechanism `flag` is on, `paper_value` elsewhere (and when not extended)."""
        return jnp.where(flag, plus_value(), paper_value) if extended else paper_value

    margin = switch(params.tangent_orbits, lambda: geometry.margin, params.margin)
    d_ro, d_to, d_pro, d_seg, r_infl = perception.perceive(p, world, params, margin)
    # The safety check of the pose the robot stands on reuses D_RO (step 12 of method.md, moved here so
    # that no second pass over the obstacles is needed); a run stopping on collision halts right here.
    checked = fold_clearance(state.metrics, perception.clearance_from(d_ro, world, params), state.t)
    halt = params.stop_on_collision & checked.collided
    candidates = selection.constrained(d_ro, d_seg, r_infl, world.valid, params.orbital)
    # Tangent orbits scale Rule 3's offset ξ with each obstacle's margin, so that a narrowed orbit
    # R_c = R_I − ξ stays outside R_R + R_O, and Rule 1 ranks by the distance to that orbit.
    xi = switch(params.tangent_orbits, lambda: params.xi * safe_divide(margin, params.margin), params.xi)
    edge = switch(params.tangent_orbits, lambda: r_infl - xi, r_infl)
    k, avoid = selection.rule1(candidates, d_ro - jnp.where(params.rule1_edge, edge, 0.0), d_pro, d_to)
    centre, r_infl_k = selection.pick(world.obstacles[:, :2], k), selection.pick(r_infl, k)

    x_o, y_o = orbital.obstacle_frame(p, centre, world.target)
    same_obstacle = state.avoiding & (state.obstacle == k)
    previous = jnp.maximum(state.obstacle, 0)  # −1 (none) reads slot 0: only used while avoiding
    overlap = orbital.influences_overlap(centre, r_infl_k, selection.pick(world.obstacles[:, :2], previous),
                                         selection.pick(r_infl, previous))
    carried = switch(params.group_rule2,
                     lambda: selection.pick(geometry.group, k) == selection.pick(geometry.group, previous),
                     orbital.direction_carries_over(same_obstacle, overlap, params.rule2_overlap))
    side = orbital.side_of(y_o)
    fresh = switch(params.lookahead, lambda: plus.lookahead_direction(p, world, geometry, k, params, side), side)
    direction = orbital.limit_cycle_direction(fresh, state.avoiding, state.direction, params.rule2, carried)
    xi_k = selection.pick(xi, k) if extended else params.xi
    if extended:
        # The group's phase: past k (x_O > 0), the cycle opens only once no other member of its group
        # that the robot has not passed yet constrains the way to the target; until then the robot stays
        # on the orbit (attractive phase).
        blocked = jnp.any(plus.members(world, geometry, k, exclude_k=True) & (d_seg <= r_infl)
                          & plus.not_passed(p, world), axis=0)
        x_o = switch(params.group_phase & blocked, lambda: jnp.minimum(x_o, 0.0), x_o)
    rc = orbital.limit_cycle_radius(x_o, r_infl_k, same_obstacle, state.rc, xi_k, params)

    # One sine and cosine of θ per period: the barrier makes XLA compute them once; without it XLA copies
    # `trig.cos_sin` into every fusion that reads the heading (about 230 more element operations a period).
    heading = jax.lax.optimization_barrier(control.heading_vector(theta))
    # Safe tracking: a dead-beat heading loop (K_p dt ≤ 1 cannot overshoot the limit cycle's heading).
    k_p = switch(params.safe_tracking, lambda: jnp.minimum(params.k_p, 1.0 / params.dt), params.k_p)
    v_av, w_av, theta_e = control.avoidance_law(p - centre, heading, rc, direction, params, k_p)
    if extended:
        w_tangent, theta_e_tangent = control.tangent_approach(p - centre, heading, rc, direction, params, k_p)
        approach = params.tangent_approach & (selection.pick(d_ro, k) > rc)
        w_av, theta_e = jnp.where(approach, w_tangent, w_av), jnp.where(approach, theta_e_tangent, theta_e)
    v_at, w_at, v1 = control.attraction_law(p, heading, world.target, params)
    # Step 9: the free attraction has no v bound; the constant-speed avoidance (and safe tracking, whose
    # speed bound keeps the obstacles out) clips v and w separately.
    v_max = jnp.where(avoid | params.attraction_saturated, params.v_max, jnp.inf)
    separately = switch(params.safe_tracking, lambda: True, params.avoidance_constant_speed)
    keep_ratio = jnp.logical_not(avoid & separately)
    v, w = control.saturate(jnp.where(avoid, v_av, v_at), jnp.where(avoid, w_av, w_at), v_max, params.w_max,
                            keep_ratio)
    if extended:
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


def uses_plus(params: Params) -> bool:
    """Whether `params` may switch an orbital-plus mechanism on: True if one of those switches is on in
    some configuration, or is a tracer (not known before the run). The `extended` default of `rollout`."""
    leaves = [getattr(params, name) for name in PLUS_MECHANISMS]
    return any(isinstance(x, jax.core.Tracer) or bool(np.any(np.asarray(x))) for x in leaves)


def _extended(extended: bool | None, params: Params) -> bool:
    """`extended`, or `uses_plus(params)` when None; False for params known to switch a mechanism on is
    refused (the mechanism would silently be left out)."""
    if extended is None:
        return uses_plus(params)
    if not extended and uses_plus(params) and not _traced(params):
        raise ValueError("extended=False would leave out the orbital-plus mechanisms these params switch on")
    return extended


def _traced(params: Params) -> bool:
    return any(isinstance(getattr(params, name), jax.core.Tracer) for name in PLUS_MECHANISMS)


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


def _step_with_record(state: State, world: World, params: Params, extended: bool):
    done = finished(state, params)
    new, record, halt = _period(state, world, params, extended)
    frozen = _frozen_record(state, world, params, record)
    return _select(done, state, new), _select(done | halt, frozen, record)


def step(state: State, world: World, params: Params, extended: bool | None = None) -> State:
    """One control period of one world (a finished world is returned unchanged). `extended` (static)
    traces the orbital-plus mechanisms in; without it their switches are ignored, and the period costs
    the paper's alone (about a quarter of an extended one, docs/benchmarks.md). The default, `uses_plus(params)`,
    is False only for params known to switch none of them on; pass False for those under `jit` or `vmap`."""
    done = finished(state, params)
    new, _, _ = _period(state, world, params, _extended(extended, params))
    return _select(done, state, new)


def rollout(world: World, params: Params, num_steps: int, record: bool = False, extended: bool | None = None):
    """Run one world for `num_steps` periods (`lax.scan`, compiled). Returns its `Outcome`, and with
    `record=True` also the per-period `Trajectory`. `vmap` it (or use `survey`) for many worlds.
    `extended` (static, see `step`) defaults to `uses_plus(params)`: the orbital-plus mechanisms are
    compiled in unless `params` is known to switch none on; under `vmap` or `jit` params are not known,
    so pass False there for the paper's modes alone (about a quarter of the cost)."""
    return _rollout(world, params, num_steps, record, _extended(extended, params))


@partial(jax.jit, static_argnames=("num_steps", "record", "extended"))
def _rollout(world: World, params: Params, num_steps: int, record: bool, extended: bool):
    state = init_state(world, params, extended)
    if record:
        final, trajectory = jax.lax.scan(
            lambda s, _: _step_with_record(s, world, params, extended), state, None, length=num_steps
        )
        return outcome(final, world, params), trajectory
    final = jax.lax.scan(lambda s, _: (step(s, world, params, extended), None), state, None,
                         length=num_steps)[0]
    return outcome(final, world, params)
