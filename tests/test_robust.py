"""The robust planner (`planners.robust`, `method.estimation`, docs/method.md "Estimation, margins and
prediction"): its obstacle filter is the Kalman filter written plainly (float64, the same measurements),
keeps exact perceptions exact and tracks a moving obstacle; its pose filter beats the raw reading; its
margins grow with the uncertainty and vanish when switched off; a track out of sight is kept, then
forgotten; the safe speed never steps toward the centre of a disc the robot is inside; only obstacles
known to move are predicted. (With every robust switch off it is orbital-plus bit for bit, and it agrees
with its plain reference: tests/test_noise.py, whose compiled programs those checks share.)"""

from __future__ import annotations

import dataclasses
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax.core.safe import MANOEUVRE_GATE
from orbital_jax.core.types import make_world
from orbital_jax.method import estimation
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.planners import robust
from orbital_jax.survey import modes

PARAMS = oj.Params().replace(**modes.MODES["orbital-robust"])


def _plain_track(measurements, params):
    """The constant-velocity Kalman filter of one obstacle in plain Python (DWNA model, one covariance for
    both axes, the velocity restarted when an axis's innovation passes `MANOEUVRE_GATE` σ): (x, y, ux, uy,
    p_pp, p_pv, p_vv) after each measurement (x, y), None: not seen."""
    dt, a2, r = params.dt, params.assumed_obstacle_accel ** 2, params.assumed_obstacle_noise ** 2
    prior, state, out = params.assumed_obstacle_speed ** 2, None, []
    for z in measurements:
        if state is None:
            state = (z[0], z[1], 0.0, 0.0, r, 0.0, prior) if z is not None else None
        else:
            x, y, ux, uy, pp, pv, vv = state
            x, y, pp = x + ux * dt, y + uy * dt, pp + dt * (2 * pv + dt * vv) + a2 * dt ** 4 / 4
            pv, vv = pv + dt * vv + a2 * dt ** 3 / 2, vv + a2 * dt * dt
            if z is not None:
                ex, ey, s = z[0] - x, z[1] - y, pp + r
                if max(ex * ex, ey * ey) > MANOEUVRE_GATE ** 2 * s:
                    pv, vv = 0.0, prior
                kp, kv = pp / s, pv / s
                x, y, ux, uy = x + kp * ex, y + kp * ey, ux + kv * ex, uy + kv * ey
                pp, pv, vv = (1 - kp) * pp, (1 - kp) * pv, vv - kv * pv
            state = (x, y, ux, uy, pp, pv, vv)
        out.append(state)
    return out


def _run_tracks(zs, seen, params):
    """The compiled filter over measurements zs (T, N, 2) perceived where `seen` (T, N), radius 0.5."""
    def body(track, inputs):
        z, valid = inputs
        new = estimation.track(track, z, jnp.full(valid.shape, 0.5, z.dtype), valid, params)
        return new, new

    start = estimation.no_track(jnp.zeros(zs.shape[1], bool), zs.dtype)
    return jax.lax.scan(body, start, (zs, seen))[1]


