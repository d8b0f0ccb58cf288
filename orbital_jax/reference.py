"""Plain-Python reference of L. Adouane's orbital obstacle avoidance (2009), one world at a time.

Python floats, `if`/`else` and the `math` module only, written to be checked line by line against
docs/method.md, which it mirrors exactly (the "step n" comments are that page's steps), and against the
paper: perceptions (fig. 1), hierarchical action selection (Algorithm 1), attraction to the target
(eqs. 2-4), limit cycles (eqs. 5-6) and the heading law (eqs. 7-11), the obstacle frame (eq. 12), the
orbital algorithm (Algorithm 2) and the conflicting-situation rules (Rules 1-3).
It is the oracle for the branch-free JAX simulator; numpy is used only to read the inputs and to build
the Trajectory arrays. Padding obstacle slots (valid False) are dropped when the world is read, so they
never constrain, never collide and never count in the clearance.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from orbital_jax.types import FLAG_NAMES, PARAM_NAMES, Outcome, Params, Trajectory, World, num_steps_for


class Scene(NamedTuple):
    """A World read into Python floats; `obstacles` holds (slot index, c_x, c_y, R_O) of valid slots only."""

    start: tuple[float, float]
    heading: float
    target: tuple[float, float]
    target_radius: float
    obstacles: tuple[tuple[int, float, float, float], ...]


class Perception(NamedTuple):
    """The perceptions of one obstacle (fig. 1)."""

    d_ro: float
    d_to: float
    d_pro: float
    d_seg: float
    r_infl: float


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
    w_prev: float = 0.0
    reached: bool = False
    reach_step: int = -1
    collided: bool = False
    collision_step: int = -1
    penetration: float = 0.0
    min_clearance: float = math.inf
    path_length: float = 0.0
    switches: int = 0
    avoid_steps: int = 0
    abs_w: float = 0.0
    abs_dw: float = 0.0


def read_world(world: World) -> Scene:
    """Read a World's leaves (numpy, Python or 0-d jax values) into Python floats, dropping padding."""
    rows = np.asarray(world.obstacles, dtype=np.float64).reshape(-1, 3)
    valid = np.asarray(world.valid, dtype=bool).reshape(-1)
    start = np.asarray(world.start, dtype=np.float64)
    target = np.asarray(world.target, dtype=np.float64)
    obstacles = tuple((i, float(r[0]), float(r[1]), float(r[2])) for i, r in enumerate(rows) if valid[i])
    return Scene((float(start[0]), float(start[1])), float(world.heading),
                 (float(target[0]), float(target[1])), float(world.target_radius), obstacles)


def read_params(params: Params) -> Params:
    """Params with every leaf a Python float, the switches (FLAG_NAMES) Python bools."""
    return Params(**{n: (bool if n in FLAG_NAMES else float)(getattr(params, n)) for n in PARAM_NAMES})


def wrap(a: float) -> float:
    """Angle wrapped to (−π, π]: atan2(sin a, cos a)."""
    return math.atan2(math.sin(a), math.cos(a))


def perceive(p, world_obstacle, target, params: Params) -> Perception:
    """Step 1 (fig. 1): D_RO, D_TO, D_PRO, distance to the segment [p, T], R_I = R_R + R_O + margin."""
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
    r_infl = params.robot_radius + ro + params.margin
    return Perception(d_ro, d_to, d_pro, d_seg, r_infl)


def constrained(perception: Perception, params: Params) -> bool:
    """Step 2, Algorithm 1: constrained when d_seg ≤ R_I (orbital) or D_RO ≤ R_I (reactive)."""
    distance = perception.d_seg if params.orbital else perception.d_ro
    return distance <= perception.r_infl


def rule1(candidates: dict[int, Perception], params: Params) -> int:
    """Step 3, Rule 1: smallest D_RO (minus R_I with rule1_edge); exact ties: smallest D_PRO, then
    smallest D_TO, then lowest index."""

    def nearness(c: Perception) -> float:
        return c.d_ro - c.r_infl if params.rule1_edge else c.d_ro

    return min(candidates, key=lambda i: (nearness(candidates[i]), candidates[i].d_pro, candidates[i].d_to, i))


