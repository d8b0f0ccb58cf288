"""The NumPy baseline (orbital_jax.reference.numpy_baseline) against the plain-Python reference and the JAX batch.

In float64 on random 25-obstacle worlds of the `paper` family, in both activation modes:
- per-world outcomes (reached, collided, timed_out) equal to `reference.engine.rollout`'s on every world; on every
  world that reaches the target, time_to_target, switches and time_avoiding equal and path_length,
  min_clearance and final_distance within 1e-8. A world that ends trapped is chaotic (the robot spins
  between obstacles for minutes and 1e-16 differences grow, see tests/test_reference.py), so it is compared
  on its outcome only;
- the same comparison against the vmapped, compiled JAX rollout;
- its options (`compact`, `stop_when_done`) change no result, and its statistics count the live periods;
- the survey modes of the paper's readings that are switches against the reference, on a few worlds.
Handcrafted worlds cover the singular points (robot on an obstacle centre, on the target, no obstacle) and
the exact Rule 1 ties, with floating-point errors raised; float32 worlds keep their dtype.
"""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest
from outputs import badly_formed

import orbital_jax as oj
from orbital_jax.core.types import OUTCOME_NAMES
from orbital_jax.planners.orbital import Orbital
from orbital_jax.reference import engine as reference
from orbital_jax.reference import numpy_baseline
from orbital_jax.sim.noise import Noise
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import families as worlds

NUM_WORLDS = 32
TOL = 1e-8
FLAGS = ("reached", "collided", "timed_out")


def _world(batch, i):
    return jax.tree.map(lambda a: a[i], batch)


def _strict_rollout(*args, **kwargs):
    """numpy_baseline.rollout with every floating-point error and every warning raised."""
    with np.errstate(all="raise"), warnings.catch_warnings():
        warnings.simplefilter("error")
        return numpy_baseline.rollout(*args, **kwargs)


@pytest.fixture(scope="module")
def batch():
    with jax.enable_x64(True):
        return jax.tree.map(np.asarray, worlds.generate(0, np.arange(NUM_WORLDS), "paper"))


@pytest.fixture(scope="module")
def jax_outcomes(batch):
    """The JAX batch (vmap of oj.rollout), float64, both modes from one compiled program."""
    with jax.enable_x64(True):
        run = jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, oj.num_steps_for(oj.Params()), planner=Orbital(), noise=Noise()),
                                  in_axes=(0, None)))
        return {orbital: jax.tree.map(np.asarray, run(batch, oj.Params(orbital=orbital)))
                for orbital in (True, False)}


@pytest.fixture(scope="module", params=[True, False], ids=["orbital", "reactive"])
def runs(request, batch):
    """(params, NumPy outcome, its stats, reference outcomes) for one activation mode."""
    params = oj.Params(orbital=request.param)
    n = oj.num_steps_for(params)
    out, stats = _strict_rollout(batch, params, n, return_stats=True)
    refs = [reference.rollout(_world(batch, i), params, n) for i in range(NUM_WORLDS)]
    return params, out, stats, refs


def _compare(out, other, i, label):
    """One world of the NumPy outcome against another implementation's; True when it reached."""
    for name in FLAGS:
        assert bool(getattr(out, name)[i]) == bool(getattr(other, name)), f"world {i}: {name} ({label})"
    if not bool(other.reached):
        return False
    assert out.time_to_target[i] == pytest.approx(float(other.time_to_target), abs=1e-12), f"world {i} ({label})"
    assert out.switches[i] == int(other.switches), f"world {i}: switches ({label})"
    assert out.time_avoiding[i] == pytest.approx(float(other.time_avoiding), abs=1e-12), f"world {i} ({label})"
    for name in ("path_length", "min_clearance", "final_distance"):
        assert getattr(out, name)[i] == pytest.approx(float(getattr(other, name)), abs=TOL), f"world {i}: {name}"
    return True


def test_outcomes_match_reference(runs):
    params, out, _, refs = runs
    reaching = sum(_compare(out, ref, i, "reference") for i, ref in enumerate(refs))
    gap = max((abs(out.path_length[i] - r.path_length) for i, r in enumerate(refs) if r.reached), default=0.0)
    print(f"\norbital={params.orbital}: outcomes equal on {NUM_WORLDS}/{NUM_WORLDS} worlds; {reaching} reach the "
          f"target and agree on every metric (largest path_length gap {gap:.1e} m)")
    assert reaching >= NUM_WORLDS // 2  # the comparison must bite on most worlds


def test_outcomes_match_jax_batch(runs, jax_outcomes):
    params, out, _, _ = runs
    other = jax_outcomes[bool(params.orbital)]
    reaching = 0
    for i in range(NUM_WORLDS):
        reaching += _compare(out, jax.tree.map(lambda a: a[i], other), i, "JAX")
    assert reaching >= NUM_WORLDS // 2
    assert np.array_equal(out.steps, other.steps)


