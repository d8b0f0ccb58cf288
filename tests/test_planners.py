"""The classic planners beside the limit cycles (`orbital_jax.planners.apf`, `.dwa`) against their
plain-Python references (`orbital_jax.reference.planners`) in float64, and what the static planner
family guarantees: a grid is sized to hold its windows, and the potential field's local minimum is there
to be measured (tests/test_survey.py: the orbital rows do not change when other planners run beside them).

- potential field: 32 random paper worlds run free by both implementations (same outcome, poses within
  1e-8 on every world), and every period of every world replayed by the reference from the JAX state;
- dynamic window: 32 random paper worlds, 8 periods of each (from the JAX run's states) replayed by the
  reference (same command within 1e-9), and 4 of them run free for 150 periods; PythonRobotics' grid
  (405 candidates) on 8 states.
"""

from __future__ import annotations

import functools

import jax
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax import planners
from orbital_jax.planners.apf import PotentialField
from orbital_jax.reference import engine as reference
from orbital_jax.sim.noise import Noise
from orbital_jax.survey.modes import PYTHONROBOTICS
from orbital_jax.worlds import families as worlds

NUM_WORLDS = 32


@functools.cache
def _batched(num_steps, planner):
    return jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, num_steps, record=True, planner=planner, noise=Noise()),
                            in_axes=(0, None)))


def _world(batch, i):
    return jax.tree.map(lambda a: a[i], batch)


def _record(params, planner, num_steps=None, count=NUM_WORLDS):
    """(batch, outcome, trajectory) of `count` paper worlds in float64, as numpy."""
    with jax.enable_x64(True):
        n = oj.num_steps_for(params) if num_steps is None else num_steps
        batch = worlds.generate(1, np.arange(count), "paper")
        out, traj = _batched(n, planner)(batch, params)
        return jax.tree.map(np.asarray, (batch, out, traj))


def _state_at(traj, i, t):
    """The reference State equivalent to the JAX state of world i at the start of period t."""
    traj = jax.tree.map(lambda a: a[i], traj)
    return reference.State(pose=tuple(float(v) for v in traj.pose[t]), t=t,
                           avoiding=bool(traj.avoid[t - 1]) if t else False,
                           v_prev=float(traj.v[t - 1]) if t else 0.0, w_command=float(traj.w[t - 1]) if t else 0.0,
                           w_prev=float(traj.w[t - 1]) if t else 0.0)


@pytest.fixture(scope="module")
def apf_runs():
    params = oj.Params()
    return (params,) + _record(params, PotentialField())


def test_potential_field_runs_free_like_its_reference(apf_runs):
    """Same outcome on every world; positions within 1e-8 and headings within 1e-6 while moving on every
    world that reaches the target. A time-out may end in a slow spiral at a local minimum whose poses
    drift apart (a 1e-16 difference grows, as in the orbital method's trapped runs): at most 4 of 32."""
    params, batch, out, traj = apf_runs
    n = traj.pose.shape[1]
    drifting = []
    for i in range(NUM_WORLDS):
        ref_out, ref_traj = reference.rollout(_world(batch, i), params, n, record=True, planner="apf")
        for name in ("reached", "collided", "timed_out"):
            assert bool(getattr(out, name)[i]) == getattr(ref_out, name), f"world {i}: {name}"
        position = np.abs(traj.pose[i, :, :2] - ref_traj.pose[:, :2]).max()
        moving = _moving(traj.v[i])
        heading = np.abs(traj.pose[i, moving, 2] - ref_traj.pose[moving, 2]).max()
        if ref_out.reached:
            assert position < 1e-8 and heading < 1e-6, f"world {i}: {position:.1e} m, {heading:.1e} rad"
            assert out.path_length[i] == pytest.approx(ref_out.path_length, rel=1e-9)
            assert (traj.avoid[i] == ref_traj.avoid).all() and (traj.obstacle[i] == ref_traj.obstacle).all()
        elif position > 1e-8:
            drifting.append(i)
    assert len(drifting) <= 4, drifting


def _moving(v, at_rest=1e-4):
    """The periods before the robot first comes to rest (|v| < `at_rest`): at a local minimum of the
    potential F vanishes, and its direction, which the heading tracks, is the rounding of a difference of
    two forces that cancel (the two implementations' headings drift apart there, their positions do not)."""
    still = np.abs(v) < at_rest
    return np.arange(len(v)) < (np.argmax(still) if still.any() else len(v))


