"""Plain-Python reference of L. Adouane's orbital obstacle avoidance (2009): the laws, one world at a time.

Python floats, `if`/`else` and the `math` module only, written to be checked line by line against
docs/method.md, which it mirrors exactly (the "step n" comments are that page's steps), and against the
paper: perceptions (fig. 1), hierarchical action selection (Algorithm 1), attraction to the target
(eqs. 2-4), limit cycles (eqs. 5-6) and the heading law (eqs. 7-11), the obstacle frame (eq. 12), the
orbital algorithm (Algorithm 2) and the conflicting-situation rules (Rules 1-3), and the orbital-plus
mechanisms. `reference.engine` runs them period by period; `reference.planners` holds the other
planners' decisions. Padding obstacle slots (valid False) are dropped when the world is read, so they
never constrain, never collide and never count in the clearance.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from orbital_jax.core.types import (
    FLAG_NAMES,
    PARAM_NAMES,
    Params,
    World,
)


class Scene(NamedTuple):
    """A World read into Python floats; `obstacles` holds (slot index, c_x, c_y, R_O) of valid slots only.
    Moving obstacles (docs/robustness.md) have their (v_x, v_y) in `velocity` (by slot index) and the
    rectangle their centres reflect at in `bounds`; `key` is the world's noise key, `slots` its slot
    count (the shape of its noise draws)."""

    start: tuple[float, float]
    heading: float
    target: tuple[float, float]
    target_radius: float
    obstacles: tuple[tuple[int, float, float, float], ...]
    velocity: dict | None = None
    bounds: tuple[float, float, float, float] | None = None
    key: tuple[int, int] | None = None
    slots: int = 1


class Perception(NamedTuple):
    """The perceptions of one obstacle (fig. 1)."""

    d_ro: float
    d_to: float
    d_pro: float
    d_seg: float
    r_infl: float


class Decision(NamedTuple):
    """A planner's command for one period and what it records (`orbital_jax.planners.Decision`)."""

    v: float
    w: float
    avoid: bool
    obstacle: int
    direction: int
    rc: float
    v2: float


class Record(NamedTuple):
    """What one period decided (a Trajectory row, less the pose and `alive`)."""

    avoid: bool
    obstacle: int
    direction: int
    rc: float
    v1: float
    v2: float
    v: float
    w: float


@dataclasses.dataclass(frozen=True)
class State:
    """method.md "State carried between periods", with the metrics of step 12."""

    pose: tuple[float, float, float]  # x, y, θ (θ not wrapped)
    t: int = 0
    avoiding: bool = False
    obstacle: int = -1
    direction: int = 0
    rc: float = 0.0
    v_prev: float = 0.0  # the previous period's commanded v (the dynamic window's centre)
    w_command: float = 0.0  # the previous period's commanded w (the dynamic window's centre)
    w_prev: float = 0.0  # the previous period's applied w (the commanded one plus the actuator noise)
    reached: bool = False
    reach_step: int = -1
    collided: bool = False
    collision_step: int = -1
    collision_at_fault: bool = False  # the first contact came from the robot's own step
    penetration: float = 0.0
    min_clearance: float = math.inf
    path_length: float = 0.0
    switches: int = 0
    avoid_steps: int = 0
    abs_w: float = 0.0
    abs_dw: float = 0.0
    memory: Any = None  # a planner's own memory beyond the carried decisions (the robust planner's estimates)


def read_world(world: World) -> Scene:
    """Read a World's leaves (numpy, Python or 0-d jax values) into Python floats, dropping padding."""
    rows = np.asarray(world.obstacles, dtype=np.float64).reshape(-1, 3)
    valid = np.asarray(world.valid, dtype=bool).reshape(-1)
    start = np.asarray(world.start, dtype=np.float64)
    target = np.asarray(world.target, dtype=np.float64)
    obstacles = tuple((i, float(r[0]), float(r[1]), float(r[2])) for i, r in enumerate(rows) if valid[i])
    velocity = bounds = key = None
    if world.motion is not None:
        speeds = np.asarray(world.motion.velocity, dtype=np.float64).reshape(-1, 2)
        velocity = {i: (float(speeds[i, 0]), float(speeds[i, 1])) for i, *_ in obstacles}
        bounds = tuple(float(b) for b in np.asarray(world.motion.bounds, dtype=np.float64))
    if world.key is not None:
        key = tuple(int(k) for k in np.asarray(world.key))
    return Scene((float(start[0]), float(start[1])), float(world.heading),
                 (float(target[0]), float(target[1])), float(world.target_radius), obstacles, velocity, bounds,
                 key, len(valid))


