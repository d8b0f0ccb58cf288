"""The compiled, vmapped JAX rollout against the plain-Python reference (orbital_jax.reference).

Two checks, both in float64 on random 25-obstacle worlds of the `paper` family, in both activation modes:
- free running: each implementation runs on its own; outcomes equal everywhere, decisions equal at every
  period and poses within 1e-8 on every world where the robot reaches the target. A world that ends
  trapped is chaotic (the robot spins between two obstacles for minutes and 1e-16 differences grow); it is
  compared until its poses first differ by 1e-8 and its outcome must still agree. A decision that differs
  must sit at a near-tie (a decision quantity within 1e-6 of its threshold), which is reported;
- shadowing: every recorded period of every world is replayed by `reference.engine.period` from the JAX state,
  which must give the same decisions and the next pose within 1e-10, chaotic worlds included.
The three readings of the paper that are switches (`rule2_overlap`, `attraction_saturated`,
`avoidance_constant_speed`) get both checks in each of their survey modes, on a few paper worlds and on
hand-made worlds where each reading shows (the one compiled program of this module), and a test each of
what the reading changes.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax.method.control import CLOCKWISE, COUNTER_CLOCKWISE
from orbital_jax.planners.orbital import Orbital
from orbital_jax.reference import engine as reference
from orbital_jax.reference import laws
from orbital_jax.sim.noise import Noise
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import scenarios

NUM_WORLDS = 64
POSE_TOL = 1e-8
STEP_TOL = 1e-10
TIE_TOL = 1e-6
DECISIONS = ("avoid", "obstacle", "direction")


@functools.cache
def _batched(num_steps, extended=False):
    """The recorded rollout vmapped over rows of (world, params), compiled once (and once more with the
    orbital-plus mechanisms, `extended`): every fixture of this module runs NUM_WORLDS rows of 25-slot
    float64 worlds through it."""
    return jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, num_steps, record=True, planner=Orbital(extended), noise=Noise())))


def _rows(params_per_row):
    """Params with a leading axis, one configuration per row."""
    return jax.tree.map(lambda *leaves: np.stack(leaves), *params_per_row)


@pytest.fixture(scope="module", params=[True, False], ids=["orbital", "reactive"])
def runs(request):
    """(params, worlds as numpy, JAX outcome, JAX trajectory) for one activation mode, float64."""
    with jax.enable_x64(True):
        params = oj.Params(orbital=request.param)
        n = oj.num_steps_for(params)
        batch = worlds.generate(0, np.arange(NUM_WORLDS), "paper")
        out, traj = _batched(n)(batch, _rows([params] * NUM_WORLDS))
        host = jax.tree.map(np.asarray, (batch, out, traj))
    return (params, n) + host


def _world(batch, i):
    return jax.tree.map(lambda a: a[i], batch)


def _margins(state, scene, params):
    """Distance of every decision quantity of the paper's steps to its threshold at a reference state (for
    near-ties), with the plus modes' margins and ξ."""
    p, target = state.pose[:2], scene.target
    margins = []
    perceived = {}
    margin, xi = laws.orbit_margins(reference.geometry(scene, params), params)
    for i, cx, cy, ro in scene.obstacles:
        q = laws.perceive(p, (cx, cy, ro), target, params, margin[i])
        perceived[i] = (q, (cx, cy))
        margins.append(abs((q.d_seg if params.orbital else q.d_ro) - q.r_infl))
    candidates = {i: q for i, (q, _) in perceived.items() if laws.constrained(q, params)}
    if candidates:
        ranked = sorted(q.d_ro - q.r_infl for q in candidates.values())
        if len(ranked) > 1:
            margins.append(ranked[1] - ranked[0])
        k = laws.rule1(candidates, params, xi)
        x_o, y_o = laws.obstacle_frame(p, perceived[k][1], target)
        margins += [abs(x_o), abs(y_o)]
        if params.rule2_overlap and state.avoiding and state.obstacle != k:
            (q_k, c_k), (q_prev, c_prev) = perceived[k], perceived[state.obstacle]
            margins.append(abs(math.dist(c_k, c_prev) - q_k.r_infl - q_prev.r_infl))
    reach = abs(math.dist(p, target) - scene.target_radius)
    return min(margins + [reach])


