"""Plain-Python reference of the robust planner (`orbital_jax.planners.robust`, `orbital_jax.method.estimation`;
docs/method.md, "Estimation, margins and prediction"), one world and one period at a time: the obstacle
tracks as a dict of Python floats per slot, the pose filter's 3 × 3 matrices as nested lists, then
`laws.orbital_decision` on the planning scene and `laws.safe_speed` on the safety scene. Written from
the method's statement; `reference.period(..., planner="robust")` calls `robust_decision`."""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import NamedTuple

from orbital_jax.core.safe import MANOEUVRE_GATE, READING_FLOOR
from orbital_jax.core.types import Params
from orbital_jax.reference.laws import Decision, Scene, State, geometry, orbital_decision, safe_speed


class Track(NamedTuple):
    """One slot's estimate: centre, velocity, the per-axis covariance, radius and its variance, whether
    the slot is remembered."""

    x: float
    y: float
    ux: float
    uy: float
    p_pp: float
    p_pv: float
    p_vv: float
    r: float
    p_r: float
    seen: bool = True


class Memory(NamedTuple):
    tracks: dict  # slot -> Track
    pose: tuple  # (x, y, θ)
    cov: list  # 3 × 3


def _first(cx, cy, ro, params: Params) -> Track:
    return Track(cx, cy, 0.0, 0.0, params.assumed_obstacle_noise ** 2, 0.0, params.assumed_obstacle_speed ** 2,
                 ro, params.assumed_radius_noise ** 2)


def track(previous: Track | None, measured, params: Params) -> Track | None:
    """One period of a slot's filter: predicted, then updated with `measured` (cx, cy, ro) or None."""
    if previous is None or not previous.seen:
        return None if measured is None else _first(*measured, params)
    dt, a2 = params.dt, params.assumed_obstacle_accel ** 2
    t = previous
    x, y = t.x + t.ux * dt, t.y + t.uy * dt
    p_pp = t.p_pp + dt * (2.0 * t.p_pv + dt * t.p_vv) + a2 * dt ** 4 / 4.0
    p_pv = t.p_pv + dt * t.p_vv + a2 * dt ** 3 / 2.0
    p_vv = t.p_vv + a2 * dt * dt
    if measured is None:
        return t._replace(x=x, y=y, p_pp=p_pp, p_pv=p_pv, p_vv=p_vv)
    cx, cy, ro = measured
    s = p_pp + params.assumed_obstacle_noise ** 2
    if max((cx - x) ** 2, (cy - y) ** 2) > MANOEUVRE_GATE * MANOEUVRE_GATE * s:  # a manoeuvre: the velocity learnt afresh
        p_pv, p_vv = 0.0, params.assumed_obstacle_speed ** 2
    k_p = p_pp / s if s != 0 else 1.0
    k_v = p_pv / s if s != 0 else 0.0
    r_total = t.p_r + params.assumed_radius_noise ** 2
    k_r = t.p_r / r_total if r_total != 0 else 1.0
    return Track(x + k_p * (cx - x), y + k_p * (cy - y), t.ux + k_v * (cx - x), t.uy + k_v * (cy - y),
                 (1.0 - k_p) * p_pp, (1.0 - k_p) * p_pv, max(p_vv - k_v * p_pv, 0.0), t.r + k_r * (ro - t.r), (1.0 - k_r) * t.p_r)


def _mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))] for i in range(len(a))]


def _transpose(a):
    return [list(row) for row in zip(*a)]


def _inverse(m):
    """3 × 3 inverse by Gauss–Jordan elimination with partial pivoting."""
    a = [list(row) + [float(i == j) for j in range(3)] for i, row in enumerate(m)]
    for c in range(3):
        pivot = max(range(c, 3), key=lambda r: abs(a[r][c]))
        a[c], a[pivot] = a[pivot], a[c]
        a[c] = [v / a[c][c] for v in a[c]]
        for r in range(3):
            if r != c:
                a[r] = [v - a[r][c] * u for v, u in zip(a[r], a[c])]
    return [row[3:] for row in a]


def _reading_cov(params: Params):
    s2, h2 = max(params.assumed_pose_noise, READING_FLOOR) ** 2, max(params.assumed_heading_noise, READING_FLOOR) ** 2
    return [[s2, 0.0, 0.0], [0.0, s2, 0.0], [0.0, 0.0, h2]]


