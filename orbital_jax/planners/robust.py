"""The robust limit-cycle planner (`orbital-robust`, `reactive-robust`; docs/method.md, "Estimation,
margins and prediction"): the orbital planner with the orbital-plus mechanisms, run on what it estimates
instead of what it perceives this period. Each mechanism is a traced switch of `Params`
(`ROBUST_MECHANISMS`):

- `estimation`: the obstacles and the robot's pose are filtered (`method.estimation`); obstacles are
  remembered out of sensing range. Off: this period's perception, with the assumed noise as its
  uncertainty.
- `uncertainty_margins`: every obstacle's radius grows by z σ, σ the standard deviation of the robot–
  obstacle distance (the obstacle's position, the robot's and the radius) and z the `confidence` quantile
  of the normal law, so that every radius the planner derives (its circle of influence and orbit, its
  groups and passable gaps, its safe speed) grows with it.
- `prediction`: an obstacle stands where it will be at the time of closest approach of the robot (moving
  at v_max along its heading) and the obstacle (moving at its estimated velocity), at most
  `prediction_horizon` ahead, its uncertainty grown accordingly (the limit cycle shifted along the
  obstacle's velocity, after Boldrer et al., IEEE RA-L 5(2), 2020).
- `target_margins`: an obstacle's orbit margin shrinks (never below 0) so that its circle of influence
  leaves the target disc out (`target_margins`).
- `moving_safety`: the safe speed of orbital-plus against every obstacle's disc over the next period: its
  centre moved half a period along its estimated velocity, its radius grown by half a period's travel, its
  margin and the robot's own assumed actuation and heading errors over the period (`safety_world`).

What `moving_safety` guarantees (docs/method.md): if in a period every obstacle's true centre and radius,
the robot's true position, and the applied speed and heading lie within the z_s σ bounds of the estimates
(z_s the `safety_confidence` quantile),
and every obstacle moves at its estimated velocity, the robot's step in that period does not bring it into
contact (the straight step keeps out of a disc that holds the obstacle throughout the period). It says
nothing of an obstacle that drives into a robot at rest (`collision_at_fault` tells those apart).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax.scipy.special import ndtri

from orbital_jax.core.safe import safe_divide, safe_hypot
from orbital_jax.core.types import Geometry, Params, State, World
from orbital_jax.method import control, estimation, perception
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.planners.base import Sense
from orbital_jax.planners.orbital import Memory as OrbitalMemory
from orbital_jax.planners.orbital import Orbital


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Memory:
    """The robust planner's memory: the orbital planner's, the obstacle tracks, the pose estimate and the
    command (v, w) of the previous period (2, ...), which the pose filter's prediction moves by."""

    orbital: OrbitalMemory
    track: estimation.Track
    pose: estimation.PoseEstimate
    command: jax.Array


def z_score(confidence):
    """z, the `confidence` quantile of the standard normal law (0.99: 2.33)."""
    return ndtri(confidence)


def _world(world: World, centre, radius, valid) -> World:
    return dataclasses.replace(world, obstacles=jnp.concatenate([centre, radius[:, None]], axis=1), valid=valid)


def closest_approach(track: estimation.Track, p, heading, params: Params):
    """τ per obstacle: when the robot, moving from p at v_max along `heading`, and the obstacle, at its
    estimated velocity, come closest (0 when they move apart, or the obstacle is not known to move:
    `moving`), at most `prediction_horizon` and at most margin / (z σ_v): no farther than the velocity's
    uncertainty keeps the predicted position within the paper's margin."""
    rx, ry = track.centre[:, 0] - p[0], track.centre[:, 1] - p[1]
    ux, uy = track.velocity[:, 0] - params.v_max * heading[0], track.velocity[:, 1] - params.v_max * heading[1]
    known = safe_divide(params.margin, z_score(params.confidence) * jnp.sqrt(track.p_vv), params.prediction_horizon)
    tau = jnp.clip(safe_divide(-(rx * ux + ry * uy), ux * ux + uy * uy), 0.0, jnp.minimum(params.prediction_horizon, known))
    return jnp.where(moving(track, params), tau, 0.0)


def moving(track: estimation.Track, params: Params):
    """Whether each obstacle is known to move: its estimated speed beyond the `confidence` quantile of
    the χ² law with 2 degrees of freedom, |u|² > −2 ln(1 − confidence) p_vv (a standing obstacle passes
    the test with probability 1 − confidence). One not known to move is not predicted: its position's
    growth along τ would make every standing obstacle ahead of the robot swell and shrink as it passes."""
    speed2 = track.velocity[:, 0] ** 2 + track.velocity[:, 1] ** 2
    return speed2 > -2.0 * jnp.log1p(-params.confidence) * track.p_vv


def remembered(track: estimation.Track, perceived, params: Params) -> estimation.Track:
    """The tracks with those out of sight (not `perceived`) forgotten once their position's margin z σ
    exceeds the paper's margin: one seen once and long left behind would otherwise grow to block the way
    (a forgotten obstacle starts afresh when it is perceived again)."""
    kept = perceived | (z_score(params.confidence) * jnp.sqrt(track.p_pp) <= params.margin)
    return dataclasses.replace(track, seen=track.seen & kept)