def obstacle_frame(p, centre, target) -> tuple[float, float]:
    """Step 4, eq. 12: robot coordinates (x_O, y_O) in the frame at c with X_O toward the target."""
    (px, py), (cx, cy), (tx, ty) = p, centre, target
    alpha = math.atan2(ty - cy, tx - cx)
    x_o = math.cos(alpha) * (px - cx) + math.sin(alpha) * (py - cy)
    y_o = -math.sin(alpha) * (px - cx) + math.cos(alpha) * (py - cy)
    return x_o, y_o


def influences_overlap(a, b, params: Params) -> bool:
    """Step 5, fig. 7: the circles of influence of obstacles a and b, each (c_x, c_y, R_O), overlap:
    |c_a − c_b| < R_I,a + R_I,b."""
    r_a = params.robot_radius + a[2] + params.margin
    r_b = params.robot_radius + b[2] + params.margin
    return math.hypot(a[0] - b[0], a[1] - b[1]) < r_a + r_b


def limit_direction(y_o: float, state: State, params: Params, carried: bool = True) -> int:
    """Step 5, Algorithm 2 lines 8-13 and Rule 2: keep the previous direction while avoiding (and, with
    rule2_overlap, `carried`: same obstacle or overlapping circles of influence), else +1 (CW) iff y_O ≥ 0."""
    if params.rule2 and state.avoiding and (carried or not params.rule2_overlap):
        return state.direction
    return 1 if y_o >= 0.0 else -1


def limit_radius(k: int, x_o: float, perception: Perception, state: State, params: Params) -> float:
    """Step 6, Algorithm 2 lines 1-7 and Rule 3: R_c = R_I − ξ (attractive), growing R_c (repulsive)."""
    rc_attract = perception.r_infl - (params.xi if params.rule3 else 0.0)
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


def avoidance_law(p, theta: float, centre, rc: float, direction: int, params: Params):
    """Step 7, eqs. 7-11: v = speed, w = θ̇_d + K_p θ_e; returns (v, w, θ_e)."""
    xs, ys = p[0] - centre[0], p[1] - centre[1]
    fx, fy = limit_cycle(xs, ys, rc, direction)
    if fx * fx + fy * fy == 0.0:
        theta_d, theta_d_dot = 0.0, 0.0
    else:
        theta_d = math.atan2(fy, fx)
        theta_d_dot = heading_rate(xs, ys, rc, direction, theta, params.speed)
    theta_e = wrap(theta_d - theta)
    return params.speed, theta_d_dot + params.k_p * theta_e, theta_e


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


def clearance(p, scene: Scene, params: Params) -> float:
    """Step 12 (docs/method.md): min over valid obstacles of |p − c_i| − R_R − R_O,i (+inf with none)."""
    return min((math.hypot(p[0] - cx, p[1] - cy) - params.robot_radius - ro
                for _, cx, cy, ro in scene.obstacles), default=math.inf)


def initial_state(scene: Scene, params: Params) -> State:
    """method.md "Initial state": the start pose, metrics measured there."""
    c = clearance(scene.start, scene, params)
    reached = math.dist(scene.start, scene.target) <= scene.target_radius
    return State(pose=(scene.start[0], scene.start[1], scene.heading), min_clearance=c,
                 collided=c < 0.0, collision_step=0 if c < 0.0 else -1, penetration=max(0.0, -c),
                 reached=reached, reach_step=0 if reached else -1)


def finished(state: State, params: Params) -> bool:
    """Reached, or t ≥ n_max = floor(t_max/dt + 0.5), or (stop_on_collision and collided)."""
    n_max = math.floor(params.t_max / params.dt + 0.5)
    return state.reached or state.t >= n_max or (params.stop_on_collision and state.collided)