def pose(memory: Memory | None, command, reading, params: Params):
    """The pose EKF: predicted with last period's command (v, w), updated with the reading (x, y, θ);
    the reading itself at the first period (memory None)."""
    r = _reading_cov(params)
    if memory is None:
        return tuple(reading), r
    dt, (v, w) = params.dt, command
    x, y, th = memory.pose
    c, s = math.cos(th), math.sin(th)
    mean = [x + v * dt * c, y + v * dt * s, th + w * dt]
    f = [[1.0, 0.0, -v * dt * s], [0.0, 1.0, v * dt * c], [0.0, 0.0, 1.0]]
    g = [[dt * c, 0.0], [dt * s, 0.0], [0.0, dt]]
    q = [[params.assumed_v_noise ** 2, 0.0], [0.0, params.assumed_w_noise ** 2]]
    fp = _mul(_mul(f, memory.cov), _transpose(f))
    gq = _mul(_mul(g, q), _transpose(g))
    cov = [[fp[i][j] + gq[i][j] for j in range(3)] for i in range(3)]
    gain = _mul(cov, _inverse([[cov[i][j] + r[i][j] for j in range(3)] for i in range(3)]))
    innovation = [reading[i] - mean[i] for i in range(3)]
    mean = [mean[i] + sum(gain[i][j] * innovation[j] for j in range(3)) for i in range(3)]
    kc = _mul(gain, cov)
    return tuple(mean), [[cov[i][j] - kc[i][j] for j in range(3)] for i in range(3)]


def robust_decision(state: State, seen: Scene, params: Params) -> tuple[Decision, Memory]:
    """The robust planner's command for one period: `state` holds the perceived pose and the memory of the
    period before, `seen` the perceived obstacles (those in range, noisy)."""
    memory = state.memory
    z = NormalDist().inv_cdf(params.confidence)
    measured = {i: (cx, cy, ro) for i, cx, cy, ro in seen.obstacles}
    if params.estimation:
        old = {} if memory is None else memory.tracks
        tracks = {i: track(old.get(i), measured.get(i), params) for i in set(old) | set(measured)}
        first = memory is None
        p_hat, cov = pose(None if first else memory, (state.v_prev, state.w_command), state.pose, params)
    else:
        tracks = {i: _first(cx, cy, ro, params)._replace(p_vv=0.0) for i, (cx, cy, ro) in measured.items()}
        p_hat, cov = tuple(state.pose), _reading_cov(params)
    # forgotten: out of sight with z σ beyond the margin
    tracks = {i: t._replace(seen=t.seen and (i in measured or z * math.sqrt(t.p_pp) <= params.margin))
              for i, t in tracks.items() if t is not None}
    half = 0.5 * (cov[0][0] - cov[1][1])
    lam = 0.5 * (cov[0][0] + cov[1][1]) + math.sqrt(half * half + cov[0][1] ** 2)
    x, y, theta = p_hat
    hx, hy = math.cos(theta), math.sin(theta)
    planned, safety = [], []
    for i in sorted(tracks):
        t = tracks[i]
        if not t.seen:
            continue
        tau = 0.0
        if params.prediction and t.ux ** 2 + t.uy ** 2 > -2.0 * math.log1p(-params.confidence) * t.p_vv:
            rx, ry, ux, uy = t.x - x, t.y - y, t.ux - params.v_max * hx, t.uy - params.v_max * hy
            u2 = ux * ux + uy * uy
            velocity_spread = z * math.sqrt(t.p_vv)
            known = params.margin / velocity_spread if velocity_spread != 0 else params.prediction_horizon
            tau = min(max(-(rx * ux + ry * uy) / u2 if u2 != 0 else 0.0, 0.0), params.prediction_horizon, known)
        variance = t.p_pp + tau * (2.0 * t.p_pv + tau * t.p_vv) + lam + t.p_r
        grown = z * math.sqrt(variance) if params.uncertainty_margins else 0.0
        planned.append((i, t.x + t.ux * tau, t.y + t.uy * tau, t.r + grown))
        spread = math.sqrt(t.p_pp + lam + t.p_r) + params.dt * (params.assumed_v_noise
                                                                + params.assumed_heading_noise * params.v_max)
        speed = math.hypot(t.ux, t.uy)
        safe = NormalDist().inv_cdf(params.safety_confidence) * spread if params.uncertainty_margins else 0.0
        safety.append((i, t.x + 0.5 * params.dt * t.ux, t.y + 0.5 * params.dt * t.uy, t.r + 0.5 * params.dt * speed + safe))
    scene = seen._replace(obstacles=tuple(planned))
    geom = geometry(scene, params)
    if params.target_margins:  # no circle of influence holds the target disc
        tx, ty = seen.target
        geom = geom._replace(margin={i: min(geom.margin[i], max(math.hypot(cx - tx, cy - ty) - params.robot_radius - ro
                                                                 - seen.target_radius, 0.0))
                                     for i, cx, cy, ro in planned})
    decision = orbital_decision(State(pose=p_hat, t=state.t, avoiding=state.avoiding, obstacle=state.obstacle,
                                      direction=state.direction, rc=state.rc), scene, params, geom)
    if params.moving_safety:
        v, w = safe_speed(decision.v, decision.w, (x, y), theta, decision.direction, seen._replace(obstacles=tuple(safety)),
                          params, inside_blocks=True)
        decision = decision._replace(v=v, w=w)
    return decision, Memory(tracks, p_hat, cov)