def _reference_state_at(traj, t, params):
    """The reference State equivalent to the JAX state at the start of period t (decisions of t − 1)."""
    prev = t - 1
    return reference.State(
        pose=tuple(float(v) for v in traj.pose[t]),
        t=t,
        avoiding=bool(traj.avoid[prev]) if t else False,
        obstacle=int(traj.obstacle[prev]) if t else -1,
        direction=int(traj.direction[prev]) if t else 0,
        rc=float(traj.rc[prev]) if t else 0.0,
        w_prev=float(traj.w[prev]) if t else 0.0,
    )


def _free_running(params, n, batch, out, traj):
    """Free-running comparison of every world of the batch (module docstring); returns the number of worlds
    that agree at every period, the chaotic ones and the near-ties."""
    agreeing, chaotic, ties = 0, [], []
    for i in range(len(out.reached)):
        ref_out, ref_traj = reference.rollout(_world(batch, i), params, n, record=True)
        for name in ("reached", "collided", "timed_out"):
            assert bool(getattr(out, name)[i]) == getattr(ref_out, name), f"world {i}: {name} differs"
        jt = jax.tree.map(lambda a: a[i], traj)
        pose_gap = np.abs(jt.pose - ref_traj.pose).max(axis=1)
        differs = pose_gap > POSE_TOL
        for name in DECISIONS:
            differs |= getattr(jt, name) != getattr(ref_traj, name)
        if not differs.any():
            agreeing += 1
            assert out.time_to_target[i] == pytest.approx(ref_out.time_to_target, abs=1e-9, nan_ok=True)
            assert out.path_length[i] == pytest.approx(ref_out.path_length, rel=1e-9)
            assert out.switches[i] == ref_out.switches
            continue
        t = int(np.argmax(differs))
        decisions_equal = all(getattr(jt, d)[t] == getattr(ref_traj, d)[t] for d in DECISIONS)
        if decisions_equal and not ref_out.reached:
            chaotic.append((i, t))  # poses drifted apart first: a trapped, chaotic run
            continue
        scene = reference.read_world(_world(batch, i))
        margin = _margins(_reference_state_at(ref_traj, t, params), scene, reference.read_params(params))
        assert margin < TIE_TOL, f"world {i}: decisions differ at period {t} with no near-tie ({margin:.2e})"
        ties.append((i, t, margin))
    return agreeing, chaotic, ties


def _shadows(params, n, batch, out, traj):
    """Every live period of every world replayed by `reference.engine.period` from the JAX state (module docstring)."""
    ref_params = reference.read_params(params)
    for i in range(len(out.reached)):
        scene = reference.read_world(_world(batch, i))
        geometry = reference.geometry(scene, ref_params)
        jt = jax.tree.map(lambda a: a[i], traj)
        live = int(out.steps[i])
        for t in range(live):
            state = _reference_state_at(jt, t, ref_params)
            new, row = reference.period(state, scene, ref_params, geometry)
            same = (row.avoid, row.obstacle, row.direction) == (jt.avoid[t], jt.obstacle[t], jt.direction[t])
            if not same:
                margin = _margins(state, scene, ref_params)
                assert margin < TIE_TOL, f"world {i} period {t}: decisions differ, no near-tie ({margin:.2e})"
                continue
            nxt = jt.pose[t + 1] if t + 1 < n else None
            if nxt is not None:
                assert np.abs(np.array(new.pose) - nxt).max() < STEP_TOL, f"world {i} period {t}"
            assert row.rc == pytest.approx(float(jt.rc[t]), abs=STEP_TOL)
            assert row.w == pytest.approx(float(jt.w[t]), abs=1e-8)


def test_free_running_agrees_with_reference(runs):
    agreeing, chaotic, ties = _free_running(*runs)
    print(f"\n{agreeing}/{NUM_WORLDS} worlds agree at every period; chaotic trapped runs (world, period "
          f"where poses first differ by {POSE_TOL}): {chaotic}; near-ties: {ties}")
    assert agreeing >= 50


def test_every_period_shadows_reference(runs):
    _shadows(*runs)