def planning_world(world: World, track: estimation.Track, pose_variance, p, heading, params: Params) -> World:
    """The world the orbital planner acts on: each tracked obstacle where `prediction` puts it, its radius
    grown by the `uncertainty_margins`; with every switch off, the perceived world itself, bit for bit."""
    tau = jnp.where(params.prediction, closest_approach(track, p, heading, params), 0.0)
    centre = track.centre + track.velocity * tau[:, None]
    variance = track.p_pp + tau * (2.0 * track.p_pv + tau * track.p_vv) + pose_variance + track.p_r
    grown = jnp.where(params.uncertainty_margins, z_score(params.confidence) * jnp.sqrt(variance), 0.0)
    return _world(world, centre, track.radius + grown, track.seen)


def safety_world(world: World, track: estimation.Track, pose_variance, params: Params) -> World:
    """Every tracked obstacle as a disc that holds it throughout the next period (`moving_safety`): centre
    c + u dt/2, radius R_O + |u| dt/2 + z_s (σ + σ_v dt + σ_θ v_max dt), σ as in `planning_world` and
    z_s the `safety_confidence` quantile (a run meets its obstacles in thousands of periods: at a
    per-period level of 0.99 some of them fall outside the disc)."""
    half = 0.5 * params.dt
    speed = jnp.sqrt(track.velocity[:, 0] ** 2 + track.velocity[:, 1] ** 2)
    sigma = jnp.sqrt(track.p_pp + pose_variance + track.p_r)
    spread = sigma + params.dt * (params.assumed_v_noise + params.assumed_heading_noise * params.v_max)
    grown = jnp.where(params.uncertainty_margins, z_score(params.safety_confidence) * spread, 0.0)
    return _world(world, track.centre + track.velocity * half, track.radius + speed * half + grown, track.seen)


def target_margins(geometry: Geometry, world: World, params: Params) -> Geometry:
    """`target_margins`: each obstacle's orbit margin cut to what leaves the target disc outside its circle
    of influence, min(m_i, max(D_TO − R_R − R_O − R_T, 0)): an obstacle that moved next to the target
    would otherwise keep the robot on its orbit for ever (the families keep targets out of every circle
    of influence at t = 0 only)."""
    d_to = safe_hypot(world.obstacles[:, 0] - world.target[0], world.obstacles[:, 1] - world.target[1])
    room = jnp.maximum(d_to - params.robot_radius - world.obstacles[:, 2] - world.target_radius, 0.0)
    return dataclasses.replace(geometry, margin=jnp.where(params.target_margins, jnp.minimum(geometry.margin, room),
                                                          geometry.margin))


@dataclasses.dataclass(frozen=True)
class Robust:
    """The robust planner: the extended orbital planner (`planners.orbital`) on its own estimates."""

    def init(self, world: World, params: Params) -> Memory:
        dtype = jnp.result_type(world.obstacles)
        zero = jnp.zeros(jnp.shape(world.heading), dtype)
        # The orbital memory of an extended planner, its geometry a placeholder: `act` derives the groups and
        # margins from the planning world before its first use.
        orbital = dataclasses.replace(Orbital(False).init(world, params), geometry=plus.no_geometry(world, params))
        return Memory(orbital=orbital, track=estimation.no_track(world.valid, dtype),
                      pose=estimation.measured_pose(world.start.astype(dtype), zero, params),
                      command=jnp.stack([zero, zero]))

    def remap(self, memory: Memory, world: World, params: Params) -> Memory:
        """Its map is its own estimate, rebuilt in `act` every period."""
        return memory

    def act(self, memory: Memory, sense: Sense, state: State, world: World, params: Params):
        """Estimate (`estimation`), act as orbital-plus on the planning world, then bound the speed on the
        safety world (module docstring)."""
        def estimated(filtered, perceived):  # the filter's estimate, or this period's perception alone
            return jax.tree.map(lambda a, b: jnp.where(params.estimation, a, b), filtered, perceived)

        centre, radius = world.obstacles[:, :2], world.obstacles[:, 2]
        track = estimated(estimation.track(memory.track, centre, radius, world.valid, params),
                          estimation.measured(centre, radius, world.valid, params))
        pose = estimated(estimation.pose(memory.pose, memory.command, sense.p, sense.theta, state.t == 0, params),
                         estimation.measured_pose(sense.p, sense.theta, params))
        p, theta = pose.mean[:2], pose.mean[2]
        heading = jnp.where(params.estimation, control.heading_vector(theta), sense.heading)
        pose_variance = estimation.position_variance(pose)

        track = remembered(track, world.valid, params)
        planned = planning_world(world, track, pose_variance, p, heading, params)
        orbital = Orbital(True)
        inner = orbital.remap(memory.orbital, planned, params)
        inner = dataclasses.replace(inner, geometry=target_margins(inner.geometry, planned, params))
        decision, inner = orbital.act(inner, Sense(p, heading, perception.distances(p, planned), theta), state,
                                      planned, params)
        v_safe, w_safe = plus.safe_speed(decision.v, decision.w, p, heading, decision.direction,
                                         safety_world(world, track, pose_variance, params), params, inside_blocks=True)
        v = jnp.where(params.moving_safety, v_safe, decision.v)
        w = jnp.where(params.moving_safety, w_safe, decision.w)
        decision = decision._replace(v=v, w=w)
        return decision, Memory(orbital=inner, track=track, pose=pose, command=jnp.stack([v, w]))


def resolve(params: Params) -> Robust:
    """The robust planner (every configuration runs the same program; its switches are traced)."""
    return Robust()
