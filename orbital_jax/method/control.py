"""The two elementary controllers (§III-B) and the speed limits.

- attraction to the target: position control of the point P_t = (l1, 0), eqs. 2–4;
- obstacle avoidance: orientation control along a limit cycle, eqs. 5–11, with θ̇_d exact (forward-mode
  derivative of the limit-cycle field along the robot's motion, not an ODE);
- saturation of (v, w) that keeps their ratio, or clips each (docs/method.md, step 9).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from orbital_jax.core import trig
from orbital_jax.core.safe import safe_divide, safe_hypot

CLOCKWISE = 1.0
COUNTER_CLOCKWISE = -1.0


def limit_cycle(rel, rc, direction):
    """Limit-cycle vector field (ẋ_s, ẏ_s) at rel = (x_s, y_s); eq. 5 for direction = +1 (clockwise),
    eq. 6 for −1 (counter-clockwise). Every trajectory converges to the circle of radius rc."""
    xs, ys = rel[0], rel[1]
    s = rc * rc - xs * xs - ys * ys
    return jnp.stack([direction * ys + xs * s, -direction * xs + ys * s])


def desired_heading(rel, rc, direction):
    """θ_d = atan2(ẏ_s, ẋ_s) (eq. 7, four-quadrant): the definition the laws' tests check `avoidance_law`
    against (the law itself never forms θ_d). The field vanishes only at rel = 0 (the obstacle
    centre), where θ_d is set to 0; the double `where` keeps its derivative finite there too."""
    fx, fy = limit_cycle(rel, rc, direction)
    nonzero = fx * fx + fy * fy > 0
    return jnp.where(nonzero, jnp.arctan2(jnp.where(nonzero, fy, 0.0), jnp.where(nonzero, fx, 1.0)), 0.0)


def heading_vector(theta):
    """h = (cos θ, sin θ): the robot's heading as a unit vector, formed once per period for both laws."""
    return jnp.stack(trig.cos_sin(theta))


def avoidance_law(rel, heading, rc, direction, params, k_p=None):
    """Eqs. 7–9: v = nominal speed, w = θ̇_d + K_p θ_e. Returns (v, w, θ_e).

    θ_d = atan2(ẏ_s, ẋ_s) (eq. 7) is not formed: θ_e = θ_d − θ wrapped to (−π, π] is the angle from the
    heading h = (cos θ, sin θ) (`heading_vector`) to the field f, atan2(h × f, h · f), and
    θ̇_d = (f × ḟ) / |f|², where ḟ is the derivative of f along ṗ = v h with R_c held fixed (`jax.jvp`,
    exact). One arctangent instead of three, and no sine or cosine beyond θ's. At f = 0 (the obstacle
    centre) θ_d = 0 and θ̇_d = 0, as in `desired_heading`. `k_p` defaults to `params.k_p`."""
    f, f_dot = jax.jvp(lambda r: limit_cycle(r, rc, direction), (rel,), (params.speed * heading,))
    norm2 = f[0] * f[0] + f[1] * f[1]
    fx, fy = jnp.where(norm2 > 0, f[0], 1.0), jnp.where(norm2 > 0, f[1], 0.0)
    theta_e = trig.atan2(heading[0] * fy - heading[1] * fx, heading[0] * fx + heading[1] * fy)
    theta_d_dot = safe_divide(f[0] * f_dot[1] - f[1] * f_dot[0], norm2)
    k_p = params.k_p if k_p is None else k_p
    return params.speed, theta_d_dot + k_p * theta_e, theta_e


def tangent_approach(rel, heading, rc, direction, params, k_p):
    """Outside the orbit (|rel| > R_c), the heading of the line from the robot tangent to the orbit on the
    side `direction` circles (the shortest way round the circle of radius R_c), instead of the limit
    cycle's field, which points nearly at the obstacle from afar (its radial term grows as |rel|³, its
    rotation as |rel|): θ_d = φ + direction · β, φ the bearing of the centre and β = asin(R_c/|rel|),
    continuous with the cycle's heading on the orbit. With u the unit vector toward the centre, ṗ = v h
    and q the tangent point: φ̇ = −(u × ṗ)/|rel| and β̇ = R_c (u · ṗ)/(|rel| |p − q|). Returns (w, θ_e)
    of w = θ̇_d + K_p θ_e (`tangent_approach` in `Params`; meaningful only outside the orbit)."""
    d = safe_hypot(rel[0], rel[1])
    outside = d > rc
    d = jnp.where(outside, d, 1.0)
    reach = jnp.sqrt(jnp.where(outside, d * d - rc * rc, 1.0))  # |p − q|, q the tangent point
    ux, uy = -rel[0] / d, -rel[1] / d  # toward the centre
    c, s = reach / d, direction * jnp.where(outside, rc, 0.0) / d  # cos and sin of direction · β
    tx, ty = c * ux - s * uy, s * ux + c * uy
    theta_e = trig.atan2(heading[0] * ty - heading[1] * tx, heading[0] * tx + heading[1] * ty)
    vx, vy = params.speed * heading[0], params.speed * heading[1]
    bearing_rate = -(ux * vy - uy * vx) / d
    beta_rate = jnp.where(outside, rc, 0.0) * (ux * vx + uy * vy) / (d * reach)
    return bearing_rate + direction * beta_rate + k_p * theta_e, theta_e


def attraction_law(p, heading, target, params):
    """Eqs. 2–3: [v, w]ᵀ = −K M⁻¹ e with e = P_t − T and P_t = p + l1 (cos θ, sin θ). Returns (v, w, V1),
    V1 = ½ |e|² (eq. 4)."""
    c, s = heading[0], heading[1]
    e = p + params.l1 * heading - target
    v = -params.k * (c * e[0] + s * e[1])
    w = -params.k * (-s * e[0] + c * e[1]) / params.l1
    return v, w, 0.5 * (e[0] * e[0] + e[1] * e[1])


def saturate(v, w, v_max, w_max, keep_ratio=True):
    """Step 9: limit |v| <= v_max and |w| <= w_max. With `keep_ratio` (the default) both are scaled by one
    factor, keeping the direction of (v, w): divided by how far the larger of |v|/v_max and |w|/w_max
    exceeds 1. Without it each is clipped to its own bound, divided by its own excess (the constant-speed
    avoidance, `Params.avoidance_constant_speed`). A zero speed imposes no limit, whatever its bound; a
    nonzero speed with a zero bound is stopped; an infinite bound imposes none."""

    # |speed| / bound, 0 for a zero speed and inf for a nonzero speed with a zero bound. The division comes
    # last: XLA keeps a division's result in memory for its readers, where a select after it would make
    # each of them recompute the control law (docs/benchmarks.md).
    def ratio(speed, bound):
        return jnp.abs(speed) / jnp.where(speed == 0, 1.0, bound)

    v_excess, w_excess = jnp.maximum(1.0, ratio(v, v_max)), jnp.maximum(1.0, ratio(w, w_max))
    excess = jnp.maximum(v_excess, w_excess)
    return v / jnp.where(keep_ratio, excess, v_excess), w / jnp.where(keep_ratio, excess, w_excess)