def test_the_obstacle_filter_is_the_plain_kalman_filter_and_keeps_exact_perception_exact():
    rng = np.random.default_rng(1)
    truth = np.array([[3.0, -1.0], [5.0, 2.0]]) + np.array([[0.0, 0.0], [0.1, -0.05]])[None] * 0.1 * np.arange(300)[:, None, None]
    truth[100:, 0, 0] += 0.3 * 0.1 * np.arange(200)  # the first obstacle sets off at 0.3 m/s: a manoeuvre
    zs = truth + 0.05 * rng.standard_normal(truth.shape)
    seen = np.ones((300, 2), bool)
    seen[:20, 1] = False  # the second obstacle comes into range at period 20, then leaves it for 50 periods
    seen[150:200, 1] = False
    with jax.enable_x64(True):
        tracks = jax.tree.map(np.asarray, _run_tracks(jnp.asarray(zs), jnp.asarray(seen), PARAMS))
        still = np.broadcast_to(truth[:1, :1], (300, 1, 2))
        exact = jax.tree.map(np.asarray, _run_tracks(jnp.asarray(still), jnp.ones((300, 1), bool),
                                                     PARAMS.replace(assumed_obstacle_accel=0.0)))
    for slot in (0, 1):
        plain = _plain_track([zs[t, slot] if seen[t, slot] else None for t in range(300)], PARAMS)
        for t in range(300):
            if plain[t] is None:
                assert not tracks.seen[t, slot]
                continue
            got = (*tracks.centre[t, slot], *tracks.velocity[t, slot], tracks.p_pp[t, slot], tracks.p_pv[t, slot],
                   tracks.p_vv[t, slot])
            np.testing.assert_allclose(got, plain[t], rtol=1e-12, atol=1e-15)
    # the manoeuvre restarted the first track's velocity, which then learnt the new one
    assert tracks.p_vv[101:110, 0].max() > 100 * tracks.p_vv[99, 0]
    assert abs(tracks.velocity[-1, 0, 0] - 0.3) < 3 * np.sqrt(tracks.p_vv[-1, 0])
    # the moving obstacle's velocity is learnt, within 3 σ
    error = tracks.velocity[-1, 1] - np.array([0.1, -0.05])
    assert np.all(np.abs(error) < 3 * np.sqrt(tracks.p_vv[-1, 1]))
    # out of range, the uncertainty grows; back in range, it falls again
    assert tracks.p_pp[199, 1] > 5 * tracks.p_pp[149, 1] and tracks.p_pp[-1, 1] < tracks.p_pp[199, 1]
    # exact measurements of a standing obstacle stay exact, its velocity exactly 0
    assert np.array_equal(exact.centre[:, 0], still[:, 0]) and not np.any(exact.velocity)


def test_the_pose_filter_fuses_the_command_and_beats_the_raw_reading():
    """A robot driving a circle with noisy odometry and a noisy pose reading at the assumed levels: the
    filtered position is closer to the truth than the reading, and with exact inputs it is the truth."""
    rng = np.random.default_rng(2)
    dt, n = 0.1, 400
    v, w = np.full(n, 0.5), np.full(n, 0.3)
    applied_v = v + 0.05 * rng.standard_normal(n)
    applied_w = w + 0.1 * rng.standard_normal(n)
    truth = [np.array([0.0, 0.0, 0.0])]
    for k in range(n - 1):
        x, y, th = truth[-1]
        truth.append(np.array([x + applied_v[k] * dt * np.cos(th), y + applied_v[k] * dt * np.sin(th), th + applied_w[k] * dt]))
    truth = np.array(truth)
    reading = truth + rng.standard_normal(truth.shape) * np.array([0.05, 0.05, 0.05])

    def run(readings, commands):
        def body(est, inputs):
            z, command, t = inputs
            new = estimation.pose(est, command, z[:2], z[2], t == 0, PARAMS)
            return new, new.mean
        start = estimation.measured_pose(jnp.zeros(2), jnp.zeros(()), PARAMS)
        previous = jnp.concatenate([jnp.zeros((1, 2)), commands[:-1]])  # the command of the period before
        return np.asarray(jax.lax.scan(body, start, (readings, previous, jnp.arange(n)))[1])

    with jax.enable_x64(True):
        filtered = run(jnp.asarray(reading), jnp.asarray(np.c_[v, w]))
        exact = run(jnp.asarray(truth), jnp.asarray(np.c_[applied_v, applied_w]))
    raw_error = np.sqrt(np.mean(np.sum((reading[:, :2] - truth[:, :2]) ** 2, axis=1)))
    filtered_error = np.sqrt(np.mean(np.sum((filtered[:, :2] - truth[:, :2]) ** 2, axis=1)))
    assert filtered_error < 0.6 * raw_error
    np.testing.assert_allclose(exact, truth, atol=1e-12)