def read_params(params: Params) -> Params:
    """Params with every leaf a Python float, the switches (FLAG_NAMES) Python bools."""
    return Params(**{n: (bool if n in FLAG_NAMES else float)(getattr(params, n)) for n in PARAM_NAMES})


def wrap(a: float) -> float:
    """Angle wrapped to (−π, π]: atan2(sin a, cos a)."""
    return math.atan2(math.sin(a), math.cos(a))


def perceive(p, world_obstacle, target, params: Params, margin: float | None = None) -> Perception:
    """Step 1 (fig. 1): D_RO, D_TO, D_PRO, distance to the segment [p, T], R_I = R_R + R_O + margin
    (`margin` defaults to params.margin; tangent orbits give each obstacle its own)."""
    (px, py), (cx, cy, ro), (tx, ty) = p, world_obstacle, target
    d_ro = math.hypot(px - cx, py - cy)
    d_to = math.hypot(tx - cx, ty - cy)
    ux, uy = tx - px, ty - py
    length = math.hypot(ux, uy)
    if length == 0.0:  # robot on the target: no line (l)
        d_pro, lam = d_ro, 0.0
    else:
        d_pro = abs(ux * (cy - py) - uy * (cx - px)) / length
        lam = min(max(((cx - px) * ux + (cy - py) * uy) / (ux * ux + uy * uy), 0.0), 1.0)
    d_seg = math.hypot(px + lam * ux - cx, py + lam * uy - cy)
    r_infl = params.robot_radius + ro + (params.margin if margin is None else margin)
    return Perception(d_ro, d_to, d_pro, d_seg, r_infl)


def constrained(perception: Perception, params: Params) -> bool:
    """Step 2, Algorithm 1: constrained when d_seg ≤ R_I (orbital) or D_RO ≤ R_I (reactive)."""
    distance = perception.d_seg if params.orbital else perception.d_ro
    return distance <= perception.r_infl


def rule1(candidates: dict[int, Perception], params: Params, xi: dict[int, float] | None = None) -> int:
    """Step 3, Rule 1: smallest D_RO (minus R_I with rule1_edge, plus ξ_i with tangent orbits: the
    distance to the orbit); exact ties: smallest D_PRO, then smallest D_TO, then lowest index."""

    def nearness(i: int) -> float:
        c = candidates[i]
        if not params.rule1_edge:
            return c.d_ro
        return c.d_ro - (c.r_infl - xi[i]) if params.tangent_orbits else c.d_ro - c.r_infl

    return min(candidates, key=lambda i: (nearness(i), candidates[i].d_pro, candidates[i].d_to, i))


def obstacle_frame(p, centre, target) -> tuple[float, float]:
    """Step 4, eq. 12: robot coordinates (x_O, y_O) in the frame at c with X_O toward the target."""
    (px, py), (cx, cy), (tx, ty) = p, centre, target
    alpha = math.atan2(ty - cy, tx - cx)
    x_o = math.cos(alpha) * (px - cx) + math.sin(alpha) * (py - cy)
    y_o = -math.sin(alpha) * (px - cx) + math.cos(alpha) * (py - cy)
    return x_o, y_o


def influences_overlap(a, b, params: Params, margin_a: float | None = None, margin_b: float | None = None) -> bool:
    """Step 5, fig. 7: the circles of influence of obstacles a and b, each (c_x, c_y, R_O), overlap:
    |c_a − c_b| < R_I,a + R_I,b (margins default to params.margin; tangent orbits give each its own)."""
    r_a = params.robot_radius + a[2] + (params.margin if margin_a is None else margin_a)
    r_b = params.robot_radius + b[2] + (params.margin if margin_b is None else margin_b)
    return math.hypot(a[0] - b[0], a[1] - b[1]) < r_a + r_b


def limit_radius(k: int, x_o: float, perception: Perception, state: State, params: Params,
                 xi: float | None = None) -> float:
    """Step 6, Algorithm 2 lines 1-7 and Rule 3: R_c = R_I − ξ (attractive), growing R_c (repulsive);
    `xi` defaults to params.xi (tangent orbits scale it per obstacle)."""
    rc_attract = perception.r_infl - ((params.xi if xi is None else xi) if params.rule3 else 0.0)
    if x_o <= 0.0:
        return rc_attract
    if state.avoiding and state.obstacle == k:
        return state.rc + params.rc_growth * params.dt
    return rc_attract  # a fresh cycle in the repulsive phase restarts at R_I − ξ (README)


