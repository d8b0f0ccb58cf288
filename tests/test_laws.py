"""One test (or a few) per law and rule of docs/method.md, each written so that it fails if the law is wrong.

Compilation is kept to a minimum: every constructed world has `SLOTS` obstacle slots, every recorded
rollout runs `N_REC` periods, and the Params values (traced leaves) change between calls, not the program.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from outputs import badly_formed

import orbital_jax as oj
from orbital_jax.method import control, perception, selection
from orbital_jax.method import orbit as orbital
from orbital_jax.method.control import CLOCKWISE, COUNTER_CLOCKWISE
from orbital_jax.planners.orbital import Orbital
from orbital_jax.reference import laws
from orbital_jax.sim.noise import Noise

SLOTS = 3  # obstacle slots of every constructed world in this module (one compiled rollout)
N_REC = 2000  # periods of every recorded rollout in this module (200 s at the default dt)
P = oj.Params()
_step = jax.jit(partial(oj.step, noise=Noise()))


def world(start, target, obstacles=(), heading=None, target_radius=None):
    return oj.make_world(start, target, obstacles, heading=heading, target_radius=target_radius,
                         num_slots=SLOTS)


def record(w, params=P):
    """Recorded rollout of one world, as numpy (Outcome, Trajectory)."""
    out, traj = oj.rollout(w, params, N_REC, record=True)
    return jax.tree.map(np.asarray, out), jax.tree.map(np.asarray, traj)


# --------------------------------------------------------------------------------------------------
# Limit-cycle field (eqs. 5-6) and desired heading (eq. 7)
# --------------------------------------------------------------------------------------------------

@jax.jit
def _integrate_field(rel0, rc, direction):
    """RK4 integration of the limit-cycle field from rel0 for 20 s (h = 2 ms, stable for |rel| <= 4).
    Returns the final point and the unwrapped polar angle swept over the last 10 s."""
    h, n = 0.002, 10_000

    def f(x):
        return control.limit_cycle(x, rc, direction)

    def rk4(x):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def body(i, carry):
        x, swept = carry
        x_new = rk4(x)
        # signed angle increment from x to x_new (both away from 0 here), counted in the second half
        dphi = jnp.arctan2(x[0] * x_new[1] - x[1] * x_new[0], x[0] * x_new[0] + x[1] * x_new[1])
        return x_new, swept + jnp.where(i >= n // 2, dphi, 0.0)

    return jax.lax.fori_loop(0, n, body, (rel0, jnp.zeros((), rel0.dtype)))


@pytest.mark.parametrize("direction", [CLOCKWISE, COUNTER_CLOCKWISE])
@pytest.mark.parametrize("rc", [1.0, 2.1])
def test_limit_cycle_converges_to_radius_and_turns_its_way(direction, rc):
    starts = [(0.1, 0.0), (0.0, -0.5), (0.3, 0.4), (-1.2, 0.2), (3.0, 0.0), (-2.0, 2.5), (0.5, -3.9)]
    for x0 in starts:
        final, swept = _integrate_field(jnp.asarray(x0, jnp.float32), rc, direction)
        radius = float(jnp.hypot(final[0], final[1]))
        assert abs(radius - rc) < 1e-3, (x0, radius)
        # direction +1 is clockwise: the polar angle decreases (about 10 s of travel at |ṗ| = rc)
        assert -direction * float(swept) > 5.0, (x0, float(swept))


@pytest.mark.parametrize("rc", [0.5, 1.0, 2.1])
def test_limit_cycle_angular_momentum_sign_on_the_circle(rc):
    for phi in np.linspace(-math.pi, math.pi, 13):
        rel = jnp.array([rc * math.cos(phi), rc * math.sin(phi)])
        for direction, sign in [(CLOCKWISE, -1.0), (COUNTER_CLOCKWISE, 1.0)]:
            fx, fy = (float(a) for a in control.limit_cycle(rel, rc, direction))
            h = float(rel[0]) * fy - float(rel[1]) * fx  # x ẏ − y ẋ
            assert sign * h > 0.99 * rc * rc, (rc, phi, direction, h)
            # on the circle the field is tangent: no radial component
            assert abs(float(rel[0]) * fx + float(rel[1]) * fy) < 1e-5 * max(1.0, rc ** 3)


def test_desired_heading_is_the_field_direction():
    rng = np.random.default_rng(0)
    for _ in range(20):
        rel = jnp.asarray(rng.uniform(-3, 3, 2), jnp.float32)
        rc = float(rng.uniform(0.5, 2.5))
        for direction in (CLOCKWISE, COUNTER_CLOCKWISE):
            f = np.asarray(control.limit_cycle(rel, rc, direction))
            th = float(control.desired_heading(rel, rc, direction))
            unit = f / np.linalg.norm(f)
            np.testing.assert_allclose([math.cos(th), math.sin(th)], unit, atol=1e-5)


def test_theta_d_dot_matches_central_finite_difference():
    """θ̇_d from avoidance_law (jax.jvp, K_p = 0 so that w = θ̇_d) equals a central difference of
    desired_heading along (speed cos θ, speed sin θ), and the explicit Jacobian of docs/method.md step 7."""
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        params = oj.Params(k_p=0.0, speed=0.7)
        checked = 0
        for _ in range(60):
            rel = rng.uniform(-3.5, 3.5, 2)
            if np.linalg.norm(rel) < 0.2:
                continue
            theta = float(rng.uniform(-math.pi, math.pi))
            rc = float(rng.uniform(0.5, 2.5))
            direction = float(rng.choice([CLOCKWISE, COUNTER_CLOCKWISE]))
            v, w, _ = control.avoidance_law(jnp.asarray(rel), control.heading_vector(theta), rc, direction, params)
            assert float(v) == pytest.approx(0.7)
            vel = 0.7 * np.array([math.cos(theta), math.sin(theta)])
            h = 1e-6
            up = float(control.desired_heading(jnp.asarray(rel + h * vel), rc, direction))
            down = float(control.desired_heading(jnp.asarray(rel - h * vel), rc, direction))
            fd = math.remainder(up - down, 2 * math.pi) / (2 * h)
            assert float(w) == pytest.approx(fd, rel=1e-5, abs=1e-6), (rel, theta, rc, direction)
            # method.md step 7, written out
            xs, ys = rel
            s = rc * rc - xs * xs - ys * ys
            fx, fy = direction * ys + xs * s, -direction * xs + ys * s
            jac = np.array([[s - 2 * xs * xs, direction - 2 * xs * ys],
                            [-direction - 2 * xs * ys, s - 2 * ys * ys]])
            dfx, dfy = jac @ vel
            explicit = (fx * dfy - fy * dfx) / (fx * fx + fy * fy)
            assert float(w) == pytest.approx(explicit, rel=1e-9, abs=1e-12)
            checked += 1
        assert checked >= 50


def test_avoidance_law_heading_feedback():
    """w = θ̇_d + K_p θ_e with θ_e = wrap(θ_d − θ): the K_p part is exactly K_p·θ_e and θ_e is wrapped."""
    with jax.enable_x64(True):
        rel = jnp.array([1.3, -0.4])
        theta_d = float(control.desired_heading(rel, 1.8, CLOCKWISE))
        for theta in (theta_d + 0.3, theta_d - 0.3, theta_d + 2 * math.pi + 0.3, theta_d + 3.0):
            h = control.heading_vector(jnp.float64(theta))
            _, w0, e0 = control.avoidance_law(rel, h, 1.8, CLOCKWISE, oj.Params(k_p=0.0))
            _, w1, e1 = control.avoidance_law(rel, h, 1.8, CLOCKWISE, oj.Params(k_p=15.0))
            expected_e = math.remainder(theta_d - theta, 2 * math.pi)
            assert float(e1) == pytest.approx(expected_e, abs=1e-12)
            assert -math.pi < float(e1) <= math.pi
            assert float(w1 - w0) == pytest.approx(15.0 * expected_e, abs=1e-9)


# --------------------------------------------------------------------------------------------------
# Obstacle frame (eq. 12) and Algorithm 2 (direction, radius)
# --------------------------------------------------------------------------------------------------

def test_obstacle_frame_eq12():
    rng = np.random.default_rng(2)
    with jax.enable_x64(True):
        for _ in range(25):
            c = rng.uniform(-20, 20, 2)
            t = c + rng.uniform(1, 15) * np.array([math.cos(a := rng.uniform(-math.pi, math.pi)),
                                                    math.sin(a)])
            x_o, y_o = (float(v) for v in orbital.obstacle_frame(jnp.asarray(c), jnp.asarray(c),
                                                                   jnp.asarray(t)))
            assert abs(x_o) < 1e-12 and abs(y_o) < 1e-12
            x_o, y_o = (float(v) for v in orbital.obstacle_frame(jnp.asarray(t), jnp.asarray(c),
                                                                   jnp.asarray(t)))
            assert x_o == pytest.approx(np.linalg.norm(t - c), rel=1e-12)
            assert abs(y_o) < 1e-9
            # orthonormal frame: p = c + a·u + b·n with u toward T and n = u turned by +90° (left)
            u = (t - c) / np.linalg.norm(t - c)
            n = np.array([-u[1], u[0]])
            a_, b_ = rng.uniform(-5, 5), rng.uniform(0.1, 5)
            for b in (b_, -b_):
                p = c + a_ * u + b * n
                x_o, y_o = (float(v) for v in orbital.obstacle_frame(jnp.asarray(p), jnp.asarray(c),
                                                                       jnp.asarray(t)))
                assert x_o == pytest.approx(a_, abs=1e-9)
                assert y_o == pytest.approx(b, abs=1e-9)
                assert (y_o > 0) == (b > 0)  # left of the obstacle → target direction: y_O > 0


def test_direction_choice_rule2():
    def d(y_o, was, prev, rule2):
        return float(orbital.limit_cycle_direction(orbital.side_of(jnp.float32(y_o)), jnp.bool_(was),
                                                   jnp.float32(prev), jnp.bool_(rule2)))

    for rule2 in (True, False):
        # a fresh activation decides from the side: y_O >= 0 clockwise, y_O < 0 counter-clockwise
        assert d(0.7, False, 0.0, rule2) == CLOCKWISE
        assert d(0.0, False, 0.0, rule2) == CLOCKWISE
        assert d(-0.7, False, 0.0, rule2) == COUNTER_CLOCKWISE
        assert d(-1e-6, False, 0.0, rule2) == COUNTER_CLOCKWISE
    # Rule 2: while avoiding, keep the previous direction whatever the side
    assert d(0.7, True, COUNTER_CLOCKWISE, True) == COUNTER_CLOCKWISE
    assert d(-0.7, True, CLOCKWISE, True) == CLOCKWISE
    assert d(0.0, True, COUNTER_CLOCKWISE, True) == COUNTER_CLOCKWISE
    # without Rule 2 the side decides every period
    assert d(0.7, True, COUNTER_CLOCKWISE, False) == CLOCKWISE
    assert d(-0.7, True, CLOCKWISE, False) == COUNTER_CLOCKWISE


def test_direction_through_step_follows_the_side():
    """Obstacle just below the robot → target line: the robot is on its left (y_O > 0) and goes round it
    clockwise (passing above); mirrored, counter-clockwise."""
    target = [10.0, 0.0]
    _, below = record(world([0, 0], target, [[5.0, -0.5, 0.8]]))
    _, above = record(world([0, 0], target, [[5.0, 0.5, 0.8]]))
    assert below.avoid[0] and above.avoid[0]
    assert below.direction[0] == CLOCKWISE and above.direction[0] == COUNTER_CLOCKWISE
    # and the robot does pass on the side the direction implies
    live_b, live_a = below.alive, above.alive
    near_b = np.abs(below.pose[live_b, 0] - 5.0) < 0.2
    near_a = np.abs(above.pose[live_a, 0] - 5.0) < 0.2
    assert np.all(below.pose[live_b][near_b, 1] > 0.5)
    assert np.all(above.pose[live_a][near_a, 1] < -0.5)


def test_limit_cycle_radius_phases_rule3():
    r_infl = 2.1

    def rc(x_o, same, prev, params=P):
        return float(orbital.limit_cycle_radius(jnp.float32(x_o), jnp.float32(r_infl), jnp.bool_(same),
                                                jnp.float32(prev), params.xi, params))

    xi, growth = float(P.xi), float(P.rc_growth)
    # attractive phase (x_O <= 0): R_I − ξ whatever the history; without Rule 3: R_I
    for same, prev in [(False, 0.0), (True, 1.95), (True, 3.0)]:
        assert rc(-0.5, same, prev) == pytest.approx(r_infl - xi)
        assert rc(0.0, same, prev) == pytest.approx(r_infl - xi)
        assert rc(-0.5, same, prev, P.replace(rule3=False)) == pytest.approx(r_infl)
    # repulsive phase, same obstacle: grows by rc_growth·dt (a rate: dt halves, the increment halves)
    assert rc(0.5, True, 1.9) == pytest.approx(1.9 + growth * 0.1)
    assert rc(0.5, True, 1.9, P.replace(dt=0.05)) == pytest.approx(1.9 + growth * 0.05)
    assert rc(0.5, True, 1.9, P.replace(rc_growth=1.0)) == pytest.approx(2.0)
    # repulsive phase, fresh cycle or a changed obstacle: restart at the new obstacle's R_I − ξ,
    # also when the previous cycle was farther out (the documented decision)
    assert rc(0.5, False, 0.0) == pytest.approx(r_infl - xi)
    assert rc(0.5, False, 2.6) == pytest.approx(r_infl - xi)
    assert rc(0.5, False, 2.6, P.replace(rule3=False)) == pytest.approx(r_infl)


def test_limit_cycle_radius_through_step():
    """The same decisions as made by `step` from a constructed state: repulsive phase, robot at
    d_ro ≈ 1.97 (beyond R_I − ξ = 1.8, inside R_I = 2.1) of obstacle 0."""
    w = world([1.0, 1.7], [10.0, 0.0], [[0.0, 0.0, 0.8], [0.0, -30.0, 0.8]], heading=0.0)
    s0 = oj.init_state(w, P)

    def carrying(state, **memory):  # the state with the orbital planner's memory changed
        return dataclasses.replace(state, memory=dataclasses.replace(state.memory, **memory))

    prev = carrying(dataclasses.replace(s0, avoiding=jnp.bool_(True)), obstacle=jnp.int32(0),
                    direction=jnp.float32(CLOCKWISE), rc=jnp.float32(1.97))
    same = _step(prev, w, P)
    assert bool(same.avoiding) and int(same.memory.obstacle) == 0
    assert float(same.memory.rc) == pytest.approx(1.97 + 0.03, abs=1e-6)
    switched = _step(carrying(prev, obstacle=jnp.int32(1)), w, P)
    assert int(switched.memory.obstacle) == 0
    assert float(switched.memory.rc) == pytest.approx(1.8, abs=1e-6)
    fresh = _step(carrying(s0, rc=jnp.float32(1.97)), w, P)
    assert float(fresh.memory.rc) == pytest.approx(1.8, abs=1e-6)


# --------------------------------------------------------------------------------------------------
# Rule 1
# --------------------------------------------------------------------------------------------------

# Robot (0, 0), target (10, 0); obstacles of radius 4 (R_I = 5.3 >= D_RO = 5, so constrained in both
# modes). Far obstacle in slot 0 (valid, never constrained) so that "lowest index" is not slot 0.
_FAR = [40.0, 40.0, 4.0]
_TIES = {
    # pair, expected winner (a centre), what decides
    "d_pro": ([3.0, 4.0], [4.0, 3.0], [4.0, 3.0]),  # D_RO = 5 both; D_PRO 4 vs 3
    "d_to": ([3.0, 4.0], [-3.0, 4.0], [3.0, 4.0]),  # D_RO = 5, D_PRO = 4 both; D_TO √65 vs √185
    "index": ([3.0, 4.0], [3.0, -4.0], None),  # all equal: the lowest slot
}


def _tie_world(a, b):
    return world([0.0, 0.0], [10.0, 0.0], [_FAR, a + [4.0], b + [4.0]])


@pytest.mark.parametrize("case", sorted(_TIES))
def test_rule1_exact_ties_selection(case):
    a, b, winner = _TIES[case]
    for first, second in [(a, b), (b, a)]:
        w = _tie_world(first, second)
        p = jnp.asarray(w.start, jnp.float32)
        wj = jax.tree.map(jnp.asarray, w)
        d_ro, d_to, d_pro, d_seg, r_infl = perception.perceive(p, wj, P)
        # the geometry gives exact float ties where the case says so
        assert d_ro[1] == d_ro[2] == 5.0
        if case != "d_pro":
            assert d_pro[1] == d_pro[2]
        if case == "index":
            assert d_to[1] == d_to[2]
        for orb in (True, False):
            cand = selection.constrained(d_ro, d_seg, r_infl, wj.valid, orb)
            assert list(np.asarray(cand)) == [False, True, True]
            for edge in (True, False):
                nearness = d_ro - (r_infl if edge else 0.0)
                k = int(selection.rule1(cand, nearness, d_pro, d_to)[0])
                expected = 1 if winner is None else (1 if first == winner else 2)
                assert k == expected, (case, first, second, orb, edge)


@pytest.mark.parametrize("case", sorted(_TIES))
def test_rule1_exact_ties_through_rollout(case):
    a, b, winner = _TIES[case]
    for first, second in [(a, b), (b, a)]:
        w = _tie_world(first, second)
        expected = 1 if winner is None else (1 if first == winner else 2)
        for params in (P, P.replace(orbital=False), P.replace(rule1_edge=False),
                       P.replace(orbital=False, rule1_edge=False)):
            _, traj = record(w, params)
            assert traj.avoid[0], case
            assert traj.obstacle[0] == expected, (case, first, second)


def test_rule1_key_precedence_and_candidates():
    cand = jnp.array([True, True, True, False])
    # the nearest candidate wins even when another has a smaller D_PRO and D_TO
    assert int(selection.rule1(cand, jnp.array([1.0, 0.9, 1.2, 0.1]), jnp.array([0.1, 5.0, 0.1, 0.0]),
                               jnp.array([0.1, 5.0, 0.1, 0.0]))[0]) == 1
    # a tie on nearness goes to D_PRO even if D_TO says otherwise
    assert int(selection.rule1(cand, jnp.array([1.0, 1.0, 1.2, 0.1]), jnp.array([2.0, 1.0, 0.5, 0.0]),
                               jnp.array([0.1, 5.0, 0.1, 0.0]))[0]) == 1
    # a non-candidate is never chosen; no candidate at all gives 0
    k, found = selection.rule1(jnp.array([False, False, True, False]), jnp.zeros(4), jnp.zeros(4), jnp.zeros(4))
    assert int(k) == 2 and bool(found)
    k, found = selection.rule1(jnp.zeros(4, bool), jnp.arange(4.0), jnp.zeros(4), jnp.zeros(4))
    assert int(k) == 0 and not bool(found)
    # an exact tie on every key goes to the lowest index
    k, found = selection.rule1(cand, jnp.array([1.0, 0.5, 0.5, 0.1]), jnp.ones(4), jnp.ones(4))
    assert int(k) == 1 and bool(found)


def test_rule1_edge_ranks_by_distance_to_the_circle_of_influence():
    """Big obstacle farther (D_RO 6, R_I 5.3 → −0.7 to its edge) vs small nearer one (D_RO 5,
    R_I 1.6 → 3.4): with rule1_edge the big one, without it the nearer centre."""
    w = world([0.0, 0.0], [20.0, 0.0], [[5.0, 0.2, 0.3], [6.0, -0.5, 4.0]])
    _, edge = record(w, P)
    _, centre = record(w, P.replace(rule1_edge=False))
    assert edge.obstacle[0] == 1 and centre.obstacle[0] == 0


# --------------------------------------------------------------------------------------------------
# Algorithm 1
# --------------------------------------------------------------------------------------------------

def test_algorithm1_orbital_anticipates_reactive_waits():
    w = world([0.0, 0.0], [10.0, 0.0], [[5.0, 0.5, 0.8]])  # d_seg 0.5 <= R_I 2.1 < D_RO ≈ 5.02
    _, orb = record(w, P)
    _, rea = record(w, P.replace(orbital=False))
    assert orb.avoid[0] and orb.obstacle[0] == 0
    assert not rea.avoid[0] and rea.obstacle[0] == -1
    # reactive activation comes later, at the first period with D_RO <= R_I
    first = int(np.argmax(rea.avoid))
    assert first > 0 and rea.avoid[first]
    d_ro = np.hypot(*(rea.pose[:, :2] - [5.0, 0.5]).T)
    assert d_ro[first] <= 2.1 + 1e-5 and np.all(d_ro[:first] > 2.1 - 1e-5)


def test_algorithm1_obstacle_behind_does_not_constrain():
    w = world([0.0, 0.0], [10.0, 0.0], [[-3.0, 0.3, 0.8]])  # on the line (l), behind the robot
    _, orb = record(w, P)
    assert not orb.avoid[0]


# --------------------------------------------------------------------------------------------------
# Lyapunov functions (fig. 10)
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("heading", [0.3, math.pi / 2, math.pi, -2.5])
def test_v1_non_increasing_without_obstacles(heading):
    out, traj = record(world([0.0, 0.0], [12.0, 5.0], heading=heading))
    assert out.reached
    live = np.flatnonzero(traj.alive)
    assert live.size > 50
    dv = traj.v1[live + 1] - traj.v1[live]  # a step's effect (the frozen pose follows the last one)
    assert np.all(dv <= 0.0), dv.max()
    assert traj.v1[live[-1] + 1] < 0.01 * traj.v1[0]


_V2_FLOOR = 1e-4  # V2 below this is converged (θ_e < 14 mrad); above it, it must fall


@pytest.mark.parametrize(
    "start,heading,obstacle,params",
    [
        ([0.0, 0.0], 0.0, [10.0, 0.3, 0.8], P),
        ([0.0, 0.0], math.pi / 2, [10.0, 0.3, 0.8], P),
        ([0.0, 0.0], -2.0, [10.0, -0.8, 1.5], P),
        ([0.0, 0.0], 0.0, [10.0, 0.3, 0.8], P.replace(orbital=False)),
        ([0.0, 0.0], 1.0, [10.0, 1.5, 0.8], P.replace(orbital=False)),
    ],
)
def test_v2_decreases_while_avoiding(start, heading, obstacle, params):
    """Over consecutive avoidance periods with the same obstacle and the same R_c (attractive phase;
    in the repulsive phase R_c grows and θ̇_d, computed with R_c fixed as method.md says, does not see
    it), V2 falls strictly at every period where it is above _V2_FLOOR, and it ends each such stretch
    below the floor. A wrong sign of K_p makes V2 grow; a wrong sign of θ̇_d leaves V2 stuck near
    (2·θ̇_d·dt/(K_p·dt))²/2 ≈ 7e-4 on the cycle."""
    out, traj = record(world(start, [20.0, 0.0], [obstacle], heading=heading), params)
    assert out.reached and not out.collided
    t = np.arange(N_REC - 1)
    pair = (traj.alive[t + 1] & traj.avoid[t] & traj.avoid[t + 1]
            & (traj.obstacle[t] == traj.obstacle[t + 1]) & (traj.rc[t] == traj.rc[t + 1]))
    assert pair.sum() >= 20
    above = pair & (traj.v2[t] > _V2_FLOOR)
    assert np.all(traj.v2[t + 1][above] < traj.v2[t][above])
    # every stretch of such pairs long enough to converge ends below the floor
    idx = np.flatnonzero(pair)
    stretches = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    long = [s for s in stretches if len(s) >= 15]
    assert long
    for s in long:
        assert traj.v2[s[-1] + 1] < _V2_FLOOR, (s[0], s[-1], traj.v2[s[-1] + 1])
    # V2 is 0 exactly where the attraction controller acts
    assert np.all(traj.v2[~traj.avoid] == 0.0)


def test_v2_transient_decrease_from_a_large_heading_error():
    """Starting inside the circle of influence facing away from the cycle's heading, V2 starts large and
    falls every period until converged (the first periods of fig. 10)."""
    w = world([11.2, 0.0], [20.0, 0.0], [[10.0, 0.3, 0.8]], heading=math.pi)
    _, traj = record(w, P.replace(orbital=False))
    assert traj.avoid[0] and traj.v2[0] > 0.5
    k = int(np.argmax(traj.v2 < _V2_FLOOR))
    assert 0 < k < 40
    assert np.all(np.diff(traj.v2[: k + 1]) < 0)


# --------------------------------------------------------------------------------------------------
# Saturation
# --------------------------------------------------------------------------------------------------

def test_saturate():
    rng = np.random.default_rng(3)
    v = rng.uniform(-3, 3, 400)
    w = rng.uniform(-10, 10, 400)
    v[:20] = 0.0
    w[20:40] = 0.0
    v[40:60] = rng.uniform(-0.5, 0.5, 20)
    w[40:60] = rng.uniform(-2.0, 2.0, 20)
    with jax.enable_x64(True):
        vs, ws = (np.asarray(a) for a in control.saturate(jnp.asarray(v), jnp.asarray(w), 0.5, 2.0))
        assert np.all(np.isfinite(vs)) and np.all(np.isfinite(ws))
        assert np.all(np.abs(vs) <= 0.5 + 1e-12) and np.all(np.abs(ws) <= 2.0 + 1e-12)
        # one common factor in (0, 1]: the direction of (v, w) is kept
        np.testing.assert_allclose(vs * w - ws * v, 0.0, atol=1e-12)
        assert np.all(np.sign(vs) == np.sign(v)) and np.all(np.sign(ws) == np.sign(w))
        # within the limits: unchanged; beyond them: the binding limit is reached exactly
        inside = (np.abs(v) <= 0.5) & (np.abs(w) <= 2.0)
        assert inside[40:60].all() and inside.sum() < 100
        np.testing.assert_array_equal(vs[inside], v[inside])
        np.testing.assert_array_equal(ws[inside], w[inside])
        binding = np.maximum(np.abs(vs[~inside]) / 0.5, np.abs(ws[~inside]) / 2.0)
        np.testing.assert_allclose(binding, 1.0, rtol=1e-12)
        zv, zw = control.saturate(jnp.float64(0.0), jnp.float64(0.0), 0.5, 2.0)
        assert float(zv) == 0.0 and float(zw) == 0.0
        # without keep_ratio each speed is clipped to its own bound (to the last bits: a division)
        cv, cw = (np.asarray(a) for a in control.saturate(jnp.asarray(v), jnp.asarray(w), 0.5, 2.0, False))
        np.testing.assert_allclose(cv, np.clip(v, -0.5, 0.5), rtol=1e-15)
        np.testing.assert_allclose(cw, np.clip(w, -2.0, 2.0), rtol=1e-15)
        # an infinite bound imposes no limit: only w's bound scales (v, w)
        fv, fw = (np.asarray(a) for a in control.saturate(jnp.asarray(v), jnp.asarray(w), np.inf, 2.0))
        np.testing.assert_allclose(fv, v / np.maximum(1.0, np.abs(w) / 2.0), rtol=1e-15)
        np.testing.assert_allclose(fw, w / np.maximum(1.0, np.abs(w) / 2.0), rtol=1e-15)


@pytest.mark.parametrize("v_max, w_max", [(0.0, 2.0), (0.5, 0.0), (0.0, 0.0)])
def test_saturate_with_a_zero_limit_follows_the_reference(v_max, w_max):
    """A zero speed imposes no limit even when its own bound is 0 (it once stopped the other speed); the
    same with each speed clipped to its own bound (keep_ratio=False)."""
    for v, w in [(0.0, 1.5), (0.3, 0.0), (0.3, 1.5), (0.0, 0.0), (-0.7, -3.0)]:
        for keep_ratio in (True, False):
            with jax.enable_x64(True):
                got = control.saturate(jnp.float64(v), jnp.float64(w), v_max, w_max, keep_ratio)
            want = laws.saturate(v, w, v_max, w_max, keep_ratio)
            np.testing.assert_allclose([float(x) for x in got], want, rtol=1e-12, err_msg=f"{v=} {w=} {keep_ratio=}")


# --------------------------------------------------------------------------------------------------
# Branch-free: no cond/switch in the step; a scan in the rollout
# --------------------------------------------------------------------------------------------------

def _primitives(jaxpr, names=None):
    names = set() if names is None else names
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for value in eqn.params.values():
            for sub in value if isinstance(value, (tuple, list)) else (value,):
                if hasattr(sub, "eqns"):
                    _primitives(sub, names)
                elif hasattr(sub, "jaxpr") and hasattr(sub.jaxpr, "eqns"):
                    _primitives(sub.jaxpr, names)
    return names


def test_jaxpr_walker_sees_nested_cond():
    """Positive control for the walker: a cond inside a jit inside a scan is found."""
    def f(x):
        inner = jax.jit(lambda y: jax.lax.cond(y > 0, jnp.sin, jnp.cos, y))
        return jax.lax.scan(lambda c, _: (inner(c), None), x, None, length=2)[0]

    assert "cond" in _primitives(jax.make_jaxpr(f)(1.0).jaxpr)


def test_step_is_branch_free_and_rollout_scans():
    w = world([0.0, 0.0], [10.0, 0.0], [[5.0, 0.5, 0.8], [7.0, -1.0, 0.5]])
    state = oj.init_state(w, P)
    names = _primitives(jax.make_jaxpr(lambda s, w, p: oj.step(s, w, p, noise=Noise()))(state, w, P).jaxpr)
    assert {"sqrt", "round", "select_n"} <= names  # the walker reached the laws (`trig.cos_sin` rounds)
    assert not {"cond", "switch", "while"} & names, names
    # With every noise compiled in (traced params), orbital-plus derives its groups again every period:
    # a label propagation that loops until no label changes (`method.plus_mechanisms.geometry`), still without a branch.
    plus_state = oj.init_state(w, P, Orbital(extended=True))  # what traced params run: the extended planner
    noisy = _primitives(jax.make_jaxpr(oj.step)(plus_state, w, P).jaxpr)
    assert {"random_bits", "while"} <= noisy and not {"cond", "switch"} & noisy, noisy
    roll = _primitives(jax.make_jaxpr(lambda w, p: oj.rollout(w, p, 5))(w, P).jaxpr)
    assert "scan" in roll and "round" in roll
    assert not {"cond", "switch"} & roll


# --------------------------------------------------------------------------------------------------
# Singular points
# --------------------------------------------------------------------------------------------------

def _all_finite(tree):
    leaves = [np.asarray(x) for x in jax.tree.leaves(tree)]
    return all(np.all(np.isfinite(x)) for x in leaves if np.issubdtype(x.dtype, np.floating))


@jax.jit
def _three_steps(state, w, params):
    for _ in range(3):
        state = oj.step(state, w, params)
    return state


_SINGULAR = {
    # robot exactly on an obstacle centre
    "robot_on_centre": dict(start=[5.0, 0.0], target=[10.0, 0.0], obstacles=[[5.0, 0.0, 0.8]]),
    # robot exactly on the target (R_T < 0 so the period is computed with u = T − p = 0)
    "robot_on_target": dict(start=[10.0, 0.0], target=[10.0, 0.0], obstacles=[[5.0, 0.0, 0.8]],
                            target_radius=-1.0),
    # target exactly on an obstacle centre (the obstacle frame's X_O axis is undefined)
    "target_on_centre": dict(start=[0.0, 0.0], target=[5.0, 0.0], obstacles=[[5.0, 0.0, 0.8]]),
    "target_on_centre_near": dict(start=[4.0, 0.5], target=[5.0, 0.0], obstacles=[[5.0, 0.0, 0.8]]),
    # all three at one point
    "all_coincide": dict(start=[5.0, 0.0], target=[5.0, 0.0], obstacles=[[5.0, 0.0, 0.8]],
                         target_radius=-1.0),
    # two obstacles on one centre, robot on it
    "duplicate_centres": dict(start=[5.0, 0.0], target=[10.0, 0.0],
                              obstacles=[[5.0, 0.0, 0.8], [5.0, 0.0, 0.8]]),
    # zero-radius obstacle under the robot
    "zero_radius": dict(start=[5.0, 0.0], target=[10.0, 0.0], obstacles=[[5.0, 0.0, 0.0]]),
}


@pytest.mark.parametrize("name", sorted(_SINGULAR))
def test_singular_points_stay_finite(name):
    w = world(**_SINGULAR[name])
    for params in (P, P.replace(orbital=False), P.replace(speed=0.0), P.replace(v_max=0.0, w_max=0.0)):
        for heading in (0.0, math.pi / 2, math.pi):
            wh = dataclasses.replace(w, heading=np.float64(heading))
            state = oj.init_state(wh, params)
            # min_clearance starts at +inf (the identity of min) until the first period folds one in
            assert np.isposinf(state.metrics.min_clearance)
            assert _all_finite(dataclasses.replace(state, metrics=dataclasses.replace(state.metrics, min_clearance=0.0))), name
            after = _three_steps(state, wh, params)
            assert int(after.t) == 3, name  # the periods were computed, not frozen
            assert _all_finite(after), (name, heading)
    out, traj = record(w)
    assert not badly_formed(out) and _all_finite(traj), (name, badly_formed(out))


@jax.jit
def _pose_jacobian(start, target, obstacles, w, params):
    """d(pose after 3 periods of the paper's planner)/d(start, target, obstacle slots)."""
    def pose(a, b, c):
        wv = dataclasses.replace(w, start=a, target=b, obstacles=c)
        state = oj.init_state(wv, params, Orbital())
        for _ in range(3):
            state = oj.step(state, wv, params, Orbital())
        return state.pose
    return jax.jacobian(pose, argnums=(0, 1, 2))(start, target, obstacles)


def test_safe_hypot_derivative():
    """Its custom derivative is the length's gradient away from the origin and 0 at it."""
    from orbital_jax.core.safe import safe_hypot
    with jax.enable_x64(True):
        grad = jax.grad(safe_hypot, argnums=(0, 1))
        for x, y in [(3.0, -4.0), (1e-3, 2.0), (-0.5, 0.0)]:
            np.testing.assert_allclose(grad(x, y), jax.grad(jnp.hypot, argnums=(0, 1))(x, y), rtol=1e-12)
            np.testing.assert_allclose(jax.hessian(safe_hypot)(x, y), jax.hessian(jnp.hypot)(x, y), rtol=1e-9)
        assert [float(g) for g in grad(0.0, 0.0)] == [0.0, 0.0]


@pytest.mark.parametrize("name", ["robot_on_centre", "robot_on_target", "target_on_centre", "all_coincide"])
def test_singular_points_have_finite_derivatives(name):
    """The double-`where` guards (safe.py) keep derivatives finite too, not only values."""
    w = jax.tree.map(jnp.asarray, world(**_SINGULAR[name]))
    for params in (P, P.replace(orbital=False)):
        jac = _pose_jacobian(w.start, w.target, w.obstacles, w, params)
        assert _all_finite(jac), name
