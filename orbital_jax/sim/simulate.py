"""One control period (`step`) and a whole run (`rollout`) of a world (or of a batch, see below).

`step` is the part every planner shares (docs/method.md): the distances to the obstacles, the
clearance and collision check of the pose, the planner's decision (`planners`: the paper's orbital
method by default, or the potential field, or the dynamic window), unicycle Euler integration and the
running metrics. It is branch-free (`jnp.where` only, no `lax.cond`). The planner is static (one
compiled program per planner family and static shape); its variants (orbital and reactive, every
rule ablation and orbital-plus mechanism, every gain) are traced flags and values of `Params`.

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

from orbital_jax import planners
from orbital_jax.core.traces import traced
from orbital_jax.core.types import Params, State, Trajectory, World
from orbital_jax.method import control, perception
from orbital_jax.planners.base import Sense
from orbital_jax.sim import motion
from orbital_jax.sim import noise as noise_model
from orbital_jax.sim.metrics import (
    fold_clearance,
    initial_metrics,
    outcome,
    own_contact,
    update_metrics,
)


def planner_for(params: Params, planner=None):
    """The planner a run with `params` uses: `planner` itself (a planner object, `planners`), the planner
    of a family name (`planners.resolve`), or by default the orbital planner, its orbital-plus mechanisms
    compiled in unless `params` is known to switch none on (`planners.orbital.uses_plus`; a tracer
    counts as on)."""
    if planner is None:
        planner = "orbital"
    return planners.resolve(planner, params) if isinstance(planner, str) else planner


def noise_for(params: Params, noise=None) -> noise_model.Noise:
    """The perturbations a run with `params` computes (`noise.Noise`): `noise` itself, or by default those
    `params` may switch on (`noise.resolve`; a tracer counts as on)."""
    return noise_model.resolve(params) if noise is None else noise


def check_planner(planner, world: World, params: Params) -> None:
    """Trace `planner`'s first period on one world without running it (`jax.eval_shape`): whatever its
    `init`, `remap` or `act` raises is raised here; a `Decision` of the wrong shape is a ValueError."""
    state = init_state(world, params, planner)
    new = jax.eval_shape(lambda s: step(s, world, params, planner), state)
    if jax.tree.structure(new) != jax.tree.structure(state) or any(
            a.shape != b.shape for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(state))):
        raise ValueError("its memory or command changes shape in a period: act must return a Decision of "
                         "scalars per world and a memory shaped as init's")


def init_state(world: World, params: Params, planner=None) -> State:
    """State at t = 0: the start pose, no controller history, and the planner's initial memory
    (`planner_for(params, planner)`)."""
    dtype = jnp.result_type(world.start)
    pose = jnp.concatenate([world.start, world.heading[None]]).astype(dtype)
    zero = jnp.zeros(jnp.shape(world.heading), dtype)
    return State(
        pose=pose,
        t=jnp.zeros(jnp.shape(zero), jnp.int32),
        avoiding=jnp.zeros(jnp.shape(zero), bool),
        w_prev=zero,
        memory=planner_for(params, planner).init(world, params),
        metrics=initial_metrics(world, params),
        p_prev=None if world.motion is None else pose[:2],
    )


def finished(state: State, params: Params):
    """A world stops changing once it reached the target, used up t_max, or collided (if stopping)."""
    n_max = jnp.floor(params.t_max / params.dt + 0.5)
    m = state.metrics
    return m.reached | (state.t >= n_max) | (params.stop_on_collision & m.collided)


def _period(state: State, world: World, params: Params, planner, noise):
    """One period (docs/method.md steps 1–12): what every planner senses, the safety check of the pose,
    the planner's decision, the unicycle and the metrics; the next state and the period's record. The
    obstacles stand where they are after `state.t` periods (`motion`); the planner perceives them, and
    its own pose, through `noise`, and its command is applied with the actuator noise (`noise`)."""
    p, theta = state.pose[:2], state.pose[2]
    # One sine and cosine of θ per period: the barrier makes XLA compute them once; without it XLA copies
    # `trig.cos_sin` into every fusion that reads the heading (about 230 more element operations a period).
    heading = jax.lax.optimization_barrier(control.heading_vector(theta))
    truth = motion.world_at(world, state.t, params.dt)
    d_ro = perception.distances(p, truth)
    # The safety check of the pose the robot stands on reuses D_RO (step 12 of method.md, moved here so
    # that no second pass over the obstacles is needed); a run stopping on collision halts right here.
    checked = fold_clearance(state.metrics, perception.clearance_from(d_ro, truth, params), state.t,
                             own_contact(p, state.p_prev, d_ro, truth, params))
    halt = params.stop_on_collision & checked.collided
    seen, p_seen, theta_seen, d_ro_seen, drawn = noise_model.perceive(noise, truth, p, theta, d_ro, state.t, params)
    heading_seen = jax.lax.optimization_barrier(control.heading_vector(theta_seen)) if noise.pose else heading
    memory = state.memory
    if noise != noise_model.Noise() or world.motion is not None:  # the map changes: what derives from it too
        memory = planner.remap(memory, seen, params)
    decision, memory = planner.act(memory, Sense(p_seen, heading_seen, d_ro_seen, theta_seen), state, seen, params)
    v, w = noise_model.actuate(noise, decision.v, decision.w, drawn, params)
    avoid = decision.avoid
    _, _, v1 = control.attraction_law(p, heading, world.target, params)

    dt = params.dt
    p_new = p + v * dt * heading
    new = State(
        pose=jnp.concatenate([p_new, (theta + w * dt)[None]]),
        t=state.t + 1,
        avoiding=avoid,
        w_prev=w,
        memory=memory,
        metrics=update_metrics(checked, state, p_new, avoid, w, world, params),
        p_prev=None if state.p_prev is None else p,
    )
    record = Trajectory(
        pose=state.pose,
        alive=jnp.bool_(True),
        avoid=avoid,
        obstacle=decision.obstacle,
        direction=decision.direction,
        rc=decision.rc,
        v1=v1,
        v2=decision.v2,
        v=v,
        w=w,
        obstacles=None if world.motion is None else truth.obstacles,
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
        obstacles=record.obstacles,
    )


def _select(keep, old, new):
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), old, new)


def _step_with_record(state: State, world: World, params: Params, planner, noise):
    done = finished(state, params)
    new, record, halt = _period(state, world, params, planner, noise)
    frozen = _frozen_record(state, world, params, record)
    return _select(done, state, new), _select(done | halt, frozen, record)


def step(state: State, world: World, params: Params, planner=None, noise=None) -> State:
    """One control period of one world (a finished world is returned unchanged), with `planner` (static,
    see `planner_for`; default the orbital planner, with the orbital-plus mechanisms unless `params` is
    known to switch none on: pass `planners.orbital.Orbital()` under `jit` or `vmap` for the paper's
    modes alone, about a quarter of the cost, docs/benchmarks.md) and the perturbations `noise` (static,
    see `noise_for`; pass `noise.Noise()` under `jit` or `vmap` for the noiseless simulator)."""
    done = finished(state, params)
    new, _, _ = _period(state, world, params, planner_for(params, planner), noise_for(params, noise))
    return _select(done, state, new)


def rollout(world: World, params: Params, num_steps: int, record: bool = False, planner=None, noise=None):
    """Run one world for `num_steps` periods (`lax.scan`, compiled). Returns its `Outcome`, and with
    `record=True` also the per-period `Trajectory` (with the obstacles' rows when they move).
    `vmap` it (or use `survey`) for many worlds.
    `planner` (static): a planner object or a family name (`planner_for`); by default the orbital
    planner, with the orbital-plus mechanisms compiled in unless `params` is known to switch none on.
    `noise` (static, `noise_for`): by default the perturbations `params` may switch on. Under `vmap` or
    `jit` params are not known: pass `planners.orbital.Orbital()` and `noise.Noise()` there for the
    paper's noiseless modes alone."""
    return _rollout(world, params, num_steps, record, planner_for(params, planner), noise_for(params, noise))


@partial(jax.jit, static_argnames=("num_steps", "record", "planner", "noise"))
def _rollout(world: World, params: Params, num_steps: int, record: bool, planner, noise):
    traced("rollout")
    state = init_state(world, params, planner)
    if record:
        final, trajectory = jax.lax.scan(
            lambda s, _: _step_with_record(s, world, params, planner, noise), state, None, length=num_steps
        )
        return outcome(final, world, params), trajectory
    final = jax.lax.scan(lambda s, _: (step(s, world, params, planner, noise), None), state, None,
                         length=num_steps)[0]
    return outcome(final, world, params)