def period(state: State, scene: Scene, params: Params) -> tuple[State, Record]:
    """One control period (method.md steps 1-12): the new state and what the period decided."""
    x, y, theta = state.pose
    p, target = (x, y), scene.target
    v_at, w_at, v1 = attraction_law(p, theta, target, params)  # step 8 (V1 is recorded in every period)
    if finished(state, params):
        return state, Record(False, -1, 0, 0.0, v1, 0.0, 0.0, 0.0)
    # Steps 1-2: perceptions and Algorithm 1.
    obstacles = {i: (cx, cy, ro) for i, cx, cy, ro in scene.obstacles}
    candidates = {}
    for i, obstacle in obstacles.items():
        perception = perceive(p, obstacle, target, params)
        if constrained(perception, params):
            candidates[i] = perception
    avoid = bool(candidates)
    if avoid:
        k = rule1(candidates, params)  # step 3
        centre = obstacles[k][:2]
        x_o, y_o = obstacle_frame(p, centre, target)  # step 4
        # Step 5: the previous cycle carries over to k if k is the same obstacle or their circles overlap.
        previous = obstacles.get(state.obstacle)  # None when no obstacle was avoided (−1)
        carried = state.obstacle == k or (previous is not None and influences_overlap(obstacles[k], previous, params))
        direction = limit_direction(y_o, state, params, carried)
        rc = limit_radius(k, x_o, candidates[k], state, params)  # step 6
        v, w, theta_e = avoidance_law(p, theta, centre, rc, direction, params)  # step 7
        v2 = 0.5 * theta_e * theta_e
    else:
        k, direction, rc, v, w, v2 = -1, 0, 0.0, v_at, w_at, 0.0
    # Step 9: no v bound on a free attraction; v and w clipped separately by a constant-speed avoidance.
    v_max = params.v_max if avoid or params.attraction_saturated else math.inf
    v, w = saturate(v, w, v_max, params.w_max, keep_ratio=not (avoid and params.avoidance_constant_speed))
    # Step 10: unicycle, explicit Euler.
    new_p = (x + v * math.cos(theta) * params.dt, y + v * math.sin(theta) * params.dt)
    t_new = state.t + 1
    # Step 12: metrics at the new pose.
    c = clearance(new_p, scene, params)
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
        w_prev=w,
        reached=reached,
        reach_step=t_new if reached and not state.reached else state.reach_step,
        collided=state.collided or colliding,
        collision_step=t_new if first_collision else state.collision_step,
        penetration=max(state.penetration, -c) if colliding else state.penetration,
        min_clearance=min(state.min_clearance, c),
        path_length=state.path_length + math.dist(new_p, p),
        switches=state.switches + (1 if state.t > 0 and avoid != state.avoiding else 0),
        avoid_steps=state.avoid_steps + (1 if avoid else 0),
        abs_w=state.abs_w + abs(w) * params.dt,
        abs_dw=state.abs_dw + (abs(w - state.w_prev) if state.t > 0 else 0.0),
    )
    return new_state, Record(avoid, k, direction, rc, v1, v2, v, w)


def step(state: State, world: World | Scene, params: Params) -> State:
    """One control period; a finished world's state is returned unchanged."""
    scene = world if isinstance(world, Scene) else read_world(world)
    return period(state, scene, read_params(params))[0]


def outcome(state: State, scene: Scene, params: Params) -> Outcome:
    """method.md "Outcomes after a rollout", as Python bool/int/float."""
    return Outcome(
        reached=state.reached,
        collided=state.collided,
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


def rollout(world: World, params: Params = Params(), num_steps: int | None = None, record: bool = False):
    """Run `num_steps` periods (default `num_steps_for(params)`) of one world.

    Returns the Outcome, or with `record=True` the pair (Outcome, Trajectory) whose rows hold the pose at
    the start of each period and the decisions taken in it (frozen rows once the world is finished).
    """
    n = num_steps_for(params) if num_steps is None else int(num_steps)
    scene, params = read_world(world), read_params(params)
    state = initial_state(scene, params)
    poses, alive, records = [], [], []
    for _ in range(n):
        poses.append(state.pose)
        alive.append(not finished(state, params))
        state, row = period(state, scene, params)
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
