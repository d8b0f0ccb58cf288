"""The paper's qualitative results on the figure worlds of orbital_jax.worlds.scenarios (default Params unless
said). All five worlds are padded to one slot count and run as one batch by one compiled program; each
configuration of Params is a new value of the same traced argument, not a recompilation (padding does not
change a run: tests/test_invariants.py checks it)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from outputs import badly_formed

import orbital_jax as oj
from orbital_jax.planners.orbital import Orbital
from orbital_jax.sim.noise import Noise
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import scenarios

P = oj.Params()
N = oj.num_steps_for(P)  # 2000 periods: t_max = 200 s at dt = 0.1 s
NAMES = tuple(scenarios.SCENARIOS)
CONFIGS = {
    "orbital": P,
    "reactive": P.replace(orbital=False),
    "orbital_no_rule2": P.replace(rule2=False),
    "reactive_no_rule3": P.replace(orbital=False, rule3=False),
}

_run = jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, N, planner=Orbital(), noise=Noise()), in_axes=(0, None)))
_run_plus = jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, N, planner=Orbital(True), noise=Noise()), in_axes=(0, None)))


@pytest.fixture(scope="module")
def outcomes():
    """{config: {scenario: Outcome of numpy scalars}}."""
    batch = oj.stack_worlds([scenarios.SCENARIOS[name]() for name in NAMES])
    result = {}
    for label, params in CONFIGS.items():
        out = jax.tree.map(np.asarray, _run(batch, params))
        result[label] = {name: jax.tree.map(lambda x, i=i: x[i], out) for i, name in enumerate(NAMES)}
    return result


def test_fig7_rule2_gets_through_the_notch(outcomes):
    without, with_ = outcomes["orbital_no_rule2"]["fig7"], outcomes["orbital"]["fig7"]
    # measured: without Rule 2 not reached after 200 s (it also ends up colliding in the notch,
    # min clearance ≈ −0.62 m, 5.7 m from the target); with Rule 2 reached at 54.3 s, no collision
    assert not without.reached, without
    assert without.final_distance > 1.0
    assert with_.reached and not with_.collided, with_


def test_fig8_u_shape_is_passed(outcomes):
    out = outcomes["orbital"]["fig8"]
    assert out.reached and not out.collided, (
        f"fig8 orbital: reached={out.reached} collided={out.collided} final distance "
        f"{out.final_distance:.2f} m, switches {out.switches}, time avoiding {out.time_avoiding:.1f} s")


def test_fig9_rule3_removes_oscillations(outcomes):
    on = outcomes["reactive"]["fig9"]
    off = outcomes["reactive_no_rule3"]["fig9"]
    # measured: 14 switches without Rule 3, 2 with it (reactive mode; both reach the target)
    assert on.reached and off.reached
    assert on.switches >= 1  # it does avoid the obstacle, so the ratio is not 3 × 0
    assert off.switches >= 3 * on.switches, (off.switches, on.switches)


def test_fig3_orbital_is_faster(outcomes):
    orb, rea = outcomes["orbital"]["fig3"], outcomes["reactive"]["fig3"]
    assert orb.reached and rea.reached
    assert orb.time_to_target < rea.time_to_target, (orb.time_to_target, rea.time_to_target)


def test_fig11_reaches_in_both_modes(outcomes):
    for label in ("orbital", "reactive"):
        out = outcomes[label]["fig11"]
        assert out.reached and not out.collided, (label, out)
        assert out.final_distance <= 0.2 + 1e-6


@pytest.mark.parametrize("label", sorted(CONFIGS))
def test_every_scenario_output_is_finite(outcomes, label):
    for name in NAMES:
        out = outcomes[label][name]
        assert not badly_formed(out), (label, name, badly_formed(out))
        assert out.steps > 0
        # a run that did not reach the target used all its periods
        assert out.reached or out.steps == N


# ---------------------------------------------------------------------------------------------------------
# The hand-made traps (scenarios.TRAPS) under orbital-plus (docs/method.md, "Beyond the paper"), in the
# program of `_run_plus`, the figure worlds' with the mechanisms compiled in (the traps padded to their slot
# count).

TRAP_MODES = ("orbital", "reactive", "orbital-plus", "reactive-plus")


@pytest.fixture(scope="module")
def traps():
    """{mode: {trap: Outcome}} for the TRAP_MODES."""
    slots = max(make().num_slots for make in scenarios.SCENARIOS.values())
    batch = oj.stack_worlds([make() for make in scenarios.TRAPS.values()], num_slots=slots)
    result = {}
    for mode in TRAP_MODES:
        out = jax.tree.map(np.asarray, _run_plus(batch, P.replace(**MODES[mode])))
        result[mode] = {name: jax.tree.map(lambda x, i=i: x[i], out) for i, name in enumerate(scenarios.TRAPS)}
    return result


@pytest.mark.parametrize("mode", ["orbital-plus", "reactive-plus"])
def test_plus_modes_pass_every_trap_without_touching(traps, mode):
    for name, out in traps[mode].items():
        assert out.reached and not out.collided, (mode, name, out)
        assert out.min_clearance > 0, (mode, name, out.min_clearance)


def test_deep_u_traps_the_paper_modes_and_not_orbital_plus(traps):
    # measured: orbital and reactive not reached in 200 s; orbital-plus reached at 74.5 s
    for mode in ("orbital", "reactive"):
        assert not traps[mode]["deep-u"].reached, mode
    assert traps["orbital-plus"]["deep-u"].reached


def test_wall_gap_is_crossed_through_its_gap_by_orbital_plus(traps):
    # measured: orbital goes over the top of the wall (94.4 s, path 31.5 m); orbital-plus through the gap
    # near its lower end (73.1 s, 22.0 m)
    plus, paper = traps["orbital-plus"]["wall-gap"], traps["orbital"]["wall-gap"]
    assert plus.reached and paper.reached
    assert plus.time_to_target < paper.time_to_target
    # the polygon start → (11, 31) above the wall's top → target is already 26.3 m; through the gap
    # (y between 11.2 and 14.4 at x = 12) the polygon is 19.7 m
    assert plus.path_length < 26.3 < paper.path_length, (plus.path_length, paper.path_length)
