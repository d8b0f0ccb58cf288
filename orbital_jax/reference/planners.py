"""Plain-Python references of the classic planners beside the limit cycles (`orbital_jax.planners.apf`
and `.dwa`), one world and one period at a time, in the style of `reference`: Python floats, loops and
the `math` module, written from the method's statement (docs/method.md, "Other planners") rather than
from the compiled code. The potential field's heading rate uses the field's Jacobian written out by
hand (the compiled planner takes a forward-mode derivative); the dynamic window loops over its
candidates and its horizon as PythonRobotics does.

`reference.period(..., planner="apf" | "dwa")` calls `DECISIONS`; the rest of the period (the unicycle,
the metrics) is the reference's.
"""

from __future__ import annotations

import math

from orbital_jax.core.safe import RHO_FLOOR
from orbital_jax.core.types import Params
from orbital_jax.reference.laws import Decision, Scene, State, saturate


def apf_field(p, scene: Scene, params: Params):
    """F = −∇U at p, the product J·u of its Jacobian with a direction u = (ux, uy) (as a function), and
    the (gap to the surface, slot) of every repelling obstacle."""
    ex, ey = scene.target[0] - p[0], scene.target[1] - p[1]
    d = math.hypot(ex, ey)
    conic = params.k * d > params.v_max
    fx, fy = (params.v_max * ex / d, params.v_max * ey / d) if conic else (params.k * ex, params.k * ey)
    terms, repelling = [], []
    for i, cx, cy, ro in scene.obstacles:
        rx, ry = p[0] - cx, p[1] - cy
        d_ro = math.hypot(rx, ry)
        rho = d_ro - ro - params.robot_radius
        if rho >= params.apf_rho0:
            continue
        repelling.append((d_ro - ro, i))
        clamped = rho <= RHO_FLOOR
        rho = max(rho, RHO_FLOOR)
        g = params.apf_eta * (1.0 / rho - 1.0 / params.apf_rho0) / rho ** 2  # |F_i|
        dg = 0.0 if clamped else params.apf_eta * (-3.0 / rho ** 4 + 2.0 / (params.apf_rho0 * rho ** 3))
        if d_ro > 0.0:
            fx, fy = fx + g * rx / d_ro, fy + g * ry / d_ro
            terms.append((rx, ry, d_ro, g, dg))

    def jacobian_times(ux, uy):
        """dF/dp · u: the attraction's (−K u, or v_max (−u/d + e (e·u)/d³) when conic) and each
        repulsion's g'(ρ) (r·u/d) r/d + g (u/d − r (r·u)/d³)."""
        if conic:
            eu = ex * ux + ey * uy
            jx, jy = params.v_max * (-ux / d + ex * eu / d ** 3), params.v_max * (-uy / d + ey * eu / d ** 3)
        else:
            jx, jy = -params.k * ux, -params.k * uy
        for rx, ry, d_ro, g, dg in terms:
            ru = rx * ux + ry * uy
            jx += dg * ru / d_ro * rx / d_ro + g * (ux / d_ro - rx * ru / d_ro ** 3)
            jy += dg * ru / d_ro * ry / d_ro + g * (uy / d_ro - ry * ru / d_ro ** 3)
        return jx, jy

    return (fx, fy), jacobian_times, repelling


def apf_decision(state: State, scene: Scene, params: Params) -> Decision:
    """v = |F|, w = θ̇_d + K_p θ_e toward F's direction (θ̇_d = (F × Ḟ)/|F|², Ḟ along ṗ = min(|F|, v_max) h),
    saturated keeping their ratio; the nearest repelling obstacle is recorded."""
    x, y, theta = state.pose
    (fx, fy), jacobian_times, repelling = apf_field((x, y), scene, params)
    speed = math.hypot(fx, fy)
    hx, hy = math.cos(theta), math.sin(theta)
    u = min(speed, params.v_max)
    jx, jy = jacobian_times(u * hx, u * hy)
    norm2 = fx * fx + fy * fy
    gx, gy = (fx, fy) if norm2 > 0 else (1.0, 0.0)
    theta_e = math.atan2(hx * gy - hy * gx, hx * gx + hy * gy)
    theta_d_dot = (fx * jy - fy * jx) / norm2 if norm2 > 0 else 0.0
    w = theta_d_dot + params.k_p * theta_e if norm2 > 0 else 0.0  # at a stationary point of U: at rest
    v, w = saturate(speed, w, params.v_max, params.w_max)
    k = min(repelling)[1] if repelling else -1
    return Decision(v, w, bool(repelling), k, 0, 0.0, 0.0)


def dwa_cost(v: float, w: float, state: State, scene: Scene, params: Params) -> float:
    """A candidate's cost: rolled forward round(dwa_horizon/dwa_step) Euler steps from the pose, the
    heading-to-target, speed and clearance terms (infinite when a pose comes within R_R of a surface)."""
    x, y, theta = state.pose
    h = params.dwa_step

    def nearest_surface(x, y):
        return min((math.hypot(x - cx, y - cy) - ro for _, cx, cy, ro in scene.obstacles), default=math.inf)

    gap = nearest_surface(x, y)
    for _ in range(round(params.dwa_horizon / h)):
        x, y, theta = x + v * h * math.cos(theta), y + v * h * math.sin(theta), theta + w * h
        gap = min(gap, nearest_surface(x, y))
    c, s = math.cos(theta), math.sin(theta)
    ex, ey = scene.target[0] - x, scene.target[1] - y
    heading_error = abs(math.atan2(c * ey - s * ex, c * ex + s * ey))
    clearance = math.inf if gap <= params.robot_radius else params.dwa_clearance_gain / gap
    return params.dwa_heading_gain * heading_error + params.dwa_speed_gain * (params.v_max - v) + clearance


def dwa_decision(state: State, scene: Scene, params: Params) -> Decision:
    """PythonRobotics' `calc_control_and_trajectory`: every (v, w) of the window on the resolutions' grid,
    the last cheapest kept (`min_cost >= cost`), then the stuck escape."""
    v_now, w_now = state.v_prev, state.w_command
    v_lo = max(params.dwa_v_min, v_now - params.dwa_accel * params.dt)
    v_hi = min(params.v_max, v_now + params.dwa_accel * params.dt)
    w_lo = max(-params.w_max, w_now - params.dwa_yaw_accel * params.dt)
    w_hi = min(params.w_max, w_now + params.dwa_yaw_accel * params.dt)
    best, min_cost = (0.0, 0.0), math.inf
    for i in range(max(math.ceil((v_hi - v_lo) / params.dwa_v_resolution), 0)):
        v = v_lo + i * params.dwa_v_resolution
        for j in range(max(math.ceil((w_hi - w_lo) / params.dwa_w_resolution), 0)):
            w = w_lo + j * params.dwa_w_resolution
            cost = dwa_cost(v, w, state, scene, params)
            if min_cost >= cost:
                min_cost, best = cost, (v, w)
                if abs(v) < params.dwa_stuck_speed and abs(v_now) < params.dwa_stuck_speed:
                    best = (v, -min(params.dwa_yaw_accel, params.w_max))
    x, y, _ = state.pose
    near = [(math.hypot(x - cx, y - cy) - ro, i) for i, cx, cy, ro in scene.obstacles
            if math.hypot(x - cx, y - cy) <= params.robot_radius + ro + params.margin]
    return Decision(best[0], best[1], bool(near), min(near)[1] if near else -1, 0, 0.0, 0.0)


DECISIONS = {"apf": apf_decision, "dwa": dwa_decision}