def limit_cycle(xs: float, ys: float, rc: float, direction: int) -> tuple[float, float]:
    """Eqs. 5-6: (ẋ_s, ẏ_s) of the limit cycle of radius R_c, +1 clockwise (eq. 5), −1 counter-clockwise (eq. 6)."""
    s = rc * rc - xs * xs - ys * ys
    return direction * ys + xs * s, -direction * xs + ys * s


def heading_rate(xs: float, ys: float, rc: float, direction: int, theta: float, speed: float) -> float:
    """θ̇_d of eq. 9: derivative of θ_d (eq. 7) along (ẋ_s, ẏ_s) = speed (cos θ, sin θ), R_c fixed (step 7)."""
    fx, fy = limit_cycle(xs, ys, rc, direction)
    norm2 = fx * fx + fy * fy
    if norm2 == 0.0:  # robot on the obstacle centre
        return 0.0
    s = rc * rc - xs * xs - ys * ys
    dxs, dys = speed * math.cos(theta), speed * math.sin(theta)
    dfx = (s - 2.0 * xs * xs) * dxs + (direction - 2.0 * xs * ys) * dys
    dfy = (-direction - 2.0 * xs * ys) * dxs + (s - 2.0 * ys * ys) * dys
    return (fx * dfy - fy * dfx) / norm2


def avoidance_law(p, theta: float, centre, rc: float, direction: int, params: Params, k_p: float | None = None):
    """Step 7, eqs. 7-11: v = speed, w = θ̇_d + K_p θ_e (`k_p` defaults to params.k_p); returns (v, w, θ_e)."""
    xs, ys = p[0] - centre[0], p[1] - centre[1]
    fx, fy = limit_cycle(xs, ys, rc, direction)
    if fx * fx + fy * fy == 0.0:
        theta_d, theta_d_dot = 0.0, 0.0
    else:
        theta_d = math.atan2(fy, fx)
        theta_d_dot = heading_rate(xs, ys, rc, direction, theta, params.speed)
    theta_e = wrap(theta_d - theta)
    return params.speed, theta_d_dot + (params.k_p if k_p is None else k_p) * theta_e, theta_e


def attraction_law(p, theta: float, target, params: Params):
    """Step 8, eqs. 2-4: [v, w] = −K M⁻¹ e at P_t = p + l1 (cos θ, sin θ); returns (v, w, V1 = ½|e|²)."""
    ex = p[0] + params.l1 * math.cos(theta) - target[0]
    ey = p[1] + params.l1 * math.sin(theta) - target[1]
    v = -params.k * (math.cos(theta) * ex + math.sin(theta) * ey)
    w = -params.k * (-math.sin(theta) * ex + math.cos(theta) * ey) / params.l1
    return v, w, 0.5 * (ex * ex + ey * ey)


def saturate(v: float, w: float, v_max: float, w_max: float, keep_ratio: bool = True) -> tuple[float, float]:
    """Step 9 (docs/method.md): scale (v, w) by min(1, v_max/|v|, w_max/|w|), a zero speed imposing no
    limit; without `keep_ratio` (constant-speed avoidance) clip v to ±v_max and w to ±w_max."""
    if not keep_ratio:
        return min(max(v, -v_max), v_max), min(max(w, -w_max), w_max)
    scale = 1.0
    if v != 0.0:
        scale = min(scale, v_max / abs(v))
    if w != 0.0:
        scale = min(scale, w_max / abs(w))
    return scale * v, scale * w


# ---------------------------------------------------------------------------------------------------------
# Beyond the paper: the orbital-plus mechanisms (docs/method.md, "Beyond the paper"; orbital_jax/method/plus_mechanisms.py)


class Geometry(NamedTuple):
    """Groups (lowest slot index of each obstacle's group) and tangent-orbit margins, by slot index."""

    group: dict[int, int]
    margin: dict[int, float]


