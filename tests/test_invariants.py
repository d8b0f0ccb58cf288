"""Invariants of the simulator over many random worlds (orbital_jax.worlds) and constructed ones.

Batches are run by one vmapped, jitted rollout per (batch shape, num_steps); Params values are traced,
so modes and time steps reuse the compiled program.
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from outputs import badly_formed

import orbital_jax as oj
from orbital_jax.core.types import OUTCOME_NAMES
from orbital_jax.sim.noise import Noise
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import scenarios

P = oj.Params()
N = oj.num_steps_for(P)  # 2000
MODES = {"orbital": P, "reactive": P.replace(orbital=False)}


@partial(jax.jit, static_argnames="num_steps")
def _run(batch, params, num_steps):
    return jax.vmap(lambda w: oj.rollout(w, params, num_steps, noise=Noise()))(batch)


def _np(tree):
    return jax.tree.map(np.asarray, tree)


def _pad(batch: oj.World, num_slots: int) -> oj.World:
    extra = num_slots - batch.obstacles.shape[-2]
    b = batch.obstacles.shape[0]
    return dataclasses.replace(
        batch,
        obstacles=jnp.concatenate([batch.obstacles, jnp.zeros((b, extra, 3), batch.obstacles.dtype)], 1),
        valid=jnp.concatenate([batch.valid, jnp.zeros((b, extra), bool)], 1),
    )


def _influence_overlaps(batch: oj.World) -> np.ndarray:
    """Per world: does any pair of valid circles of influence overlap?"""
    obs, valid = np.asarray(batch.obstacles), np.asarray(batch.valid)
    r_infl = float(P.robot_radius) + obs[..., 2] + float(P.margin)
    d = np.linalg.norm(obs[:, :, None, :2] - obs[:, None, :, :2], axis=-1)
    pair = valid[:, :, None] & valid[:, None, :] & ~np.eye(obs.shape[1], dtype=bool)[None]
    return np.any(pair & (d < r_infl[:, :, None] + r_infl[:, None, :]), axis=(1, 2))


# --------------------------------------------------------------------------------------------------
# Every output finite over 1,000 random worlds
# --------------------------------------------------------------------------------------------------

def test_outputs_finite_over_1000_random_worlds():
    t0 = time.perf_counter()
    dense = worlds.generate(0, jnp.arange(500), "dense")
    paper = worlds.generate(0, jnp.arange(500), "paper")
    slots = dense.obstacles.shape[1]
    batch = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), dense, _pad(paper, slots))
    valid = np.asarray(batch.valid)
    assert valid.shape == (1000, slots)
    assert np.all(valid.any(axis=1))  # every world has an obstacle: min_clearance must be finite
    assert _influence_overlaps(dense).mean() > 0.9  # the dense family does overlap
    for label, params in MODES.items():
        out = _np(_run(batch, params, N))
        assert not badly_formed(out), (label, badly_formed(out))
        assert np.all(out.steps > 0)
        assert np.all(out.min_clearance < 1e3)
    print(f"1000 worlds x 2 modes x {N} periods: {time.perf_counter() - t0:.1f} s")


# --------------------------------------------------------------------------------------------------
# Sparse worlds: no collision, target always reached; time-step convergence
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sparse():
    """128 sparse worlds of seed 0 and their outcomes, per mode, at dt = 0.1 s and dt = 0.05 s."""
    batch = worlds.generate(seed=0, indices=jnp.arange(128), family="sparse")
    result = {"worlds": batch}
    for label, params in MODES.items():
        result[label, 0.1] = _np(_run(batch, params, N))
        result[label, 0.05] = _np(_run(batch, params.replace(dt=0.05), 2 * N))
    return result


def test_sparse_worlds_are_sparse(sparse):
    batch = sparse["worlds"]
    assert not _influence_overlaps(batch).any()
    assert np.asarray(batch.valid).sum(axis=1).min() >= 5


@pytest.mark.parametrize("mode", sorted(MODES))
def test_sparse_no_collision_and_always_reached(sparse, mode):
    out = sparse[mode, 0.1]
    assert np.all(out.min_clearance > 0.0), np.flatnonzero(out.min_clearance <= 0)
    assert not out.collided.any()
    assert out.reached.all(), np.flatnonzero(~out.reached)
    assert np.all(out.final_distance <= 0.2 + 1e-6)
    # the same with the finer period
    fine = sparse[mode, 0.05]
    assert np.all(fine.min_clearance > 0.0) and fine.reached.all()


@pytest.mark.parametrize("mode", sorted(MODES))
def test_halving_dt_changes_mean_time_to_target_by_under_1_percent(sparse, mode):
    coarse, fine = sparse[mode, 0.1], sparse[mode, 0.05]
    sel = slice(0, 64)
    assert coarse.reached[sel].all() and fine.reached[sel].all()
    a = float(np.mean(coarse.time_to_target[sel]))
    b = float(np.mean(fine.time_to_target[sel]))
    change = abs(b - a) / a
    print(f"{mode}: mean time to target {a:.3f} s (dt 0.1) vs {b:.3f} s (dt 0.05): "
          f"relative change {change:.3%}")
    assert change < 0.01, (mode, a, b, change)


# --------------------------------------------------------------------------------------------------
# A finished world stops changing
# --------------------------------------------------------------------------------------------------

def _record(w, params):
    out, traj = oj.rollout(w, params, N, record=True)
    return _np(out), _np(traj)


def _assert_frozen_from(traj, k):
    """Periods k… are frozen: pose repeated, nothing computed, method.md's frozen record."""
    assert traj.alive[:k].all() and not traj.alive[k:].any(), k
    assert np.all(traj.pose[k:] == traj.pose[k])
    assert not traj.avoid[k:].any()
    assert np.all(traj.obstacle[k:] == -1)
    for name in ("direction", "rc", "v2", "v", "w"):
        assert np.all(getattr(traj, name)[k:] == 0.0), name
    assert np.all(traj.v1[k:] == traj.v1[k])


