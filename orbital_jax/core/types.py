"""Containers: the world, the parameters, the simulator state and its outputs.

All are frozen dataclasses registered as pytrees, so they pass through `jit`, `vmap` and `lax.scan`.
Every field of `Params` is a traced leaf, the switches included: orbital and reactive activation, or any
rule ablation, run in one compiled batch. Only shapes (obstacle slots, number of steps) are static.
Units are SI throughout: metres, seconds, radians.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import jax
import numpy as np

Array = Any  # a jax.Array, a numpy array or a Python scalar, depending on where the container is used


def _pytree(cls):
    return jax.tree_util.register_dataclass(dataclasses.dataclass(frozen=True)(cls))


@_pytree
class Params:
    """Controller and simulation parameters (the author's course values where he gives one; README justifies each).

    Scalars, or arrays of equal leading shape for a sweep (`vmap` over params).
    """

    robot_radius: Array = 0.8  # R_R [m], the robot's bounding circle (author's course code)
    margin: Array = 0.5  # safety margin in R_I = R_R + R_O + margin [m] (author)
    target_radius: Array = 0.2  # R_T [m], default for worlds that give none (author)
    speed: Array = 0.5  # nominal linear speed of the avoidance law [m/s] (author)
    v_max: Array = 0.5  # linear speed limit [m/s]; equal to `speed`: both controllers share one top speed
    w_max: Array = 2.0  # angular speed limit [rad/s]
    k: Array = 0.1  # K, attraction gain, eq. 3 [1/s] (author)
    k_p: Array = 15.0  # K_p, heading gain, eq. 9 [1/s] (author)
    l1: Array = 0.1  # l1, abscissa of the controlled point P_t [m]; must be <= R_T so that the axle centre ends in the target
    xi: Array = 0.3  # ξ, attractive-phase offset R_c = R_I − ξ, Rule 3 [m] (author)
    rc_growth: Array = 0.3  # repulsive-phase growth of R_c [m/s] (author: 0.03 m per 0.1 s)
    dt: Array = 0.1  # control period [s] (author)
    t_max: Array = 200.0  # time limit of a run [s]
    orbital: Array = True  # Algorithm 1 activation: True orbital (segment test), False reactive (D_RO test)
    rule2: Array = True  # keep the limit-cycle direction while avoidance stays active (Rule 2)
    rule3: Array = True  # use the ξ offset in the attractive phase (Rule 3); off means R_c = R_I
    rule1_edge: Array = True  # Rule 1 ranks by D_RO − R_I (distance to the circle of influence), not D_RO
    rule2_overlap: Array = False  # Rule 2 keeps it across a change of obstacle only if the R_I circles overlap (fig. 7)
    attraction_saturated: Array = True  # the attraction law obeys v_max too; off: only its w is bounded (w_max)
    avoidance_constant_speed: Array = False  # avoidance clips v and w each to its bound instead of scaling both
    stop_on_collision: Array = False  # end the run at the first collision instead of going on
    # The mechanisms of orbital-plus (docs/method.md, "Beyond the paper"), all off in the paper's modes.
    tangent_orbits: Array = False  # margins reduced so the orbits of obstacles the robot can pass between are at most tangent
    group_rule2: Array = False  # Rule 2 keeps the direction only across obstacles of one group (gaps narrower than the robot)
    group_phase: Array = False  # the repulsive phase waits until no other member of the group constrains the way
    lookahead: Array = False  # a fresh direction goes round the group on the side of the shorter way to the target
    tangent_approach: Array = False  # outside the orbit, head for its tangent point instead of the cycle's field
    safe_tracking: Array = False  # dead-beat heading gain, w-only bound while avoiding, speed that keeps every obstacle out
    pass_clearance: Array = 0.1  # room beyond 2 R_R a gap needs for the robot to pass between two obstacles [m]
    # The potential field (`planners.apf`, Khatib 1986): repulsion ½ η (1/ρ − 1/ρ₀)² from every obstacle
    # whose surface gap ρ to the robot's disc is below ρ₀; the attraction is K's (`k`), conic beyond v_max/K.
    apf_eta: Array = 0.05  # η, repulsive gain [m⁴/s]: the field is a velocity (m/s)
    apf_rho0: Array = 1.0  # ρ₀, distance of influence of an obstacle, surface to surface [m]
    # The dynamic window (`planners.dwa`, Fox, Burgard and Thrun 1997); `v_max` and `w_max` bound it.
    dwa_v_min: Array = 0.0  # lowest linear speed of the window [m/s] (negative: reversing allowed)
    dwa_accel: Array = 0.5  # linear acceleration limit: the window is v ± dwa_accel·dt [m/s²]
    dwa_yaw_accel: Array = 5.0  # angular acceleration limit: the window is w ± dwa_yaw_accel·dt [rad/s²]
    dwa_v_resolution: Array = 0.0499  # spacing of the sampled linear speeds [m/s] (just under half the window: 3)
    dwa_w_resolution: Array = 0.0999  # spacing of the sampled angular speeds [rad/s] (11 over the window)
    dwa_horizon: Array = 3.0  # time each candidate is rolled forward at constant (v, w) [s]
    dwa_step: Array = 0.25  # integration step of that roll-forward [s]
    dwa_heading_gain: Array = 0.15  # weight of the heading-to-target cost [1/rad]
    dwa_clearance_gain: Array = 1.0  # weight of the clearance cost 1/min distance [m]
    dwa_speed_gain: Array = 1.0  # weight of the speed cost v_max − v [s/m]
    dwa_stuck_speed: Array = 0.001  # below this speed, chosen and current, the robot turns in place [m/s]
    # Uncertainty (`noise`, docs/robustness.md): what the planner perceives and what the robot does, each
    # redrawn every period from the world's key; all zero (and an unlimited range) is the exact, noiseless run.
    # Collisions, clearance and the metrics are always judged on the true geometry and motion.
    obstacle_noise: Array = 0.0  # standard deviation of each perceived obstacle centre, per axis [m]
    radius_noise: Array = 0.0  # standard deviation of each perceived obstacle radius (kept >= 0) [m]
    pose_noise: Array = 0.0  # standard deviation of the robot's estimate of its own position, per axis [m]
    heading_noise: Array = 0.0  # standard deviation of the robot's estimate of its own heading [rad]
    sensing_range: Array = math.inf  # obstacles whose surface is farther than this are not perceived [m]
    v_noise: Array = 0.0  # standard deviation of the noise added to the applied linear speed, after saturation [m/s]
    w_noise: Array = 0.0  # standard deviation of the noise added to the applied angular speed, after saturation [rad/s]
    # The robust planner (`planners.robust`, docs/method.md "Estimation, margins and prediction"): its
    # mechanisms, all off outside the robust modes, and the sensor model it assumes (the levels its filters
    # are built for, stated by the user: never the simulator's own levels above).
    estimation: Array = False  # filter the obstacles (position, velocity, radius) and the robot's pose; remember obstacles
    uncertainty_margins: Array = False  # grow every obstacle's radius by z σ of its estimate (z: `confidence`)
    prediction: Array = False  # an obstacle stands where it will be at the closest approach (≤ prediction_horizon)
    moving_safety: Array = False  # the safe speed against each obstacle's disc over the next period, margins included
    target_margins: Array = False  # an obstacle's margin shrinks (≥ 0) so that its circle of influence leaves the target out
    assumed_obstacle_noise: Array = 0.05  # σ of a perceived obstacle centre, per axis, the filters assume [m]
    assumed_radius_noise: Array = 0.02  # σ of a perceived radius the filters assume [m]
    assumed_pose_noise: Array = 0.05  # σ of the perceived position, per axis, the filters assume [m]
    assumed_heading_noise: Array = 0.05  # σ of the perceived heading the filters assume [rad]
    assumed_v_noise: Array = 0.05  # σ of the applied linear speed about the command the filters assume [m/s]
    assumed_w_noise: Array = 0.1  # σ of the applied angular speed about the command the filters assume [rad/s]
    assumed_obstacle_accel: Array = 0.02  # σ_a of an obstacle's white-noise acceleration (its motion model) [m/s²]
    assumed_obstacle_speed: Array = 0.2  # σ of an obstacle's velocity, per axis, when first perceived [m/s]
    confidence: Array = 0.99  # the planning margins' one-sided confidence level (z = 2.33), in [0.5, 1)
    safety_confidence: Array = 0.999  # the safe speed's per-period confidence level (z = 3.09), in [0.5, 1)
    prediction_horizon: Array = 3.0  # the farthest ahead an obstacle's closest approach is predicted [s]

    def replace(self, **changes) -> "Params":
        unknown = set(changes) - set(PARAM_NAMES)
        if unknown:
            raise ValueError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
        # Python ints become floats (flags stay bools): a weakly typed int leaf would compile a second
        # program for what is the same computation.
        floats = {k: float(v) if isinstance(v, int) and not isinstance(v, bool) and k not in FLAG_NAMES else v
                  for k, v in changes.items()}
        return dataclasses.replace(self, **floats)


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Params))
FLAG_NAMES: tuple[str, ...] = ("orbital", "rule2", "rule3", "rule1_edge", "rule2_overlap", "attraction_saturated",
                               "avoidance_constant_speed", "stop_on_collision", "tangent_orbits", "group_rule2",
                               "group_phase", "lookahead", "tangent_approach",
                               "safe_tracking", "estimation", "uncertainty_margins", "prediction", "moving_safety",
                               "target_margins")

# The mechanisms of orbital-plus (`plus`, docs/method.md "Beyond the paper"), each a switch above.
PLUS_MECHANISMS: tuple[str, ...] = ("tangent_orbits", "group_rule2", "group_phase", "lookahead",
                                    "tangent_approach", "safe_tracking")

# The mechanisms of the robust planner (`planners.robust`), each a switch above.
ROBUST_MECHANISMS: tuple[str, ...] = ("estimation", "uncertainty_margins", "prediction", "moving_safety",
                                      "target_margins")


def num_steps_for(params: Params) -> int:
    """The static horizon for `rollout` and the survey: the most control periods round(t_max / dt) that
    any configuration of `params` (scalars, or stacked configurations) runs. Counted in float32 and in
    float64, the larger taken, so that it covers the count `simulate.finished` stops each run at in
    either precision; a run stops at its own count, never at a larger horizon."""
    counts = [np.floor(np.asarray(params.t_max, real) / np.asarray(params.dt, real) + real(0.5))
              for real in (np.float32, np.float64)]
    return int(max(np.max(c) for c in counts))


@_pytree
class Motion:
    """Moving obstacles (`motion`): each centre moves at a constant velocity and reflects at the border of
    the rectangle `bounds` (infinite bounds: no reflection). Shapes are one world's, batch axes follow."""

    velocity: Array  # (N, 2) vx, vy of each obstacle [m/s]
    bounds: Array  # (4,) x_min, y_min, x_max, y_max of the rectangle the centres stay in [m]


@_pytree
class World:
    """One world: robot start, target and obstacle slots (N fixed; `valid` masks the padding).

    The shapes below are one world's. A batch of worlds (`worlds.generate`, `stack_worlds`) adds a
    leading axis; the simulator also takes the batch axes last (`simulate`), as the survey does
    internally."""

    start: Array  # (2,) axle-centre position [m]
    heading: Array  # () initial θ [rad]
    target: Array  # (2,) target centre T [m]
    target_radius: Array  # () R_T [m]
    obstacles: Array  # (N, 3) rows x, y, R_O [m] (at t = 0 when they move)
    valid: Array  # (N,) bool, False for padding slots
    key: Array = None  # (2,) uint32, the world's noise key (`noise`; `noise.world_key`); None: none drawn
    motion: Any = None  # `Motion` of moving obstacles (`motion`), or None: every obstacle stands still

    @property
    def num_slots(self) -> int:
        """N, for one world or a batch with a leading axis."""
        return self.obstacles.shape[-2]


def make_world(
    start: Sequence[float],
    target: Sequence[float],
    obstacles: Sequence[Sequence[float]] = (),
    heading: float | None = None,
    target_radius: float | None = None,
    num_slots: int | None = None,
    params: Params = Params(),
    velocities: Sequence[Sequence[float]] | None = None,
    bounds: Sequence[float] | None = None,
    key=None,
) -> World:
    """Build a `World` of numpy arrays (float64). `heading` defaults to facing the target,
    `target_radius` to `params.target_radius`; obstacles are padded to `num_slots` slots. `velocities`
    (one (vx, vy) per obstacle [m/s]) makes them move (`Motion`), reflecting at `bounds` (x_min, y_min,
    x_max, y_max; default unbounded); `key` (2 uint32, `noise.world_key`; default 0, 0) seeds the
    world's noise."""
    obstacles = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    # At least one slot: a padded, invalid slot keeps every reduction over obstacles well defined.
    n = max(len(obstacles), 1) if num_slots is None else num_slots
    if n < max(len(obstacles), 1):
        raise ValueError(f"{len(obstacles)} obstacles do not fit in {n} slots")
    start = np.asarray(start, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if heading is None:
        heading = math.atan2(target[1] - start[1], target[0] - start[0])
    if target_radius is None:
        target_radius = float(params.target_radius)
    slots = np.zeros((n, 3))
    slots[: len(obstacles)] = obstacles
    valid = np.arange(n) < len(obstacles)
    motion = None
    if velocities is not None:
        velocity = np.zeros((n, 2))
        velocity[: len(obstacles)] = np.asarray(velocities, dtype=np.float64).reshape(len(obstacles), 2)
        motion = Motion(velocity, np.asarray((-math.inf, -math.inf, math.inf, math.inf) if bounds is None
                                             else bounds, dtype=np.float64))
    elif bounds is not None:
        raise ValueError("bounds without velocities: nothing moves")
    key = np.zeros(2, np.uint32) if key is None else np.asarray(key, dtype=np.uint32)
    return World(start, np.float64(heading), target, np.float64(target_radius), slots, valid, key, motion)


def stack_worlds(worlds: Sequence[World], num_slots: int | None = None) -> World:
    """Stack worlds into one batched `World` (leading axis), padding every one to the same slot count.
    If some worlds move, the others get standing obstacles (zero velocities, unbounded); keys must be
    given for all worlds or none."""
    n = max(w.num_slots for w in worlds) if num_slots is None else num_slots
    keyed = {w.key is not None for w in worlds}
    if len(keyed) > 1:
        raise ValueError("some worlds have a noise key and some have none")
    moving = any(w.motion is not None for w in worlds)
    padded = []
    for w in worlds:
        extra = n - w.num_slots
        if extra < 0:
            raise ValueError(f"a world with {w.num_slots} obstacle slots does not fit in {n}")
        motion = w.motion
        if moving:
            still = Motion(np.zeros((w.num_slots, 2)), np.array([-math.inf, -math.inf, math.inf, math.inf]))
            motion = dataclasses.replace(motion or still,
                                         velocity=np.concatenate([np.asarray((motion or still).velocity),
                                                                  np.zeros((extra, 2))]))
        padded.append(
            dataclasses.replace(
                w,
                obstacles=np.concatenate([np.asarray(w.obstacles), np.zeros((extra, 3))]),
                valid=np.concatenate([np.asarray(w.valid), np.zeros(extra, bool)]),
                motion=motion,
            )
        )
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *padded)


@_pytree
class Metrics:
    """Running metrics (docs/reference.md), reduced inside the scan (counts in control periods)."""

    reached: Array  # bool
    reach_step: Array  # int32, first period with |p − T| <= R_T, −1 if never
    collided: Array  # bool
    collision_step: Array  # int32, first period in collision, −1 if never
    collision_at_fault: Array  # bool, the first collision came from the robot's own step (`metrics.own_contact`)
    penetration: Array  # deepest overlap robot/obstacle [m], 0 if none
    min_clearance: Array  # min over the run of |p − c_i| − R_R − R_O,i [m]
    path_length: Array  # [m]
    switches: Array  # int32, changes of active controller between consecutive periods
    avoid_steps: Array  # int32, periods with the avoidance controller active
    abs_w: Array  # ∫|w| dt [rad]
    abs_dw: Array  # Σ|w_k − w_{k−1}| = ∫|ẇ| dt [rad/s]


@_pytree
class Geometry:
    """What the orbital-plus mechanisms derive from a world once per run (`method.plus_mechanisms.geometry`); shapes are
    one world's, batch axes follow them."""

    group: Array  # (N,) int32, the group of each obstacle slot: the lowest slot index of its group
    margin: Array  # (N,) the margin of each obstacle's circle of influence with tangent orbits [m]


@_pytree
class State:
    """Simulator state of one world between two control periods (docs/method.md); shapes are one
    world's, batch axes follow them (`simulate`)."""

    pose: Array  # (3,) x, y, θ (θ not wrapped)
    t: Array  # int32, periods done
    avoiding: Array  # bool, the planner's obstacle avoidance was active in the previous period
    w_prev: Array  # angular speed applied in the previous period [rad/s]
    memory: Any  # the planner's own carried state (`planners`: e.g. the orbital planner's obstacle, direction, R_c)
    metrics: Metrics
    # (2,) the position one period ago (the start at t = 0) where obstacles move, else None: whether a
    # collision is the robot's own doing (`metrics.own_contact`); with standing obstacles every one is.
    p_prev: Array = None


@_pytree
class Trajectory:
    """Per-period record (record=True): values at the start of each period and its decisions."""

    pose: Array  # (T, 3)
    alive: Array  # (T,) bool, the period was computed (the world was not finished)
    avoid: Array  # (T,) bool, obstacle-avoidance controller active
    obstacle: Array  # (T,) int32, avoided obstacle, −1 if none
    direction: Array  # (T,) +1 clockwise, −1 counter-clockwise, 0 if none
    rc: Array  # (T,) limit-cycle radius [m], 0 if none
    v1: Array  # (T,) V1 = ½ d², eq. 4
    v2: Array  # (T,) V2 = ½ θ_e², eq. 11 (0 when not avoiding)
    v: Array  # (T,) applied linear speed [m/s]
    w: Array  # (T,) applied angular speed [rad/s]
    obstacles: Array = None  # (T, N, 3) the obstacles' true rows at the start of each period when they move, else None


@_pytree
class Outcome:
    """Per-world results of a run (runs.csv's columns, docs/reference.md), derived from the final `State`."""

    reached: Array
    collided: Array
    collision_at_fault: Array  # the first contact came from the robot's own step (docs/reference.md)
    timed_out: Array  # neither reached nor collided
    success: Array  # reached and never collided
    time_to_target: Array  # [s], NaN when not reached
    collision_time: Array  # [s], NaN when no collision
    penetration: Array
    path_length: Array
    min_clearance: Array
    switches: Array
    time_avoiding: Array
    abs_w: Array
    abs_dw: Array
    final_distance: Array
    steps: Array  # periods computed (the world's live steps)


OUTCOME_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Outcome))