def geometry(scene: Scene, params: Params) -> Geometry:
    """Obstacles closer than 2 R_R + pass_clearance surface to surface are joined (the robot cannot pass
    between them); a group is a connected component of joined pairs. The margin of obstacle i is
    min(margin, (gap_ij − 2 R_R) / 2) over the neighbours j it is not joined to."""
    obstacles = {i: (cx, cy, ro) for i, cx, cy, ro in scene.obstacles}
    gap = {(i, j): math.hypot(a[0] - b[0], a[1] - b[1]) - a[2] - b[2]
           for i, a in obstacles.items() for j, b in obstacles.items() if i != j}
    joined = {pair for pair, g in gap.items() if g < 2.0 * params.robot_radius + params.pass_clearance}
    group = {}
    for i in sorted(obstacles):  # a search from each unlabelled obstacle, in slot order: its label is the lowest
        if i in group:
            continue
        todo = [i]
        while todo:
            a = todo.pop()
            if a not in group:
                group[a] = i
                todo += [b for b in obstacles if (a, b) in joined]
    margin = {i: min([params.margin] + [0.5 * (g - 2.0 * params.robot_radius)
                                        for (a, b), g in gap.items() if a == i and (a, b) not in joined])
              for i in obstacles}
    return Geometry(group, margin)


def orbit_margins(geom: Geometry, params: Params) -> tuple[dict[int, float], dict[int, float]]:
    """Each obstacle's margin and ξ: the paper's, or with tangent orbits its `geometry` margin m_i and
    ξ m_i / margin."""
    if not params.tangent_orbits:
        return {i: params.margin for i in geom.margin}, {i: params.xi for i in geom.margin}
    return dict(geom.margin), {i: params.xi * m / params.margin if params.margin != 0 else 0.0
                               for i, m in geom.margin.items()}


def lookahead_direction(p, scene: Scene, geom: Geometry, k: int, params: Params, tie: int) -> int:
    """The side of k's group with the shorter way p → q → T, q the tangent point from p on a member's disc
    R_O + R_R, the longest such way on each side standing for that side: +1 (clockwise) passes the group
    on the robot's left. `tie` when both are equal; inside a disc both ways are the straight one."""
    tx, ty = scene.target
    costs = {1: -math.inf, -1: -math.inf}
    for i, cx, cy, ro in scene.obstacles:
        if geom.group[i] != geom.group[k]:
            continue
        radius, d = ro + params.robot_radius, math.hypot(cx - p[0], cy - p[1])
        for sign in (1, -1):
            if d > radius:
                reach, beta = math.sqrt(d * d - radius * radius), sign * math.asin(radius / d)
                bearing = math.atan2(cy - p[1], cx - p[0]) + beta
                q = (p[0] + reach * math.cos(bearing), p[1] + reach * math.sin(bearing))
                cost = reach + math.hypot(tx - q[0], ty - q[1])
            else:
                cost = math.hypot(tx - p[0], ty - p[1])
            costs[sign] = max(costs[sign], cost)
    if costs[1] == costs[-1]:
        return tie
    return 1 if costs[1] < costs[-1] else -1


def tangent_approach(p, theta: float, centre, rc: float, direction: int, params: Params, k_p: float):
    """Outside the orbit (|p − c| > R_c): θ_d = φ + direction · asin(R_c/d), φ the bearing of the centre,
    d its distance (the line tangent to the orbit); θ̇_d = φ̇ + direction · β̇ along ṗ = speed (cos θ,
    sin θ). Returns (v, w, θ_e) like `avoidance_law`."""
    rx, ry = centre[0] - p[0], centre[1] - p[1]
    d = math.hypot(rx, ry)
    theta_d = math.atan2(ry, rx) + direction * math.asin(rc / d)
    vx, vy = params.speed * math.cos(theta), params.speed * math.sin(theta)
    bearing_rate = -(rx * vy - ry * vx) / (d * d)  # φ̇, the centre seen from a moving robot
    beta_rate = rc * (rx * vx + ry * vy) / (d * d * math.sqrt(d * d - rc * rc))  # β̇ = −ḋ R_c / (d √(d² − R_c²))
    theta_e = wrap(theta_d - theta)
    return params.speed, bearing_rate + direction * beta_rate + k_p * theta_e, theta_e


def not_passed(p, obstacle, target) -> bool:
    """x_O ≤ 0 in the obstacle's eq. 12 frame: (p − c) · (T − c) ≤ 0."""
    cx, cy = obstacle[0], obstacle[1]
    return (p[0] - cx) * (target[0] - cx) + (p[1] - cy) * (target[1] - cy) <= 0.0


