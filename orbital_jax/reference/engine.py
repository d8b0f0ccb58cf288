"""Plain-Python reference engine: one control period (`period`, docs/method.md's steps), `step`, `outcome` and
`rollout` of one world, with the noise draws of the compiled simulator (`draws`: the very numbers it
draws). It is the oracle for the branch-free JAX simulator; numpy is used only to read the inputs and to
build the Trajectory arrays."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax.core.types import (
    Outcome,
    Params,
    Trajectory,
    World,
    num_steps_for,
)
from orbital_jax.reference import planners as reference_planners
from orbital_jax.reference.laws import (
    Geometry,
    Record,
    Scene,
    State,
    attraction_law,
    clearance,
    finished,
    geometry,
    initial_state,
    obstacles_at,
    orbital_decision,
    own_contact,
    perceived,
    read_params,
    read_world,
)
from orbital_jax.reference.robust import robust_decision
from orbital_jax.sim import noise
from orbital_jax.sim.noise import GROUPS


def period(state: State, scene: Scene, params: Params, geom: Geometry | None = None,
           planner: str = "orbital", drawn=None) -> tuple[State, Record]:
    """One control period (method.md steps 1-12) with `planner` (a family of `orbital_jax.planners`):
    the new state and what the period decided. `geom` (the world's `geometry`) is computed when not given,
    and every period from the perceived scene when the world is uncertain or moves.
    The planner decides on what it perceives (`perceived`, from this period's draws `drawn`) of the
    obstacles where they are now (`obstacles_at`); its command is applied with the actuator noise, and the
    metrics are the truth's (docs/robustness.md)."""
    x, y, theta = state.pose
    p, target = (x, y), scene.target
    _, _, v1 = attraction_law(p, theta, target, params)  # V1 is recorded in every period
    if finished(state, params):
        return state, Record(False, -1, 0, 0.0, v1, 0.0, 0.0, 0.0)
    estimate, seen = perceived(state, obstacles_at(scene, state.t, params), params, drawn)
    if drawn is not None or scene.velocity is not None or math.isfinite(params.sensing_range):
        geom = None  # the map changes: the groups and margins are those of the scene as perceived now
    memory = state.memory
    if planner == "orbital":
        decision = orbital_decision(estimate, seen, params, geometry(seen, params) if geom is None else geom)
    elif planner == "robust":
        decision, memory = robust_decision(estimate, seen, params)
    else:
        decision = reference_planners.DECISIONS[planner](estimate, seen, params)
    v, w, avoid, k, direction, rc, v2 = decision
    if drawn is not None:  # the actuator noise, after saturation
        v, w = v + params.v_noise * float(drawn.actuator[0]), w + params.w_noise * float(drawn.actuator[1])
    # Step 10: unicycle, explicit Euler.
    new_p = (x + v * math.cos(theta) * params.dt, y + v * math.sin(theta) * params.dt)
    t_new = state.t + 1
    # Step 12: metrics at the new pose, against the obstacles where they then stand.
    now = obstacles_at(scene, t_new, params)
    c = clearance(new_p, now, params)
    colliding = c < 0.0
    reached = math.dist(new_p, target) <= scene.target_radius
    first_collision = colliding and not state.collided
    new_state = State(
        pose=(new_p[0], new_p[1], theta + w * params.dt),
        t=t_new,  # step 11: the carried decisions
        avoiding=avoid,
        obstacle=k,
        direction=direction,
        rc=rc,
        v_prev=decision.v,
        w_command=decision.w,
        w_prev=w,
        reached=reached,
        reach_step=t_new if reached and not state.reached else state.reach_step,
        collided=state.collided or colliding,
        collision_step=t_new if first_collision else state.collision_step,
        # Standing obstacles: a first contact after the start is always the robot's own step.
        collision_at_fault=(scene.velocity is None or own_contact(new_p, p, now, params)) if first_collision
        else state.collision_at_fault,
        penetration=max(state.penetration, -c) if colliding else state.penetration,
        min_clearance=min(state.min_clearance, c),
        path_length=state.path_length + math.dist(new_p, p),
        switches=state.switches + (1 if state.t > 0 and avoid != state.avoiding else 0),
        avoid_steps=state.avoid_steps + (1 if avoid else 0),
        abs_w=state.abs_w + abs(w) * params.dt,
        abs_dw=state.abs_dw + (abs(w - state.w_prev) if state.t > 0 else 0.0),
        memory=memory,
    )
    return new_state, Record(avoid, k, direction, rc, v1, v2, v, w)


def draws(scene: Scene, t: int):
    """The noise draws of period t of the scene's world (`noise.draws`, every group, in JAX's current
    precision, as numpy arrays): the very numbers the compiled simulator draws."""
    drawn = noise.draws(np.asarray(scene.key, np.uint32), t, scene.slots, jnp.result_type(float))
    return jax.tree.map(np.asarray, drawn)


def noisy(params: Params) -> bool:
    """Whether `params` switch a noise on that draws random numbers (docs/robustness.md)."""

    return any(getattr(params, name) != 0.0 for group in ("perception", "pose", "actuator") for name in GROUPS[group])


def step(state: State, world: World | Scene, params: Params, planner: str = "orbital") -> State:
    """One control period (with the noise draws of period `state.t` when `params` are noisy); a finished
    world's state is returned unchanged."""
    scene = world if isinstance(world, Scene) else read_world(world)
    params = read_params(params)
    drawn = draws(scene, state.t) if noisy(params) else None
    return period(state, scene, params, planner=planner, drawn=drawn)[0]


def outcome(state: State, scene: Scene, params: Params) -> Outcome:
    """method.md "Outcomes after a rollout", as Python bool/int/float."""
    return Outcome(
        reached=state.reached,
        collided=state.collided,
        collision_at_fault=state.collision_at_fault,
        timed_out=not state.reached and not state.collided,
        success=state.reached and not state.collided,
        time_to_target=state.reach_step * params.dt if state.reached else math.nan,
        collision_time=state.collision_step * params.dt if state.collided else math.nan,
        penetration=state.penetration,
        path_length=state.path_length,
        min_clearance=state.min_clearance,
        switches=state.switches,
        time_avoiding=state.avoid_steps * params.dt,
        abs_w=state.abs_w,
        abs_dw=state.abs_dw,
        final_distance=math.dist(state.pose[:2], scene.target),
        steps=state.t,
    )


def rollout(world: World, params: Params = Params(), num_steps: int | None = None, record: bool = False,
            planner: str = "orbital"):
    """Run `num_steps` periods (default `num_steps_for(params)`) of one world with `planner` (a family of
    `orbital_jax.planners`).

    Returns the Outcome, or with `record=True` the pair (Outcome, Trajectory) whose rows hold the pose at
    the start of each period and the decisions taken in it (frozen rows once the world is finished).
    """
    n = num_steps_for(params) if num_steps is None else int(num_steps)
    scene, params = read_world(world), read_params(params)
    state, geom = initial_state(scene, params), geometry(scene, params) if planner == "orbital" else None
    poses, alive, records = [], [], []
    for _ in range(n):
        poses.append(state.pose)
        alive.append(not finished(state, params))
        drawn = draws(scene, state.t) if noisy(params) and not finished(state, params) else None
        state, row = period(state, scene, params, geom, planner, drawn)
        records.append(row)
    result = outcome(state, scene, params)
    if not record:
        return result

    def column(name, dtype):
        return np.array([getattr(r, name) for r in records], dtype=dtype)

    trajectory = Trajectory(
        pose=np.array(poses, dtype=np.float64).reshape(n, 3),
        alive=np.array(alive, dtype=bool),
        avoid=column("avoid", bool),
        obstacle=column("obstacle", np.int32),
        direction=column("direction", np.int32),
        rc=column("rc", np.float64),
        v1=column("v1", np.float64),
        v2=column("v2", np.float64),
        v=column("v", np.float64),
        w=column("w", np.float64),
    )
    return result, trajectory
