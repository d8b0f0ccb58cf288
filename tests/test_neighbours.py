"""Candidate lists (`neighbours`): the survey on lists gives the full pass's outcomes bit for bit (float64,
every family, moving obstacles too), a list that overflows or a run that outruns its skin is detected
and recomputed, and the pieces (compaction, index maps) agree with plain NumPy."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from orbital_jax import Params, make_world, stack_worlds
from orbital_jax.core.tree import pad_slots
from orbital_jax.method import perception, selection
from orbital_jax.survey import engine as survey
from orbital_jax.survey import neighbours
from orbital_jax.worlds import families as worlds

SIZE, OBSTACLES = 24.0, 56  # the paper's density (25 in 16²) in a larger square: lists pay here
FAMILIES = {"paper": {}, "sparse": {}, "dense": {}, "u-trap": {}, "paper, moving": {"obstacle_speed": 0.1}}
PER_FAMILY = 100  # worlds of each family (50 of the moving one)
MODES = ["orbital", "orbital-rule1-centre", "reactive"]


def _family_worlds(params: Params):
    """PER_FAMILY worlds of every standing family, as one batch padded to one slot count (no `Motion`: the
    path of static worlds), and PER_FAMILY // 2 of the moving one."""
    standing, moving = [], None
    for name, changes in FAMILIES.items():
        family = worlds.make_family(name.split(",")[0], obstacles=OBSTACLES, size=SIZE, **changes)
        count = PER_FAMILY if "moving" not in name else PER_FAMILY // 2
        batch = jax.tree.map(np.asarray, worlds.generate(7, np.arange(count), family, params=params))
        if batch.motion is None:
            standing.append(batch)
        else:
            moving = batch
    slots = max(b.obstacles.shape[1] for b in standing)
    return jax.tree.map(lambda *a: np.concatenate(a), *[pad_slots(b, slots) for b in standing]), moving


def _outcomes_equal(a: dict, b: dict) -> list[str]:
    return [n for n in a if n != "list_overflow" and not np.array_equal(a[n], b[n], equal_nan=True)]


@pytest.fixture(scope="module")
def compared():
    """Full pass and lists on the same worlds, float64, 60 s of each run (600 periods), standing and
    moving: the orbital runs (Rule 1 by the edge of the circle of influence, and by its centre) on two
    tiers of lists, the reactive ones on one."""
    with jax.enable_x64(True):
        params = Params().replace(t_max=60.0)
        configs = survey.make_configs(params, MODES)
        # orbital on two tiers (40 obstacles every 32 periods, 24 of those every 16), reactive on one
        tiers = {True: neighbours.Tiers((40, 24), (32, 16)), False: 24}
        runs = []
        for batch in _family_worlds(params):
            kw = dict(chunk=len(batch.start), dtype=np.float64, progress=False, slots=128, min_slots=None)
            runs.append((survey.run(survey.slicer(batch), len(batch.start), configs, **kw),
                         survey.run(survey.slicer(batch), len(batch.start), configs, lists=tiers, **kw)))
        return runs


def test_lists_give_the_full_pass_outcomes_bit_for_bit_on_every_family(compared):
    for full, listed in compared:
        assert _outcomes_equal(full, listed) == []
        # the lists did the work: few jobs fell back to the full pass
        assert listed["list_overflow"].mean() < 0.05


def test_the_compared_runs_avoid_obstacles(compared):
    (standing, _), (moving, _) = compared
    per_family = np.split(standing["time_avoiding"] > 0, np.cumsum([PER_FAMILY] * (len(FAMILIES) - 2)), axis=1)
    per_family.append(moving["time_avoiding"] > 0)
    assert all(avoided.mean() > 0.9 for avoided in per_family)  # nearly every run of each family avoided


@pytest.mark.parametrize("lists, outer", [(6, None), (neighbours.Tiers((6, 6), (32, 16)), None),
                                          (neighbours.Tiers((40, 6), (32, 16)), 40)],
                         ids=["one tier", "two tiers", "the inner tier only"])