def safe_speed(v: float, w: float, p, theta: float, direction: int, scene: Scene, params: Params,
               inside_blocks: bool = False):
    """Step 9b: |v| ≤ (first entry of the motion's ray into a disc R_O + R_R, less pass_clearance/4) / dt;
    where that cuts the speed, w turns the heading (dead-beat, within w_max) to the blocking disc's
    tangent that keeps it on the right (direction +1, or not avoiding with the disc on the right) or on
    the left. With `inside_blocks` (the robust planner), a disc the robot is inside blocks any step
    toward its centre, and the turn aims halfway between that tangent and straight out. Returns (v, w)."""
    sign = -1.0 if v < 0 else 1.0
    hx, hy = math.cos(theta), math.sin(theta)
    first, blocking, inside = math.inf, None, False
    for _, cx, cy, ro in scene.obstacles:
        rx, ry = cx - p[0], cy - p[1]
        b = sign * (rx * hx + ry * hy)
        c = rx * rx + ry * ry - (ro + params.robot_radius) ** 2
        if inside_blocks and b > 0 and c <= 0 and 0.0 < first:
            first, blocking, inside = 0.0, (rx, ry), True
        elif b > 0 and c > 0 and b * b - c > 0 and b - math.sqrt(b * b - c) < first:
            first, blocking, inside = b - math.sqrt(b * b - c), (rx, ry), False
    v_safe = max(first - 0.25 * params.pass_clearance, 0.0) / params.dt
    if abs(v) <= v_safe:
        return v, w
    ux, uy = blocking
    side = direction if direction != 0 else (1 if hx * uy - hy * ux < 0 else -1)
    tx, ty = -side * uy, side * ux
    if inside and (ux != 0.0 or uy != 0.0):
        tx, ty = tx - ux, ty - uy
    turn = math.atan2(hx * ty - hy * tx, hx * tx + hy * ty) / params.dt
    return sign * v_safe, min(max(turn, -params.w_max), params.w_max)


def clearance(p, scene: Scene, params: Params) -> float:
    """Step 12 (docs/method.md): min over valid obstacles of |p − c_i| − R_R − R_O,i (+inf with none)."""
    return min((math.hypot(p[0] - cx, p[1] - cy) - params.robot_radius - ro
                for _, cx, cy, ro in scene.obstacles), default=math.inf)


def own_contact(p, p_prev, scene: Scene, params: Params) -> bool:
    """Whether p touches an obstacle of `scene` (where it stands now) that p_prev would not touch: the
    robot's own step brought it into contact (docs/reference.md, `collision_at_fault`)."""
    return any(math.hypot(p[0] - cx, p[1] - cy) - params.robot_radius - ro < 0.0
               and math.hypot(p_prev[0] - cx, p_prev[1] - cy) - params.robot_radius - ro >= 0.0
               for _, cx, cy, ro in scene.obstacles)


def _fold(x: float, lo: float, hi: float) -> float:
    """x reflected into [lo, hi] (a triangle wave of period 2 (hi − lo)); x itself for infinite bounds."""
    span = hi - lo
    if not math.isfinite(span):
        return x
    u = (x - lo) % (2.0 * span)
    return lo + span - abs(u - span)


def obstacles_at(scene: Scene, t: int, params: Params) -> Scene:
    """docs/robustness.md, moving obstacles: the scene after t periods, each moving centre at
    c + v t dt, reflected at the bounds along each axis."""
    if scene.velocity is None:
        return scene
    x_lo, y_lo, x_hi, y_hi = scene.bounds
    time = t * params.dt
    moved = []
    for i, cx, cy, ro in scene.obstacles:
        vx, vy = scene.velocity[i]
        if vx != 0.0 or vy != 0.0:
            cx, cy = _fold(cx + vx * time, x_lo, x_hi), _fold(cy + vy * time, y_lo, y_hi)
        moved.append((i, cx, cy, ro))
    return scene._replace(obstacles=tuple(moved))


def perceived(state: State, truth: Scene, params: Params, drawn) -> tuple[State, Scene]:
    """docs/robustness.md, noise: the state with the robot's pose estimate and the scene as perceived
    this period, from the period's standard normal draws `drawn` (`noise.Draws`, numpy; None: no noise).
    Obstacles whose true surface is farther than the sensing range from the true position are left out."""
    x, y, theta = state.pose
    seen = []
    for i, cx, cy, ro in truth.obstacles:
        if math.hypot(cx - x, cy - y) - ro > params.sensing_range:
            continue
        if drawn is not None:
            cx = cx + params.obstacle_noise * float(drawn.centre[i, 0])
            cy = cy + params.obstacle_noise * float(drawn.centre[i, 1])
            ro = max(ro + params.radius_noise * float(drawn.radius[i]), 0.0)
        seen.append((i, cx, cy, ro))
    if drawn is not None:
        x, y = x + params.pose_noise * float(drawn.pose[0]), y + params.pose_noise * float(drawn.pose[1])
        theta = theta + params.heading_noise * float(drawn.pose[2])
    return dataclasses.replace(state, pose=(x, y, theta)), truth._replace(obstacles=tuple(seen))


