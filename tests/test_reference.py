"""The compiled, vmapped JAX rollout against the plain-Python reference (orbital_jax.reference).

Two checks, both in float64 on random 25-obstacle worlds of the `paper` family, in both activation modes:
- free running: each implementation runs on its own; outcomes equal everywhere, decisions equal at every
  period and poses within 1e-8 on every world where the robot reaches the target. A world that ends
  trapped is chaotic (the robot spins between two obstacles for minutes and 1e-16 differences grow); it is
  compared until its poses first differ by 1e-8 and its outcome must still agree. A decision that differs
  must sit at a near-tie (a decision quantity within 1e-6 of its threshold), which is reported;
- shadowing: every recorded period of every world is replayed by `reference.period` from the JAX state,
  which must give the same decisions and the next pose within 1e-10, chaotic worlds included.
"""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax import reference, worlds

NUM_WORLDS = 64
POSE_TOL = 1e-8
STEP_TOL = 1e-10
TIE_TOL = 1e-6
DECISIONS = ("avoid", "obstacle", "direction")


def _batched(params, num_steps):
    return jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, num_steps, record=True), in_axes=(0, None)))


@pytest.fixture(scope="module", params=[True, False], ids=["orbital", "reactive"])
def runs(request):
    """(params, worlds as numpy, JAX outcome, JAX trajectory) for one activation mode, float64."""
    with jax.enable_x64(True):
        params = oj.Params(orbital=request.param)
        n = oj.num_steps_for(params)
        batch = worlds.generate(0, np.arange(NUM_WORLDS), "paper")
        out, traj = _batched(params, n)(batch, params)
        host = jax.tree.map(np.asarray, (batch, out, traj))
    return (params, n) + host


def _world(batch, i):
    return jax.tree.map(lambda a: a[i], batch)


def _margins(state, scene, params):
    """Distance of every decision quantity to its threshold at a reference state (for near-ties)."""
    p, target = state.pose[:2], scene.target
    margins = []
    perceived = {}
    for i, cx, cy, ro in scene.obstacles:
        q = reference.perceive(p, (cx, cy, ro), target, params)
        perceived[i] = (q, (cx, cy))
        margins.append(abs((q.d_seg if params.orbital else q.d_ro) - q.r_infl))
    candidates = {i: q for i, (q, _) in perceived.items() if reference.constrained(q, params)}
    if candidates:
        ranked = sorted(q.d_ro - q.r_infl for q in candidates.values())
        if len(ranked) > 1:
            margins.append(ranked[1] - ranked[0])
        k = reference.rule1(candidates, params)
        x_o, y_o = reference.obstacle_frame(p, perceived[k][1], target)
        margins += [abs(x_o), abs(y_o)]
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


def test_free_running_agrees_with_reference(runs):
    params, n, batch, out, traj = runs
    agreeing, chaotic, ties = 0, [], []
    for i in range(NUM_WORLDS):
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
    print(f"\n{agreeing}/{NUM_WORLDS} worlds agree at every period; chaotic trapped runs (world, period "
          f"where poses first differ by {POSE_TOL}): {chaotic}; near-ties: {ties}")
    assert agreeing >= 50


def test_every_period_shadows_reference(runs):
    params, n, batch, out, traj = runs
    ref_params = reference.read_params(params)
    for i in range(NUM_WORLDS):
        scene = reference.read_world(_world(batch, i))
        jt = jax.tree.map(lambda a: a[i], traj)
        live = int(out.steps[i])
        for t in range(live):
            state = _reference_state_at(jt, t, ref_params)
            new, row = reference.period(state, scene, ref_params)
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


def test_float32_outcomes_match_reference_on_nearly_all_worlds(runs):
    """float32 (the default) against the float64 reference: same reached/collided on ≥ 90 % of worlds."""
    params, n, batch, out64, _ = runs
    batch32 = jax.tree.map(lambda a: a.astype(np.float32) if a.dtype == np.float64 else a, batch)
    out32 = jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, n), in_axes=(0, None)))(batch32, params)
    same = (np.asarray(out32.reached) == out64.reached) & (np.asarray(out32.collided) == out64.collided)
    print(f"\nfloat32 vs float64 outcome agreement: {same.mean():.1%} of {NUM_WORLDS} worlds")
    assert same.mean() >= 0.9
