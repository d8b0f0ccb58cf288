"""The dynamic window approach (Fox, Burgard and Thrun 1997), as PythonRobotics'
`dynamic_window_approach.py` writes it, with circular obstacles of radius R_O instead of points.

Each period (docs/method.md, "Other planners"):
1. the window: the (v, w) reachable in one period under the acceleration limits, within the speed
   limits: [max(dwa_v_min, v − a dt), min(v_max, v + a dt)] × [max(−w_max, w − α dt), min(w_max, w + α dt)],
   (v, w) the previous command (the planner's own: under actuator noise, not what the robot applied);
2. the candidates: a grid over it, `numpy.arange` style (from the low end, spaced by the resolutions,
   the high end excluded);
3. each candidate rolled forward at constant (v, w) over the horizon with the simulator's unicycle
   (Euler with step `dwa_step`: the position from the current heading, then the heading; PythonRobotics
   turns first), its poses including the current one;
4. its cost: dwa_heading_gain × |the angle from the last pose's heading to the target| +
   dwa_speed_gain × (v_max − v) + dwa_clearance_gain / (the least distance from a pose to an obstacle's
   surface), infinite (rejected) when a pose's distance to a surface is at most R_R;
5. the cheapest applied (ties, infinite costs included, go to the last candidate of the grid in
   PythonRobotics' loop order, v outer, w inner); if it and the current speed are both below
   `dwa_stuck_speed`, the robot turns in place at −min(α, w_max) (PythonRobotics' stuck escape).

Every candidate and every obstacle is one array axis, the horizon a `fori_loop`: the grid's size is the
static part of the planner (`DynamicWindow`, built by `resolve` from the params), its resolutions,
limits and gains are traced.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax.core import trig
from orbital_jax.core.safe import safe_hypot
from orbital_jax.core.types import Params, State, World
from orbital_jax.method import selection
from orbital_jax.method.perception import influence_radius
from orbital_jax.planners.base import Decision, Sense, nearest


@dataclasses.dataclass(frozen=True)
class DynamicWindow:
    """The dynamic-window planner with room for `v_samples` × `w_samples` candidates and `steps`
    roll-forward steps (static shapes; `resolve` sizes them from the params)."""

    v_samples: int
    w_samples: int
    steps: int

    def init(self, world: World, params: Params):
        zero = jnp.zeros(jnp.shape(world.heading), jnp.result_type(world.start))
        return zero, zero  # (v, w) of the last command: the window's centre

    def remap(self, memory, world: World, params: Params):
        return memory  # nothing derived from the map

    def act(self, memory, sense: Sense, state: State, world: World, params: Params):
        v_now, w_now = memory
        v_lo, v_count = _axis(v_now, params.dwa_accel * params.dt, params.dwa_v_min, params.v_max,
                                    params.dwa_v_resolution)
        w_lo, w_count = _axis(w_now, params.dwa_yaw_accel * params.dt, -params.w_max, params.w_max,
                                    params.dwa_w_resolution)
        # The candidates, v outer and w inner (PythonRobotics' loop order), on a leading axis.
        i = jnp.arange(self.v_samples).repeat(self.w_samples)
        j = jnp.tile(jnp.arange(self.w_samples), self.v_samples)
        batch = (1,) * jnp.ndim(v_now)
        i, j = i.reshape((-1,) + batch), j.reshape((-1,) + batch)
        v = v_lo + i * params.dwa_v_resolution
        w = w_lo + j * params.dwa_w_resolution
        exists = (i < v_count) & (j < w_count)

        cost = _cost(v, w, sense.p, sense.theta, world, params, self.steps)
        # The cheapest existing candidate, ties to the last (PythonRobotics' `min_cost >= final_cost`, so
        # the last one too when every cost is infinite).
        best_cost = jnp.min(jnp.where(exists, cost, jnp.inf), axis=0)
        index = jnp.arange(exists.shape[0]).reshape((-1,) + batch)
        best = jnp.max(jnp.where(exists & (cost <= best_cost), index, -1), axis=0)
        some = best >= 0
        v_best = jnp.where(some, selection.pick(jnp.broadcast_to(v, exists.shape), jnp.maximum(best, 0)), 0.0)
        w_best = jnp.where(some, selection.pick(jnp.broadcast_to(w, exists.shape), jnp.maximum(best, 0)), 0.0)
        stuck = (jnp.abs(v_best) < params.dwa_stuck_speed) & (jnp.abs(v_now) < params.dwa_stuck_speed)
        w_best = jnp.where(some & stuck, -jnp.minimum(params.dwa_yaw_accel, params.w_max), w_best)

        near = world.valid & (sense.d_ro <= influence_radius(world, params))
        avoid = jnp.any(near, axis=0)
        zero = jnp.zeros_like(v_best)
        decision = Decision(v=v_best, w=w_best, avoid=avoid,
                            obstacle=jnp.where(avoid, nearest(near, sense.d_ro - world.obstacles[:, 2]), -1),
                            direction=zero, rc=zero, v2=zero)
        return decision, (v_best, w_best)


def _axis(now, reach, low, high, resolution):
    """One axis of the window [max(low, now − reach), min(high, now + reach)): its low end and its number
    of samples ceil(width / resolution) (numpy's arange length; 0 for an empty window)."""
    lo, hi = jnp.maximum(low, now - reach), jnp.minimum(high, now + reach)
    return lo, jnp.maximum(jnp.ceil((hi - lo) / resolution), 0.0)


def _cost(v, w, p, theta0, world: World, params: Params, steps: int):
    """The cost of every candidate (v, w) (leading axis, batch axes after) from the pose (p, θ0), rolled
    forward over round(dwa_horizon / dwa_step) ≤ `steps` steps."""
    h = params.dwa_step
    n = jnp.round(params.dwa_horizon / h)
    radius = world.obstacles[:, 2][:, None]  # (N, 1, ...): obstacles before the candidates
    cx, cy = world.obstacles[:, 0][:, None], world.obstacles[:, 1][:, None]
    valid = world.valid[:, None]

    def nearest_surface(x, y):  # least distance from (x, y) to an obstacle's surface, per candidate
        return jnp.min(jnp.where(valid, safe_hypot(x[None] - cx, y[None] - cy) - radius, jnp.inf), axis=0)

    x = jnp.broadcast_to(p[0], jnp.shape(v))
    y = jnp.broadcast_to(p[1], jnp.shape(v))
    theta = jnp.broadcast_to(theta0, jnp.shape(v))
    gap = nearest_surface(x, y)

    def body(k, carry):
        x, y, theta, gap = carry
        c, s = trig.cos_sin(theta)
        live = k < n
        x, y = jnp.where(live, x + v * h * c, x), jnp.where(live, y + v * h * s, y)
        theta = jnp.where(live, theta + w * h, theta)
        return x, y, theta, jnp.where(live, jnp.minimum(gap, nearest_surface(x, y)), gap)

    x, y, theta, gap = jax.lax.fori_loop(0, steps, body, (x, y, theta, gap))
    c, s = trig.cos_sin(theta)
    ex, ey = world.target[0] - x, world.target[1] - y
    heading_error = jnp.abs(trig.atan2(c * ey - s * ex, c * ex + s * ey))
    clearance = jnp.where(gap <= params.robot_radius, jnp.inf, params.dwa_clearance_gain / gap)
    return params.dwa_heading_gain * heading_error + params.dwa_speed_gain * (params.v_max - v) + clearance


def resolve(params: Params) -> DynamicWindow:
    """The grid that holds every configuration of `params` (concrete): the most samples a window of
    width 2 a dt can have on each axis, and the most roll-forward steps."""
    leaves = [params.dwa_accel, params.dwa_yaw_accel, params.dt, params.dwa_v_resolution,
              params.dwa_w_resolution, params.dwa_horizon, params.dwa_step]
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        raise ValueError("the dynamic window's grid is sized from concrete params: pass planner=planners.dwa."
                         "resolve(params) with the params outside jit or vmap")
    a, alpha, dt, v_res, w_res, horizon, step = (np.asarray(x, np.float64) for x in leaves)
    if np.any(v_res <= 0) or np.any(w_res <= 0) or np.any(step <= 0) or np.any(horizon < 0):
        raise ValueError("the dynamic window needs positive resolutions and step, and a horizon >= 0")
    # A window of width 2 reach holds floor(2 reach / res) + 1 samples at most: its rounded width may exceed
    # 2 reach by an ulp (4.000000000000001 steps of 0.01 in PythonRobotics' 0.04 m/s window: 5 samples), and
    # a float32 count by a few of its ulps (the slack: 1e-3 samples).
    samples = lambda reach, res: int(np.max(np.floor(2 * reach / res + 1e-3))) + 1  # noqa: E731
    return DynamicWindow(samples(a * dt, v_res), samples(alpha * dt, w_res), int(np.max(np.round(horizon / step))))