def test_options_change_nothing_and_stats_count_live_periods(runs, batch):
    params, out, stats, _ = runs
    n = oj.num_steps_for(params)
    compact, compact_stats = _strict_rollout(batch, params, n, compact=True, return_stats=True)
    full, full_stats = _strict_rollout(batch, params, n, stop_when_done=False, return_stats=True)
    compact_full, compact_full_stats = _strict_rollout(batch, params, n, False, compact=True, return_stats=True)
    for name in OUTCOME_NAMES:
        for variant in (compact, full, compact_full):
            assert np.array_equal(getattr(variant, name), getattr(out, name), equal_nan=True), name
    live = int(out.steps.sum())  # a live world does one period per iteration, a finished one none
    assert stats == compact_stats == {"steps": int(out.steps.max()), "live_world_steps": live}
    assert full_stats == compact_full_stats == {"steps": n, "live_world_steps": live}
    assert out.path_length.dtype == np.float64 and out.steps.dtype == np.int32


def _special_worlds():
    """Singular points and exact Rule 1 ties, robot at (0, 0) heading to the target (10, 0) unless said."""
    make = oj.make_world
    return [
        make([0.0, 0.0], [10.0, 0.0], [[0.0, 0.0, 0.5]]),  # on an obstacle centre: f = 0, θ_d = θ̇_d = 0
        make([4.0, 4.0], [4.0, 4.0], [[6.0, 4.0, 0.5]]),  # on the target: reached at t = 0, L = 0
        make([0.0, 0.0], [10.0, 3.0]),  # no obstacle: padding only, clearance +inf
        # Equal D_RO − R_I (5 − 5.3): equal D_PRO too (4), the smaller D_TO (index 1) wins.
        make([0.0, 0.0], [10.0, 0.0], [[-3.0, 4.0, 4.0], [3.0, 4.0, 4.0]]),
        # Equal D_RO − R_I (3 − 3.3), D_PRO 3 for index 0 and 0 for index 1: index 1 wins.
        make([0.0, 0.0], [10.0, 0.0], [[0.0, 3.0, 2.0], [3.0, 0.0, 2.0]]),
        # Mirror images across the line: every key ties, the lowest index (0) wins.
        make([0.0, 0.0], [10.0, 0.0], [[3.0, -4.0, 4.0], [3.0, 4.0, 4.0]]),
    ]


@pytest.mark.parametrize("orbital", [True, False], ids=["orbital", "reactive"])
def test_singular_points_and_rule1_ties(orbital):
    params = oj.Params(orbital=orbital)
    specials = _special_worlds()
    batch = oj.stack_worlds(specials, num_slots=3)
    for n in (1, 400):
        out = _strict_rollout(batch, params, n)
        # NaN only for the time of an event that did not happen; +inf only for a clearance with no obstacle
        assert not badly_formed(out, infinite_clearance=True), badly_formed(out, infinite_clearance=True)
        for i, world in enumerate(specials):
            ref = reference.rollout(world, params, n)
            for name in OUTCOME_NAMES:
                want = getattr(ref, name)
                if isinstance(want, bool):
                    assert bool(getattr(out, name)[i]) == want, f"world {i}, {n} steps: {name}"
                else:  # short, non-chaotic runs: every metric agrees
                    assert getattr(out, name)[i] == pytest.approx(want, rel=1e-9, abs=1e-9, nan_ok=True), \
                        f"world {i}: {name}"
    assert np.isposinf(out.min_clearance[2]) and out.reached[1] and out.steps[1] == 0


READINGS = [m for m in MODES if m.endswith(("-rule2-overlap", "-free-attraction", "-constant-avoidance"))]


@pytest.mark.parametrize("mode", READINGS)
def test_readings_match_reference(batch, mode):
    """The survey modes of the paper's readings that are switches (`rule2_overlap`, `attraction_saturated`,
    `avoidance_constant_speed`; docs/method.md steps 5 and 9), on 8 worlds, against the reference."""
    params = oj.Params().replace(**MODES[mode])
    n = oj.num_steps_for(params)
    few = jax.tree.map(lambda a: a[:8], batch)
    out = _strict_rollout(few, params, n)
    reaching = sum(_compare(out, reference.rollout(_world(few, i), params, n), i, mode) for i in range(8))
    print(f"\n{mode}: outcomes equal on 8/8 worlds, {reaching} reach the target and agree on every metric")
    assert reaching >= 2  # compared on every metric; the others on their outcome


def test_float32_follows_the_worlds_dtype(batch):
    batch32 = jax.tree.map(lambda a: a.astype(np.float32) if a.dtype == np.float64 else a, batch)
    out32 = _strict_rollout(batch32, oj.Params(), 2000)
    out64 = numpy_baseline.rollout(batch, oj.Params(), 2000)
    for name in OUTCOME_NAMES:
        value = getattr(out32, name)
        if np.issubdtype(value.dtype, np.floating):
            assert value.dtype == np.float32, name
    same = (out32.reached == out64.reached) & (out32.collided == out64.collided)
    assert same.mean() >= 0.9


def test_rejects_a_parameter_sweep(batch):
    with pytest.raises(ValueError, match="one configuration"):
        numpy_baseline.rollout(batch, oj.Params(k_p=np.array([10.0, 15.0])), 10)