def test_margins_grow_with_the_uncertainty_and_a_track_out_of_sight_is_forgotten_in_time():
    track = estimation.Track(centre=jnp.array([[2.0, 0.0], [5.0, 0.0]]), velocity=jnp.zeros((2, 2)),
                             p_pp=jnp.array([1e-4, 2e-2]), p_pv=jnp.zeros(2), p_vv=jnp.zeros(2),
                             radius=jnp.array([0.5, 0.5]), p_r=jnp.zeros(2), seen=jnp.array([True, True]))
    world = make_world((0.0, 0.0), (10.0, 0.0), [[2.0, 0.0, 0.5], [5.0, 0.0, 0.5]])
    heading = jnp.array([1.0, 0.0])
    z = NormalDist().inv_cdf(float(PARAMS.confidence))
    grown = robust.planning_world(world, track, 0.0, jnp.zeros(2), heading, PARAMS).obstacles[:, 2]
    np.testing.assert_allclose(grown, 0.5 + z * np.sqrt([1e-4, 2e-2]), rtol=1e-6)
    off = robust.planning_world(world, track, 0.0, jnp.zeros(2), heading, PARAMS.replace(uncertainty_margins=False))
    assert np.array_equal(off.obstacles, world.obstacles)
    # at z = 2.33, z σ = 0.023 m is within the 0.5 m margin, 0.33 m too; at p_pp = 0.05, 0.52 m is not
    kept = robust.remembered(track, jnp.array([False, False]), PARAMS).seen
    assert kept.tolist() == [True, True]
    wider = dataclasses.replace(track, p_pp=jnp.array([1e-4, 5e-2]))
    assert robust.remembered(wider, jnp.array([False, False]), PARAMS).seen.tolist() == [True, False]
    assert robust.remembered(wider, jnp.array([False, True]), PARAMS).seen.tolist() == [True, True]


@pytest.mark.parametrize("heading, blocked", [(0.0, True), (np.pi, False)])
def test_inside_a_grown_disc_the_safe_speed_never_steps_toward_its_centre(heading, blocked):
    """The robot 0.1 m inside a disc (R_O + R_R = 1.3 m, centre 1.2 m ahead): heading to the centre it
    stands and turns out of the disc; heading away it goes on."""
    world = make_world((0.0, 0.0), (10.0, 0.0), [[1.2, 0.0, 0.5]])
    h = jnp.array([np.cos(heading), np.sin(heading)])
    params = PARAMS.replace(w_max=100.0)  # the turn unclipped
    v, w = plus.safe_speed(jnp.float32(0.5), jnp.float32(0.0), jnp.zeros(2), h, jnp.float32(1.0), world, params,
                           inside_blocks=True)
    assert (float(v) == 0.0) == blocked
    if blocked:  # circling clockwise, it turns left (the disc on its right), to halfway between tangent and out
        assert float(w) == pytest.approx(0.75 * np.pi / params.dt, rel=1e-5)
    free, _ = plus.safe_speed(jnp.float32(0.5), jnp.float32(0.0), jnp.zeros(2), h, jnp.float32(1.0), world, PARAMS)
    assert float(free) == 0.5  # orbital-plus's bound ignores a disc it is inside


def test_only_an_obstacle_known_to_move_is_predicted():
    """The χ² test of `robust.moving`: a speed of 0.05 m/s known to 0.009 m/s moves; the same speed known to
    0.2 m/s (just perceived), or 0.01 m/s known to 0.009 m/s, does not, and is not shifted."""
    track = estimation.Track(centre=jnp.array([[4.0, 0.0]] * 3), velocity=jnp.array([[-0.05, 0.0], [-0.05, 0.0], [0.0, 0.01]]),
                             p_pp=jnp.full(3, 1e-4), p_pv=jnp.zeros(3), p_vv=jnp.array([0.009 ** 2, 0.2 ** 2, 0.009 ** 2]),
                             radius=jnp.full(3, 0.5), p_r=jnp.zeros(3), seen=jnp.ones(3, bool))
    assert robust.moving(track, PARAMS).tolist() == [True, False, False]
    world = make_world((0.0, 0.0), (10.0, 0.0), [[4.0, 0.0, 0.5]] * 3)
    planned = robust.planning_world(world, track, 0.0, jnp.zeros(2), jnp.array([1.0, 0.0]), PARAMS)
    # head on, closing at 0.55 m/s: 7.3 s away, so shifted by the 3 s horizon's travel
    assert float(planned.obstacles[0, 0]) == pytest.approx(4.0 - 0.05 * PARAMS.prediction_horizon)
    assert planned.obstacles[1:, :2].tolist() == [[4.0, 0.0], [4.0, 0.0]]