_W3 = oj.make_world([0.0, 0.0], [12.0, 1.0], [[6.0, 0.6, 0.8], [30.0, 30.0, 0.5]], num_slots=3)


def test_reached_world_is_frozen():
    out, traj = _record(_W3, P)
    assert out.reached
    k = int(round(float(out.time_to_target) / 0.1))
    assert k == out.steps and 0 < k < N
    assert np.hypot(*(traj.pose[k, :2] - [12.0, 1.0])) <= 0.2
    assert np.hypot(*(traj.pose[k - 1, :2] - [12.0, 1.0])) > 0.2
    _assert_frozen_from(traj, k)
    # and `step` returns a finished state unchanged, leaf by leaf
    state = oj.init_state(_W3, P)
    step = jax.jit(partial(oj.step, noise=Noise()))
    for _ in range(k):
        state = step(state, _W3, P)
    assert bool(state.metrics.reached)
    again = step(step(state, _W3, P), _W3, P)
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(again)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_timed_out_world_is_frozen():
    out, traj = _record(_W3, P.replace(t_max=5.0))
    assert not out.reached and out.timed_out and out.steps == 50
    _assert_frozen_from(traj, 50)


def test_stop_on_collision_freezes():
    # margin −1.5 m: R_I = 0.1 m, the robot drives into the obstacle before avoiding it
    blind = P.replace(margin=-1.5)
    w = oj.make_world([0.0, 0.0], [12.0, 0.0], [[6.0, 0.0, 0.8]], num_slots=3)
    go_on, traj_on = _record(w, blind)
    stop, traj_stop = _record(w, blind.replace(stop_on_collision=True))
    assert go_on.collided and stop.collided
    k = int(round(float(stop.collision_time) / 0.1))
    assert stop.steps == k and go_on.steps > k
    assert float(go_on.collision_time) == float(stop.collision_time)
    _assert_frozen_from(traj_stop, k)
    assert traj_on.alive[k]  # going on, period k was computed
    assert np.any(traj_on.pose[k + 1:] != traj_on.pose[k])
    # a world starting in collision does not move at all with stop_on_collision
    inside = oj.make_world([6.3, 0.0], [12.0, 0.0], [[6.0, 0.0, 0.8]], num_slots=3)
    out, traj = _record(inside, P.replace(stop_on_collision=True))
    assert out.collided and out.steps == 0 and float(out.collision_time) == 0.0
    _assert_frozen_from(traj, 0)


# --------------------------------------------------------------------------------------------------
# Padding invariance
# --------------------------------------------------------------------------------------------------

def _assert_same_outcome(a, b):
    for name in OUTCOME_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_padding_invariance():
    """The same worlds with extra invalid slots, filled with obstacles that would constrain and collide
    if they counted (on the start, on the target, on the way), appended or interleaved."""
    base = worlds.generate(1, jnp.arange(15), "paper")
    fig11 = oj.stack_worlds([scenarios.fig11()])
    base = jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a, b.dtype), b]), fig11, base)
    b, n = base.obstacles.shape[:2]
    obs, valid = np.asarray(base.obstacles), np.asarray(base.valid)
    start, target = np.asarray(base.start), np.asarray(base.target)
    junk = np.stack([np.concatenate([start, np.full((b, 1), 3.0)], 1),
                     np.concatenate([target, np.full((b, 1), 2.0)], 1),
                     np.concatenate([(start + target) / 2, np.full((b, 1), 4.0)], 1)], 1)
    junk = np.concatenate([junk, np.tile(junk, (1, 4, 1))[:, : 15 - 3]], 1)  # 15 junk slots
    appended = dataclasses.replace(base, obstacles=np.concatenate([obs, junk], 1),
                                   valid=np.concatenate([valid, np.zeros((b, 15), bool)], 1))
    rng = np.random.default_rng(0)
    perm = rng.permutation(n + 15)
    interleaved = dataclasses.replace(appended, obstacles=appended.obstacles[:, perm],
                                      valid=appended.valid[:, perm])
    for label, params in MODES.items():
        ref = _np(_run(base, params, N))
        assert ref.reached.any() and (ref.switches > 0).any()
        _assert_same_outcome(ref, _np(_run(appended, params, N)))
        _assert_same_outcome(ref, _np(_run(interleaved, params, N)))


# --------------------------------------------------------------------------------------------------
# jit vs eager
# --------------------------------------------------------------------------------------------------

def test_step_jit_matches_eager():
    w = scenarios.fig3()
    params = P.replace(orbital=False)
    state0 = oj.init_state(w, params)
    # move it to just before the reactive activation so both controllers and a switch are exercised
    _, traj = oj.rollout(w, params, 400, record=True)
    first_avoid = int(np.argmax(np.asarray(traj.avoid)))
    assert first_avoid > 4
    step = jax.jit(partial(oj.step, noise=Noise()))
    for _ in range(first_avoid - 4):
        state0 = step(state0, w, params)
    jitted, eager = [], []
    s = state0
    for _ in range(8):
        s = step(s, w, params)
        jitted.append(s)
    with jax.disable_jit():
        s = state0
        for _ in range(8):
            s = oj.step(s, w, params)
            eager.append(s)
    assert any(bool(x.avoiding) for x in jitted) and not bool(state0.avoiding)
    for a, b in zip(jitted, eager):
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            x, y = np.asarray(x), np.asarray(y)
            if np.issubdtype(x.dtype, np.floating):
                np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5)
            else:
                np.testing.assert_array_equal(x, y)
