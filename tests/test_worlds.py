"""The world families and their parameters: bounds respected, one world per (seed, family point, index)
whatever the batch, the default families unchanged by the generalisation."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from orbital_jax import Params
from orbital_jax.core import traces
from orbital_jax.worlds import families as worlds

PARAMS = Params()


def _numpy(batch):
    return jax.tree.map(np.asarray, batch)


def _influence(batch, params=PARAMS):
    return params.robot_radius + batch.obstacles[..., 2] + params.margin


@pytest.mark.parametrize("max_overlap", [0.0, 0.4, 1.0])
def test_no_two_circles_of_influence_overlap_more_than_the_bound(max_overlap):
    f = worlds.make_family("paper", max_overlap=max_overlap, r_min=0.4, r_max=0.7, obstacles=20)
    batch = _numpy(worlds.generate(2, np.arange(64), f))
    r = _influence(batch)
    centres = batch.obstacles[..., :2]
    overlap = r[:, :, None] + r[:, None, :] - np.linalg.norm(centres[:, :, None] - centres[:, None], axis=-1)
    pair = batch.valid[:, :, None] & batch.valid[:, None, :] & ~np.eye(20, dtype=bool)
    assert np.all(overlap[pair] <= max_overlap + 1e-5)
    if max_overlap > 0:  # the bound is reached: the family is not simply the overlap-free one
        assert overlap[pair].max() > 0
    radii = batch.obstacles[..., 2][batch.valid]
    assert radii.min() >= 0.4 and radii.max() <= 0.7
    assert batch.valid.sum(axis=1).max() <= 20 and batch.valid.sum(axis=1).min() >= 10
    for end in (batch.start, batch.target):  # start and target outside every circle of influence
        gap = np.linalg.norm(centres - end[:, None], axis=-1) - r
        assert np.all(gap[batch.valid] > 0)


@pytest.mark.parametrize("accept", [0.02, 0.5, 0.98])
def test_the_generator_keeps_the_first_accepted_candidates_clear_of_the_ends(accept):
    """The generator's pieces against their plain definitions: the slots are the stable argsort of
    ~accepted (accepted candidates first, in draw order; when too few are, the first rejected ones after
    them), and clear of the ends means both Euclidean gaps exceed the circle of influence + 5 cm."""
    rng = np.random.default_rng(3)
    f = worlds.make_family("paper")
    for _ in range(20):
        m, n = 48, 12
        accepted = rng.random(m) < accept
        centres = rng.uniform(10.0, 26.0, (m, 2)).astype(np.float32)
        radii = rng.uniform(0.3, 0.8, m).astype(np.float32)
        slots, valid = jax.jit(worlds._first_accepted, static_argnums=3)(accepted, centres, radii, n)
        order = np.argsort(~accepted, kind="stable")[:n]
        np.testing.assert_array_equal(slots, np.concatenate([centres, radii[:, None]], axis=1)[order])
        np.testing.assert_array_equal(valid, accepted[order])
        centres[:4] = np.array([f.start, f.target, f.start, f.target]) + 0.5  # some inside, near an end
        r_infl = PARAMS.robot_radius + radii + PARAMS.margin + 0.05
        gaps = np.linalg.norm(centres[:, None] - np.array([f.start, f.target])[None], axis=-1)
        np.testing.assert_array_equal(worlds._clear_of_ends(centres, radii, PARAMS, f),
                                      np.all(gaps > r_infl[:, None], axis=1))


def test_a_looser_bound_lets_more_obstacles_in():
    counts = [_numpy(worlds.generate(0, np.arange(64), worlds.make_family("paper", max_overlap=m))).valid.sum()
              for m in (0.0, 0.5, 1.0, math.inf)]
    assert counts == sorted(counts) and counts[-1] == 64 * 25 and counts[0] < counts[-1]


def test_a_family_sweep_draws_every_point_with_one_program():
    """r_min, r_max, max_overlap, obstacle_speed and size are traced: a sweep of them traces the generator
    once per kind of point (bounded overlap or not, moving or not), and each point still draws its own."""
    points = [{"max_overlap": 0.5}, {"max_overlap": 1.0, "r_min": 0.4}, {"max_overlap": 0.2, "size": 20.5},
              {"obstacle_speed": 0.1}, {"obstacle_speed": 0.3, "r_max": 0.9, "size": 18.0}]
    drawn = [_numpy(worlds.generate(0, np.arange(8), worlds.make_family("paper", **points[i]))) for i in (0, 3)]
    before = traces.count("worlds")
    drawn += [_numpy(worlds.generate(0, np.arange(8), worlds.make_family("paper", **p))) for p in points[1:3] + points[4:]]
    assert traces.count("worlds") == before
    assert len({d.obstacles.tobytes() for d in drawn}) == len(drawn)  # each point its own worlds
    assert drawn[3].target[0, 0] == np.float32(10.0 + 20.5 - 1.0)  # the size drawn with: its target corner


def test_world_i_depends_only_on_seed_family_point_and_index():
    f = worlds.make_family("dense", max_overlap=0.8, obstacles=12)
    whole = _numpy(worlds.generate(9, np.arange(30), f))
    part = _numpy(worlds.generate(9, np.array([29, 3, 17]), f))
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(part)):
        np.testing.assert_array_equal(a[[29, 3, 17]], b)
    other_seed = _numpy(worlds.generate(10, np.arange(30), f))
    assert not np.array_equal(other_seed.obstacles, whole.obstacles)


def test_the_named_families_are_their_family_points():
    """`sparse` is `paper` with max_overlap = 0, and the defaults give the families as they were."""
    sparse = _numpy(worlds.generate(4, np.arange(16), "sparse"))
    bounded = _numpy(worlds.generate(4, np.arange(16), worlds.make_family("paper", max_overlap=0.0)))
    for a, b in zip(jax.tree.leaves(sparse), jax.tree.leaves(bounded)):
        np.testing.assert_array_equal(a, b)
    assert worlds.make_family("paper").changes() == {}
    assert worlds.make_family("paper", max_overlap=0.5).changes() == {"max_overlap": 0.5}
    assert worlds.make_family("dense", obstacles=10).slots == 16


@pytest.mark.parametrize("changes, expect", [({"r_min": 0.9}, "0 < r_min <= r_max"), ({"r_min": 0.0}, "0 < r_min"),
                                             ({"max_overlap": -1.0}, "max_overlap must be >= 0"),
                                             ({"obstacles": 2.5}, "whole number"), ({"size": 3}, "at least 4 m"),
                                             ({"side": 20}, "unknown family parameter")])
def test_bad_family_parameters_are_refused(changes, expect):
    with pytest.raises(ValueError, match=expect):
        worlds.make_family("paper", **changes)


@pytest.mark.parametrize("family", ["paper", "u-trap"])
def test_a_larger_square_keeps_its_worlds_inside_and_its_ends_at_the_corners(family):
    """size = 101 m with 1000 obstacles (the paper's density): centres in [10, 111]², start and target 1 m
    inside the corners, both outside every circle of influence; the U groups straddle the longer diagonal."""
    f = worlds.make_family(family, obstacles=1000, size=101.0)
    batch = _numpy(worlds.generate(1, np.arange(4), f))
    np.testing.assert_array_equal(batch.start, np.full((4, 2), 11.0))
    np.testing.assert_array_equal(batch.target, np.full((4, 2), 110.0))
    centres = batch.obstacles[..., :2][batch.valid]
    assert batch.valid.sum() > 0.99 * 4 * 1000
    if family == "paper":
        assert centres.min() >= 10.0 and centres.max() <= 111.0 and centres.max() > 100.0
    else:  # the U groups lie near the diagonal, between 30 % and 70 % of the way
        along = (batch.obstacles[:, :14, :2].mean(axis=-1) - 11.0) / 99.0
        assert along.min() > 0.2 and along.max() < 0.8
    for end in (batch.start, batch.target):
        gap = np.linalg.norm(batch.obstacles[..., :2] - end[:, None], axis=-1) - _influence(batch)
        assert np.all(gap[batch.valid] > 0)


def test_the_default_size_is_the_paper_square():
    default = _numpy(worlds.generate(5, np.arange(8), "paper"))
    sized = _numpy(worlds.generate(5, np.arange(8), worlds.make_family("paper", size=16.0)))
    for a, b in zip(jax.tree.leaves(default), jax.tree.leaves(sized)):
        np.testing.assert_array_equal(a, b)
    assert worlds.make_family("paper", size=30.0).changes() == {"size": 30.0}


def test_a_horizon_too_short_for_the_square_is_warned_about():
    """A 101 m square at the default t_max (200 s at 0.5 m/s: 100 m) cannot be crossed: the survey says so
    for each such configuration, and not when t_max suffices or at the paper's size."""
    from orbital_jax.campaign.runner import end_warnings, make_plan

    def warnings(size, t_max):
        family = worlds.make_family("paper", obstacles=5, size=size)
        plan = make_plan(PARAMS.replace(t_max=t_max), ["orbital", "reactive"], {}, [({}, None, family)], 0,
                         num_worlds=1)
        return end_warnings(plan)

    lines = warnings(101.0, 200.0)
    assert len(lines) == 2 and lines[0].startswith("orbital: t_max = 200 s") and "140 m" in lines[0]
    assert warnings(101.0, 400.0) == [] and warnings(16.0, 200.0) == []


def test_the_oracle_cost_is_warned_about_in_large_worlds_only():
    from orbital_jax.campaign.runner import ORACLE_NOTICE, end_warnings, make_plan

    def warnings(obstacles, oracle):
        family = worlds.make_family("paper", obstacles=obstacles, size=16.0 * (obstacles / 25) ** 0.5)
        plan = make_plan(PARAMS.replace(t_max=1e4), ["orbital"], {}, [({}, None, family)], 0, num_worlds=1)
        return end_warnings(plan, oracle)

    big = ORACLE_NOTICE + 1
    assert warnings(big, True) == [f"{big} obstacles: the shortest-path oracle (passable, shortest_path, SPL) may "
                                   "cost more than the runs at this size (about 0.09 s per world at 1000 obstacles); "
                                   "--no-oracle skips it (docs/reference.md)"]
    assert warnings(big, False) == [] and warnings(ORACLE_NOTICE, True) == []