def test_an_overflowing_list_and_an_outrun_skin_are_caught_and_recomputed(lists, outer):
    """A wall of 30 obstacles across the way (and 30 far ones) does not fit a 6-obstacle list (overflow,
    on one tier, on both, or on the inner of two only: an outer tier of `outer` obstacles alone holds the
    wall); the free attraction runs at K·d ≈ 1.7 m/s, beyond v_max, farther than its skin in a block
    (stale). Both are flagged in list_overflow and give the full pass's outcomes."""
    with jax.enable_x64(True):
        wall = [[18.0 + 0.9 * np.cos(a), 18.0 + 0.9 * np.sin(a), 0.4] for a in np.linspace(0, np.pi, 30)]
        far = [[40.0 + 2.0 * i, 5.0, 0.5] for i in range(30)]
        farther = [[40.0 + 2.0 * i, 60.0, 0.5] for i in range(30)]
        scenes = stack_worlds([make_world((11.0, 11.0), (25.0, 25.0), wall + far),
                               make_world((11.0, 11.0), (25.0, 25.0), far + farther)])
        params = Params().replace(t_max=40.0)
        configs = survey.make_configs(params, ["orbital", "reactive", "orbital-free-attraction"])
        kw = dict(chunk=2, dtype=np.float64, progress=False, slots=8, min_slots=None)
        full = survey.run(survey.slicer(scenes), 2, configs, **kw)
        listed = survey.run(survey.slicer(scenes), 2, configs, lists={True: lists, False: lists}, **kw)
        if outer is not None:  # the outer tier alone fails only the free attraction (stale)
            alone = survey.run(survey.slicer(scenes), 2, configs, lists={True: outer, False: outer}, **kw)
            np.testing.assert_array_equal(alone["list_overflow"], [[0, 0], [0, 0], [1, 1]])
    assert _outcomes_equal(full, listed) == []
    np.testing.assert_array_equal(listed["list_overflow"], [[1, 0], [1, 0], [1, 1]])


def test_the_nearest_obstacle_is_listed_when_nothing_constrains_the_robot():
    """One obstacle 2.7 m off the way (its gap to the robot's disc) never enters Algorithm 1's test, but
    it is the nearest: min_clearance is its gap, with lists as without (the clearance band holds it)."""
    with jax.enable_x64(True):
        beside = stack_worlds([make_world((11.0, 11.0), (25.0, 25.0), [[18.0 - 3.0, 18.0 + 3.0, 0.7]], num_slots=4)])
        configs = survey.make_configs(Params().replace(t_max=60.0), MODES)
        kw = dict(chunk=1, dtype=np.float64, progress=False, slots=2, min_slots=None)
        full = survey.run(survey.slicer(beside), 1, configs, **kw)
        listed = survey.run(survey.slicer(beside), 1, configs, lists={True: 1, False: 1}, **kw)
    assert _outcomes_equal(full, listed) == [] and not listed["list_overflow"].any()
    assert np.all(full["time_avoiding"] == 0) and np.all(full["min_clearance"] < 4.0)


def _picked_and_nearest(p, world, params):
    """Rule 1's pick at p (−1 when nothing constrains the robot), the obstacle nearest the robot's disc and
    its gap (the clearance)."""
    d_ro, d_to, d_pro, d_seg, r_infl = perception.perceive(p, world, params)
    candidates = selection.constrained(d_ro, d_seg, r_infl, world.valid, params.orbital)
    k, avoid = selection.rule1(candidates, d_ro - jnp.where(params.rule1_edge, r_infl, 0.0), d_pro, d_to)
    gap = jnp.where(world.valid, d_ro - params.robot_radius - world.obstacles[:, 2], jnp.inf)
    return jnp.where(avoid, k, -1), jnp.argmin(gap), jnp.min(gap)


@pytest.mark.parametrize("orbital, rule1_edge", [(True, True), (True, False), (False, True)],
                         ids=["orbital", "orbital, Rule 1 by the centre", "reactive"])
@pytest.mark.parametrize("least", [0.0, np.inf])
def test_every_obstacle_rule1_may_pick_within_the_skin_is_listed(orbital, rule1_edge, least):
    """The listing criteria at their limit, float64: from each of 16 build positions in each of 64 worlds,
    the robot moved by 0.95–1.0 of the skin in 64 directions (the worst case of every bound), with a
    least clearance so far of 0 (the clearance band then holds only obstacles within a skin of the
    robot's disc: Rule 1's bounds alone list the rest) and none yet. At every such pose, the obstacle
    Rule 1 picks and the one nearest the robot's disc are on the list built at the start (the nearest
    unless its gap stays above the least clearance: then no metric changes); and the list is much shorter
    than the world, so the bounds do cut."""
    with jax.enable_x64(True):
        params = Params().replace(orbital=orbital, rule1_edge=rule1_edge)
        family = worlds.make_family("paper", obstacles=400, size=64.0)
        batch = worlds.generate(5, np.arange(64), family, params=params)
        rng = np.random.default_rng(11)
        start, target = np.asarray(batch.start), np.asarray(batch.target)
        origin = start + rng.random((16, 64, 1)) * (target - start)
        reach = float(neighbours.skin(params, batch, survey.REFILL_EVERY + 1))
        angle = rng.uniform(0.0, 2.0 * np.pi, (64, 16, 64))
        moved = reach * rng.uniform(0.95, 1.0, angle.shape)[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)

        def check(origin, moved, world):
            held = neighbours.listed(origin, 0, world, params, jnp.int32(-1), reach, least)
            picked, nearest, gap = jax.vmap(lambda d: _picked_and_nearest(origin + d, world, params))(moved)
            # the nearest obstacle may be left out where it stays above the least clearance (no metric changes)
            return jnp.all((picked < 0) | held[jnp.maximum(picked, 0)]) & jnp.all(held[nearest] | (gap > least)), \
                jnp.sum(held), \
                jnp.mean(picked >= 0)

        held_all, count, avoiding = jax.jit(jax.vmap(jax.vmap(check), in_axes=(0, 0, None)))(
            origin, np.moveaxis(moved, 0, 2), batch)
    assert bool(np.all(held_all))
    assert float(np.mean(avoiding)) > 0.5  # the poses do constrain the robot: Rule 1 picks
    assert np.max(count) < 0.2 * 400  # the orbital band alone holds about 60 obstacles here