def test_every_potential_field_period_shadows_its_reference(apf_runs):
    params, batch, out, traj = apf_runs
    ref_params = reference.read_params(params)
    for i in range(NUM_WORLDS):
        scene = reference.read_world(_world(batch, i))
        for t in range(int(out.steps[i])):
            _, row = reference.period(_state_at(traj, i, t), scene, ref_params, planner="apf")
            assert row.v == pytest.approx(traj.v[i, t], abs=1e-9), f"world {i} period {t}"
            if abs(row.v) >= 1e-4:  # F well defined (see `_moving`)
                assert row.w == pytest.approx(traj.w[i, t], abs=1e-9), f"world {i} period {t}"


def _shadow_dwa(params, batch, out, traj, periods, seed):
    """`periods` random live periods of every world replayed by the reference: the same command."""
    ref_params = reference.read_params(params)
    rng = np.random.default_rng(seed)
    for i in range(len(out.steps)):
        scene = reference.read_world(_world(batch, i))
        for t in rng.choice(int(out.steps[i]), size=min(periods, int(out.steps[i])), replace=False):
            _, row = reference.period(_state_at(traj, i, int(t)), scene, ref_params, planner="dwa")
            assert (row.v, row.w) == pytest.approx((traj.v[i, t], traj.w[i, t]), abs=1e-9), f"world {i} period {t}"
            assert (row.avoid, row.obstacle) == (traj.avoid[i, t], traj.obstacle[i, t])


def test_dynamic_window_periods_shadow_its_reference():
    params = oj.Params()
    batch, out, traj = _record(params, planners.resolve("dwa", params))
    _shadow_dwa(params, batch, out, traj, periods=8, seed=0)
    for i in range(4):  # free running, the first 150 periods
        ref_out, ref_traj = reference.rollout(_world(batch, i), params, 150, record=True, planner="dwa")
        assert np.abs(traj.pose[i, :150] - ref_traj.pose).max() < 1e-8, f"world {i}"


def test_pythonrobotics_grid_shadows_its_reference():
    params = oj.Params().replace(**PYTHONROBOTICS)
    planner = planners.resolve("dwa", params)
    # PythonRobotics' window holds 4 or 5 speeds (a rounded width of 4.000000000000001 steps) × 80 or 81 rates
    assert (planner.v_samples, planner.w_samples) == (5, 81)
    batch, out, traj = _record(params, planner, num_steps=60, count=8)
    _shadow_dwa(params, batch, out, traj, periods=1, seed=1)


def test_potential_field_local_minimum_is_a_time_out_at_rest():
    """An obstacle on the line from start to target, the start facing it: the attraction and the
    repulsion cancel on the line, and the field's robot stops there for good (a local minimum); the
    orbital robot goes round."""
    params = oj.Params(t_max=120.0)
    world = oj.make_world((0.0, 0.0), (12.0, 0.0), [(6.0, 0.0, 1.0)])
    n = oj.num_steps_for(params)
    field, traj = oj.rollout(world, params, n, record=True, planner="apf")
    assert bool(field.timed_out) and not bool(field.collided)
    assert np.abs(np.asarray(traj.v[-100:])).max() < 1e-3  # at rest
    assert float(field.final_distance) > 6.0
    assert bool(oj.rollout(world, params, n).reached)


def test_a_grid_is_sized_from_concrete_params_only():
    with pytest.raises(ValueError, match="concrete params"):
        jax.jit(lambda p: planners.resolve("dwa", p).steps)(oj.Params())
    with pytest.raises(ValueError, match="positive resolutions"):
        planners.resolve("dwa", oj.Params(dwa_v_resolution=0.0))
    with pytest.raises(ValueError, match="unknown planner family"):
        planners.resolve("bug", oj.Params())


def test_a_failing_world_is_replayed_by_its_configurations_planner():
    """The survey's failure page replays a failing world with the planner of the configuration that failed
    there: the potential field stays trapped where the orbital planner would pass."""
    from orbital_jax.viz import survey_plots

    params = oj.Params(t_max=60.0)
    trap = oj.make_world((0.0, 0.0), (12.0, 0.0), [(6.0, 0.0, 1.0)], num_slots=2)
    raw = {"worlds": [{"id": 3, "meta": {"failures": {"apf": "trapped"}}}]}
    [(meta, config, kind, run)] = survey_plots.failing_runs((raw, params, [trap]))
    assert (meta["world"], config, kind) == (3, "apf", "trapped")
    assert bool(run.outcome.timed_out) and not bool(run.outcome.reached)