def test_float32_outcomes_match_reference_on_nearly_all_worlds(runs):
    """float32 (the default) against the float64 reference: same reached/collided on ≥ 90 % of worlds."""
    params, n, batch, out64, _ = runs
    batch32 = jax.tree.map(lambda a: a.astype(np.float32) if a.dtype == np.float64 else a, batch)
    run32 = jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, n, planner=Orbital(), noise=Noise()), in_axes=(0, None)))
    out32 = run32(batch32, params)
    same = (np.asarray(out32.reached) == out64.reached) & (np.asarray(out32.collided) == out64.collided)
    print(f"\nfloat32 vs float64 outcome agreement: {same.mean():.1%} of {NUM_WORLDS} worlds")
    assert same.mean() >= 0.9


# --------------------------------------------------------------------------------------------------
# The readings of the paper that are switches: their survey modes against the reference, and what each
# one changes (docs/method.md steps 5 and 9), in float64
# --------------------------------------------------------------------------------------------------

READINGS = ("orbital-rule2-overlap", "reactive-rule2-overlap", "orbital-free-attraction",
            "reactive-free-attraction", "orbital-constant-avoidance", "reactive-constant-avoidance")
READING_WORLDS = 5  # paper worlds, followed by the HAND_MADE ones
HAND_MADE = {  # obstacles (x, y, R_O); the robot starts at (0, 0) facing the target (20, 0)
    # It passes A (index 0) above, clockwise, and avoidance goes on to B, above the line, whose circle of
    # influence stands apart from A's: |c_A − c_B| = 6.5 > R_I,A + R_I,B = 4.2.
    "apart": [[5.0, -0.5, 0.8], [11.0, 2.0, 0.8]],
    # The same with B nearer: the circles overlap (|c_A − c_B| = 4.03 < 4.2).
    "overlapping": [[5.0, -0.5, 0.8], [8.5, 1.5, 0.8]],
    "open": [],  # no obstacle: 20 m of attraction alone
}
READING_MODES = ("orbital", "reactive") + READINGS  # 8 modes × 8 worlds: the NUM_WORLDS rows of `_batched`


@pytest.fixture(scope="module")
def readings():
    """{mode: (params, n, worlds, JAX outcome, JAX trajectory)} for every READING_MODES mode, on
    READING_WORLDS paper worlds and the HAND_MADE worlds, in the compiled program of `runs`."""
    configs = [oj.Params().replace(**MODES[m]) for m in READING_MODES]
    with jax.enable_x64(True):
        n = oj.num_steps_for(oj.Params())
        paper = jax.tree.map(np.asarray, worlds.generate(0, np.arange(READING_WORLDS), "paper"))
        hand = oj.stack_worlds([oj.make_world([0.0, 0.0], [20.0, 0.0], obstacles) for obstacles in HAND_MADE.values()],
                               num_slots=paper.num_slots)
        batch = jax.tree.map(lambda a, b: np.concatenate([a, b]), paper, hand)
        size = len(batch.heading)
        tiled = jax.tree.map(lambda a: np.concatenate([a] * len(configs)), batch)
        out, traj = jax.tree.map(np.asarray, _batched(n)(tiled, _rows([c for c in configs for _ in range(size)])))
    return {m: (configs[j], n, batch) + jax.tree.map(lambda a: a[j * size:(j + 1) * size], (out, traj))
            for j, m in enumerate(READING_MODES)}


def _hand_made(readings, mode, name):
    """The JAX trajectory of one HAND_MADE world in one mode."""
    _, _, _, _, traj = readings[mode]
    return jax.tree.map(lambda a: a[READING_WORLDS + list(HAND_MADE).index(name)], traj)


@pytest.mark.parametrize("mode", READINGS)
def test_reading_agrees_with_reference(readings, mode):
    """Free running and shadowing (module docstring) in each mode of the readings."""
    agreeing, chaotic, ties = _free_running(*readings[mode])
    total = len(readings[mode][3].reached)
    print(f"\n{mode}: {agreeing}/{total} worlds agree at every period; chaotic: {chaotic}; near-ties: {ties}")
    assert agreeing >= total - 3
    _shadows(*readings[mode])


def _change_of_obstacle(traj):
    """The first period whose avoided obstacle differs from the previous period's, avoidance staying on."""
    changes = np.flatnonzero(traj.avoid[1:] & traj.avoid[:-1] & (traj.obstacle[1:] != traj.obstacle[:-1])) + 1
    assert changes.size, "no change of obstacle while avoiding"
    return int(changes[0])