def test_compact_lists_the_first_slots_in_order():
    rng = np.random.default_rng(3)
    mask = rng.random((37, 5)) < np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    ids, present, total = (np.asarray(a) for a in neighbours.compact(mask, 12))
    for s in range(5):
        want = np.flatnonzero(mask[:, s])
        assert total[s] == len(want)
        kept = min(len(want), 12)
        np.testing.assert_array_equal(ids[:kept, s], want[:kept])
        assert present[:, s].tolist() == [True] * kept + [False] * (12 - kept)
        assert np.all(ids[kept:, s] == 36)


def test_slot_indices_map_onto_the_view_and_back():
    ids = np.array([[2, 0], [5, 3], [9, 9]], np.int32)  # two slots' lists
    index = np.array([5, 7], np.int32)  # world slot 7 is not on slot 1's list
    local = np.asarray(neighbours.to_view(index, ids))
    assert local.tolist() == [1, -1]
    assert np.asarray(neighbours.from_view(local, ids)).tolist() == [5, -1]
    assert np.asarray(neighbours.to_view(np.array([-1, -1], np.int32), ids)).tolist() == [-1, -1]


def test_lists_are_refused_where_they_would_change_the_results():
    from orbital_jax.planners import apf, orbital
    from orbital_jax.sim.noise import Noise

    assert neighbours.supported(orbital.Orbital(), Noise())
    assert not neighbours.supported(orbital.Orbital(extended=True), Noise())
    assert not neighbours.supported(apf.resolve(Params()), Noise())
    assert not neighbours.supported(orbital.Orbital(), Noise(perception=True))


TIERS = neighbours.Tiers((4, 2), (32, 16))


@pytest.mark.parametrize("num_steps, kinds", [(0, [2]), (16, [TIERS]), (32, [2]), (45, [2, TIERS])])
def test_lists_hold_at_every_horizon_with_and_without_stopping_on_collision(num_steps, kinds):
    """Horizons inside, at and across a block's end, on one tier and on two (the inner rebuilt every 16
    periods, the outer every 32: 16 ends an inner interval, 45 crosses both; the last pose is judged on
    the last tier's view), a world that starts in its target, and runs
    that stop at their first collision, with the slots halved as the queue runs dry: the full pass's
    outcomes."""
    with jax.enable_x64(True):
        far = [[40.0 + 2.0 * i, 5.0, 0.5] for i in range(26)]
        scenes = stack_worlds([make_world(s, t, near + far, num_slots=30) for s, t, near in (
            ((11.0, 11.0), (11.1, 11.1), [[11.0, 12.6, 0.5], [12.5, 11.0, 0.4]]),  # done at t = 0
            ((0.0, 0.0), (30.0, 0.0), [[6.0, 1.3, 0.5], [9.0, -1.4, 0.5]]),  # between two
            ((0.0, 0.0), (30.0, 0.0), [[4.0, 2.2, 0.5], [7.0, -2.0, 0.5]]))])
        for stop in (False, True):
            configs = survey.make_configs(Params().replace(t_max=30.0, stop_on_collision=stop), MODES)
            # slots halved as the queue runs dry (4 → 2): the lists ride the narrowing too
            kw = dict(chunk=3, dtype=np.float64, progress=False, slots=4, min_slots=2, num_steps=num_steps)
            full = survey.run(survey.slicer(scenes), 3, configs, **kw)
            for lists in kinds:
                listed = survey.run(survey.slicer(scenes), 3, configs, lists={True: lists, False: lists}, **kw)
                assert _outcomes_equal(full, listed) == [] and not listed["list_overflow"].any()
