"""The artificial potential field (Khatib 1986), in the continuous form a controller uses.

The robot descends U = U_att + Σ U_rep,i (docs/method.md, "Other planners"):
- attraction: quadratic ½ K d² within d* = v_max / K of the target, conic K d* d beyond (continuous
  gradient), so that the attraction alone commands the speed min(K d, v_max) of the paper's attraction law;
- repulsion from each obstacle whose surface gap to the robot's disc ρ_i = D_RO,i − R_O,i − R_R is below
  ρ₀: ½ η (1/ρ_i − 1/ρ₀)², whose force η (1/ρ_i − 1/ρ₀) / ρ_i² points away from the obstacle's centre.
The command is the field F = −∇U as a velocity: v = |F|, and the heading tracks the field's direction
with the heading law of the other controllers (eq. 9: w = θ̇_d + K_p θ_e, θ̇_d exact along the motion, a
forward-mode derivative), then the same saturation, which keeps the ratio of v and w.

Its local minima (F = 0 away from the target: a robot at rest in front of obstacles) are a property of
the method, not an accident of this implementation: runs that end in one time out, and the survey counts
them (docs/baselines.md).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from orbital_jax.core import trig
from orbital_jax.core.safe import RHO_FLOOR, safe_divide, safe_hypot
from orbital_jax.core.types import Params, State, World
from orbital_jax.method import control
from orbital_jax.planners.base import Decision, Sense, nearest


def field(p, world: World, params: Params):
    """F = −∇U at p (x, y first, batch axes after), and which obstacles repel (ρ < ρ₀)."""
    ex, ey = world.target[0] - p[0], world.target[1] - p[1]
    d = safe_hypot(ex, ey)
    # Quadratic within d*, conic beyond: K e, or v_max e / d (continuous at d = d* = v_max / K).
    scale = jnp.where(params.k * d <= params.v_max, params.k, safe_divide(params.v_max, d))
    rx, ry = p[0] - world.obstacles[:, 0], p[1] - world.obstacles[:, 1]
    d_ro = safe_hypot(rx, ry)
    rho = d_ro - world.obstacles[:, 2] - params.robot_radius
    repels = world.valid & (rho < params.apf_rho0)
    rho = jnp.maximum(rho, RHO_FLOOR)
    push = jnp.where(repels, params.apf_eta * (1.0 / rho - 1.0 / params.apf_rho0) / (rho * rho), 0.0)
    push = safe_divide(push, d_ro)  # times the unit vector (p − c) / D_RO
    return jnp.stack([scale * ex + jnp.sum(push * rx, axis=0), scale * ey + jnp.sum(push * ry, axis=0)]), repels


@dataclasses.dataclass(frozen=True)
class PotentialField:
    """The potential-field planner (no memory)."""

    def init(self, world: World, params: Params):
        return ()

    def remap(self, memory, world: World, params: Params):
        return memory  # nothing derived from the map

    def act(self, memory, sense: Sense, state: State, world: World, params: Params):
        """v = |F|, w = θ̇_d + K_p θ_e toward F's direction, saturated (keeping their ratio)."""
        heading = sense.heading
        f, repels = field(sense.p, world, params)
        speed = safe_hypot(f[0], f[1])
        # θ̇_d = (F × Ḟ) / |F|², Ḟ the derivative of F along the motion ṗ = min(|F|, v_max) h.
        _, f_dot = jax.jvp(lambda q: field(q, world, params)[0], (sense.p,),
                           (jnp.minimum(speed, params.v_max) * heading,))
        norm2 = f[0] * f[0] + f[1] * f[1]
        fx, fy = jnp.where(norm2 > 0, f[0], 1.0), jnp.where(norm2 > 0, f[1], 0.0)
        theta_e = trig.atan2(heading[0] * fy - heading[1] * fx, heading[0] * fx + heading[1] * fy)
        theta_d_dot = safe_divide(f[0] * f_dot[1] - f[1] * f_dot[0], norm2)
        # Where F = 0 (a stationary point of U) the robot stands still: v = w = 0.
        w = jnp.where(norm2 > 0, theta_d_dot + params.k_p * theta_e, 0.0)
        v, w = control.saturate(speed, w, params.v_max, params.w_max)
        avoid = jnp.any(repels, axis=0)
        zero = jnp.zeros_like(v)
        obstacle = jnp.where(avoid, nearest(repels, sense.d_ro - world.obstacles[:, 2]), -1)
        return Decision(v=v, w=w, avoid=avoid, obstacle=obstacle, direction=zero, rc=zero, v2=zero), ()


def resolve(params: Params) -> PotentialField:
    return PotentialField()