def test_rule2_overlap_chooses_afresh_only_between_circles_that_do_not_overlap(readings):
    """`apart`: Rule 2 read literally keeps the clockwise cycle of A on to B and goes round B above, the long
    way; with rule2_overlap B's own side decides (counter-clockwise) and the robot passes below it.
    `overlapping`: the direction is kept either way, and the run is the default's."""
    default, overlap = (_hand_made(readings, m, "apart") for m in ("orbital", "orbital-rule2-overlap"))
    t = _change_of_obstacle(overlap)
    assert t == _change_of_obstacle(default)
    assert (overlap.obstacle[t - 1], overlap.obstacle[t]) == (0, 1)
    assert overlap.direction[t - 1] == default.direction[t - 1] == default.direction[t] == CLOCKWISE
    assert overlap.direction[t] == COUNTER_CLOCKWISE
    for traj, below in ((default, False), (overlap, True)):
        live = traj.pose[traj.alive]
        beside_b = live[np.abs(live[:, 0] - 11.0) < 0.2, 1]
        assert beside_b.size and np.all((beside_b < 2.0) == below)
    default, overlap = (_hand_made(readings, m, "overlapping") for m in ("orbital", "orbital-rule2-overlap"))
    t = _change_of_obstacle(overlap)
    assert (overlap.obstacle[t - 1], overlap.obstacle[t]) == (0, 1)
    assert overlap.direction[t - 1] == overlap.direction[t] == CLOCKWISE
    np.testing.assert_array_equal(overlap.pose, default.pose)


def test_free_attraction_exceeds_v_max_far_from_the_target(readings):
    """Without attraction_saturated the attraction law runs at v = −K cos θ·e ≈ K·d (1.99 m/s 20 m from the
    target), |w| still within w_max; with it (every other mode) |v| never exceeds v_max."""
    for mode in ("orbital-free-attraction", "reactive-free-attraction"):
        params = readings[mode][0]
        traj = _hand_made(readings, mode, "open")
        assert traj.v[0] == pytest.approx(params.k * (20.0 - params.l1), rel=1e-12)
        assert traj.v.max() > 3 * params.v_max
        assert np.all(np.abs(traj.w) <= params.w_max * (1 + 1e-15))
    for mode, (params, _, _, _, traj) in readings.items():
        if "free-attraction" not in mode:
            assert np.all(np.abs(traj.v) <= params.v_max * (1 + 1e-15)), mode


def test_constant_avoidance_keeps_v_at_speed_while_avoiding(readings):
    """With avoidance_constant_speed the avoidance law's v stays at speed (= v_max) however hard the robot
    turns, |w| clipped to w_max; the default's common factor slows it in hard turns."""
    for mode, default in (("orbital-constant-avoidance", "orbital"), ("reactive-constant-avoidance", "reactive")):
        params, _, _, _, traj = readings[mode]
        avoiding = traj.alive & traj.avoid
        assert avoiding.any()
        assert np.all(traj.v[avoiding] == params.speed), mode
        assert np.all(np.abs(traj.w[traj.alive]) <= params.w_max * (1 + 1e-15))
        assert np.all(np.abs(traj.v[traj.alive]) <= params.v_max)
        _, _, _, _, slowed = readings[default]
        assert np.any(slowed.v[slowed.alive & slowed.avoid] < 0.5 * params.speed), default


# --------------------------------------------------------------------------------------------------
# orbital-plus (docs/method.md, "Beyond the paper"): the plus modes and two of their ablations against
# the reference, on paper worlds and the hand-made traps; and the clearance its safe tracking guarantees,
# on crowded families (`_batched` with the mechanisms compiled in: this module's second program)
# --------------------------------------------------------------------------------------------------

PLUS_CONFIGS = {  # the plus modes, one ablation, and tangent orbits under the overlap reading of Rule 2
    "orbital-plus": MODES["orbital-plus"], "reactive-plus": MODES["reactive-plus"],
    "orbital-plus-no-tangent-approach": MODES["orbital-plus-no-tangent-approach"],
    "orbital-plus-no-group-rule2 rule2_overlap": {**MODES["orbital-plus-no-group-rule2"], "rule2_overlap": True},
}
PLUS_MODES = tuple(PLUS_CONFIGS)
PLUS_PAPER_WORLDS = 13  # followed by the three traps: 16 worlds × 4 modes, the NUM_WORLDS rows of `_batched`