def initial_state(scene: Scene, params: Params) -> State:
    """method.md "Initial state": the start pose, metrics measured there."""
    c = clearance(scene.start, obstacles_at(scene, 0, params), params)
    reached = math.dist(scene.start, scene.target) <= scene.target_radius
    return State(pose=(scene.start[0], scene.start[1], scene.heading), min_clearance=c,
                 collided=c < 0.0, collision_step=0 if c < 0.0 else -1, penetration=max(0.0, -c),
                 reached=reached, reach_step=0 if reached else -1)


def finished(state: State, params: Params) -> bool:
    """Reached, or t ≥ n_max = floor(t_max/dt + 0.5), or (stop_on_collision and collided)."""
    n_max = math.floor(params.t_max / params.dt + 0.5)
    return state.reached or state.t >= n_max or (params.stop_on_collision and state.collided)


def orbital_decision(state: State, scene: Scene, params: Params, geom: Geometry) -> Decision:
    """Steps 1–9 of method.md: the orbital planner's command (with the orbital-plus mechanisms its switches
    turn on)."""
    x, y, theta = state.pose
    p, target = (x, y), scene.target
    v_at, w_at, _ = attraction_law(p, theta, target, params)  # step 8
    # Steps 1-2: perceptions and Algorithm 1 (tangent orbits: each obstacle's own margin and ξ share).
    obstacles = {i: (cx, cy, ro) for i, cx, cy, ro in scene.obstacles}
    margin, xi = orbit_margins(geom, params)
    perceptions = {i: perceive(p, obstacle, target, params, margin[i]) for i, obstacle in obstacles.items()}
    candidates = {i: c for i, c in perceptions.items() if constrained(c, params)}
    avoid = bool(candidates)
    if avoid:
        k = rule1(candidates, params, xi)  # step 3
        x_o, y_o = obstacle_frame(p, obstacles[k][:2], target)  # step 4
        # Step 5: the previous cycle carries over to k if k is the same obstacle or their circles overlap
        # (rule2_overlap), or if they are of one group (group_rule2).
        previous = obstacles.get(state.obstacle)  # None when no obstacle was avoided (−1)
        if params.group_rule2:
            carried = state.obstacle in obstacles and geom.group[state.obstacle] == geom.group[k]
        else:
            carried = (state.obstacle == k or not params.rule2_overlap
                       or (previous is not None
                           and influences_overlap(obstacles[k], previous, params, margin[k], margin[state.obstacle])))
        side = 1 if y_o >= 0.0 else -1
        fresh = lookahead_direction(p, scene, geom, k, params, side) if params.lookahead else side
        direction = state.direction if params.rule2 and state.avoiding and carried else fresh
        if params.group_phase and any(
                geom.group[i] == geom.group[k] and i != k and c.d_seg <= c.r_infl
                and not_passed(p, obstacles[i], target) for i, c in perceptions.items()):
            x_o = min(x_o, 0.0)  # another member of the group still bars the way: stay on the orbit
        rc = limit_radius(k, x_o, perceptions[k], state, params, xi[k])  # step 6
        k_p = min(params.k_p, 1.0 / params.dt) if params.safe_tracking else params.k_p
        if params.tangent_approach and perceptions[k].d_ro > rc:
            v, w, theta_e = tangent_approach(p, theta, obstacles[k][:2], rc, direction, params, k_p)
        else:
            v, w, theta_e = avoidance_law(p, theta, obstacles[k][:2], rc, direction, params, k_p)  # step 7
        v2 = 0.5 * theta_e * theta_e
    else:
        k, direction, rc, v, w, v2 = -1, 0, 0.0, v_at, w_at, 0.0
    # Step 9: no v bound on a free attraction; v and w clipped separately by a constant-speed avoidance
    # or with safe tracking, whose speed bound (step 9b) keeps the obstacles out.
    v_max = params.v_max if avoid or params.attraction_saturated else math.inf
    separately = avoid and (params.avoidance_constant_speed or params.safe_tracking)
    v, w = saturate(v, w, v_max, params.w_max, keep_ratio=not separately)
    if params.safe_tracking:
        v, w = safe_speed(v, w, p, theta, direction, scene, params)
    return Decision(v, w, avoid, k, direction, rc, v2)
