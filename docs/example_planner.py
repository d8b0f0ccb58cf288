"""A planner of your own, run by the survey beside the built-in ones (docs/planners.md):

    orbital-survey --planner docs/example_planner.py:Steer --modes orbital,Steer

`Steer` heads for the target and, while an obstacle's surface is nearer than `reach`, is pushed away
from the nearest such obstacle, the more the nearer: the desired direction is the unit vector to the
target plus (reach − gap) / reach times the unit vector away from that obstacle's centre. It turns
toward that direction with a proportional gain and drives at v_max times the cosine of its heading
error (not backwards), then the simulator's speed limits. `steer_command` is the same law in plain
Python, one world at a time: the reference the compiled planner is tested against
(tests/test_user_planner.py).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from orbital_jax.method import control
from orbital_jax.method.selection import pick
from orbital_jax.planners import Decision, nearest


@dataclasses.dataclass(frozen=True)
class Steer:
    reach: float = 1.0  # surface gap below which an obstacle pushes [m]
    gain: float = 2.0  # heading gain [1/s]

    def init(self, world, params):
        return ()  # no memory

    def remap(self, memory, world, params):
        return memory  # nothing derived from the map

    def act(self, memory, sense, state, world, params):
        gap = sense.d_ro - world.obstacles[:, 2] - params.robot_radius  # (N, ...) surface gaps [m]
        near = world.valid & (gap < self.reach)
        k = nearest(near, gap)  # the nearest pushing obstacle (slot 0 where none)
        to_target = world.target - sense.p
        away = sense.p - pick(world.obstacles[:, :2], k)  # from its centre: (2, ...)
        push = jnp.where(jnp.any(near, axis=0), (self.reach - pick(gap, k)) / self.reach, 0.0)
        aim = to_target / jnp.linalg.norm(to_target, axis=0) + push * away / jnp.linalg.norm(away, axis=0)
        h = sense.heading
        error = jnp.arctan2(h[0] * aim[1] - h[1] * aim[0], h[0] * aim[0] + h[1] * aim[1])
        v, w = control.saturate(params.v_max * jnp.maximum(jnp.cos(error), 0.0), self.gain * error,
                                params.v_max, params.w_max)
        avoid = push > 0
        return Decision.command(v, w, avoid, jnp.where(avoid, k, -1)), memory


def steer_command(x, y, theta, target, obstacles, robot_radius, v_max, w_max, reach=1.0, gain=2.0):
    """Steer's (v, w) for one pose, in plain Python: `obstacles` a list of (x, y, r)."""
    gaps = [math.hypot(x - ox, y - oy) - r - robot_radius for ox, oy, r in obstacles]
    tx, ty = target[0] - x, target[1] - y
    aim = [tx / math.hypot(tx, ty), ty / math.hypot(tx, ty)]
    near = [i for i, gap in enumerate(gaps) if gap < reach]
    if near:
        k = min(near, key=lambda i: (gaps[i], i))
        ax, ay = x - obstacles[k][0], y - obstacles[k][1]
        push = (reach - gaps[k]) / reach
        aim = [aim[0] + push * ax / math.hypot(ax, ay), aim[1] + push * ay / math.hypot(ax, ay)]
    c, s = math.cos(theta), math.sin(theta)
    error = math.atan2(c * aim[1] - s * aim[0], c * aim[0] + s * aim[1])
    v, w = v_max * max(math.cos(error), 0.0), gain * error
    scale = max(abs(v) / v_max, abs(w) / w_max, 1.0)  # the simulator's saturation: keep v : w
    return v / scale, w / scale