@pytest.fixture(scope="module")
def plus_runs():
    """{mode: (params, n, worlds, JAX outcome, JAX trajectory)} for the PLUS_MODES, float64."""
    configs = [oj.Params().replace(**PLUS_CONFIGS[m]) for m in PLUS_MODES]
    with jax.enable_x64(True):
        n = oj.num_steps_for(oj.Params())
        paper = jax.tree.map(np.asarray, worlds.generate(0, np.arange(PLUS_PAPER_WORLDS), "paper"))
        traps = oj.stack_worlds([make() for make in scenarios.TRAPS.values()], num_slots=paper.num_slots)
        batch = jax.tree.map(lambda a, b: np.concatenate([a, b]), paper, traps)
        size = len(batch.heading)
        tiled = jax.tree.map(lambda a: np.concatenate([a] * len(configs)), batch)
        out, traj = jax.tree.map(np.asarray, _batched(n, True)(tiled, _rows([c for c in configs for _ in range(size)])))
    return {m: (configs[j], n, batch) + jax.tree.map(lambda a: a[j * size:(j + 1) * size], (out, traj))
            for j, m in enumerate(PLUS_MODES)}


@pytest.mark.parametrize("mode", PLUS_MODES)
def test_plus_mode_agrees_with_reference(plus_runs, mode):
    """Free running: same outcomes and decisions at every period, poses within 1e-6 (the tangent approach's
    arcsine and the compiled step's square roots round differently, and 1e-16 grows to 1e-8 over a
    thousand periods); shadowing as in the paper's modes (next pose within 1e-10)."""
    params, n, batch, out, traj = plus_runs[mode]
    for i in range(len(out.reached)):
        ref_out, ref_traj = reference.rollout(_world(batch, i), params, n, record=True)
        for name in ("reached", "collided", "timed_out", "steps", "switches"):
            assert getattr(out, name)[i] == getattr(ref_out, name), f"{mode} world {i}: {name} differs"
        jt = jax.tree.map(lambda a: a[i], traj)
        for name in DECISIONS:
            np.testing.assert_array_equal(getattr(jt, name), getattr(ref_traj, name), err_msg=f"{mode} world {i}")
        assert np.abs(jt.pose - ref_traj.pose).max() < 1e-6, f"{mode} world {i}"
    _shadows(*plus_runs[mode])


def test_safe_tracking_keeps_every_obstacle_out(plus_runs):
    """By construction (step 9b): no pose of a plus mode ever enters an obstacle; |w| within w_max."""
    for mode, (params, _, _, out, traj) in plus_runs.items():
        assert not out.collided.any(), mode
        assert np.all(out.min_clearance >= 0.0), (mode, out.min_clearance.min())
        assert np.all(np.abs(traj.w[traj.alive]) <= params.w_max * (1 + 1e-15)), mode


@pytest.fixture(scope="module")
def crowded():
    """orbital-plus outcomes on 32 dense (15 × 1.6 obstacles) and 32 u-trap worlds (float64): the families
    where the paper's modes collide most."""
    params = oj.Params().replace(**MODES["orbital-plus"])
    with jax.enable_x64(True):
        n = oj.num_steps_for(params)
        dense = jax.tree.map(np.asarray, worlds.generate(1, np.arange(32), "dense", 15))  # 24 slots
        dense = dataclasses.replace(dense, obstacles=np.pad(dense.obstacles, ((0, 0), (0, 1), (0, 0))),
                                    valid=np.pad(dense.valid, ((0, 0), (0, 1))))  # the 25 slots of `_batched`
        trap = jax.tree.map(np.asarray, worlds.generate(1, np.arange(32), "u-trap", 25))
        batch = jax.tree.map(lambda a, b: np.concatenate([a, b]), dense, trap)
        out = jax.tree.map(np.asarray, _batched(n, True)(batch, _rows([params] * 64))[0])
    return out


def test_safe_tracking_keeps_every_obstacle_out_in_crowded_worlds(crowded):
    assert not crowded.collided.any()
    assert np.all(crowded.min_clearance >= 0.0), crowded.min_clearance.min()
