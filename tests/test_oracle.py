"""The exact shortest-path oracle against hand-computed geometry and against a brute-force grid search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orbital_jax import make_world, stack_worlds
from orbital_jax.oracle.batch import shortest_paths
from orbital_jax.oracle.tangent_graph import shortest_path
from orbital_jax.worlds import families as worlds


def _solve(start, target, obstacles, robot_radius):
    """passable, length of one world through the batch API."""
    world = stack_worlds([make_world(start, target, obstacles)])
    passable, length = shortest_paths(world, robot_radius)
    return bool(passable[0]), float(length[0])


# --- brute force: shortest 16-connected path over the free cells of a square grid -------------------
# Moves (1, 0), (1, 1) and (2, 1) up to symmetry: a grid path is at most 2.7 % longer than the straight
# segment it stands for (8-connected grids reach 8.2 % at 22.5°, too coarse a check).

_BIG = 1e4  # separates runs of free cells in a segmented running minimum (> 2 × any grid distance here)


def _relax_runs(distance, stop, offset):
    """Bellman relaxation along one array in increasing index, as one segmented running minimum:
    distance[k] = min over l <= k in the same run (no stop between) of distance[l] + (u_k − u_l)·step,
    where offset = u·step + (stops so far)·_BIG; a value carried over a stop exceeds _BIG/2."""
    reached = np.minimum.accumulate(distance - offset)
    reached += offset
    reached[stop | (reached > _BIG / 2)] = np.inf
    return np.minimum(distance, reached, out=reached)


def _grid_length(start, target, centres, radii, cell):
    """Length of the shortest 16-connected grid path from start to target (both grid nodes), through
    cell centres at distance >= sqrt(r² + 5 cell²/4) from every disc (so that each step's segment, at
    most √5 cells long, keeps out of the disc of radius r: grid paths are real paths, no shorter than
    the exact one). inf when the grid finds none. Bellman–Ford by whole lines: each round relaxes every
    line of every move forward and backward, until no cell improves."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    radii = np.asarray(radii, float).reshape(-1)
    start, target = np.asarray(start, float), np.asarray(target, float)
    low = np.minimum.reduce([start, target, *(centres - radii[:, None])]) - 3 * cell
    high = np.maximum.reduce([start, target, *(centres + radii[:, None])]) + 3 * cell
    below = np.ceil((start - low) / cell).astype(int)
    shape = below + np.ceil((high - start) / cell).astype(int) + 1
    goal = below + np.round((target - start) / cell).astype(int)
    assert np.allclose(start + (goal - below) * cell, target), "target must be a grid node"
    x = start[0] + (np.arange(shape[0]) - below[0]) * cell
    y = start[1] + (np.arange(shape[1]) - below[1]) * cell
    blocked = np.zeros(shape, bool)
    for (cx, cy), r in zip(centres, radii):
        blocked |= (x[:, None] - cx) ** 2 + (y[None, :] - cy) ** 2 < r ** 2 + 1.25 * cell ** 2
    if blocked[tuple(below)] or blocked[tuple(goal)]:
        return np.inf

    # The eight line families, one per move (a, b) and its opposite: cells (i, j) on one line share
    # b·i − a·j and follow each other along the coordinate u whose step is 1. All lines of a family are
    # laid end to end in one array, a stop (an inf cell) before each line.
    i, j = (k.ravel() for k in np.indices(shape))
    n = i.size
    blocked = np.append(blocked.ravel(), True)  # cell n: the stops between lines
    families = []
    for u, line, step in [(i, j, 1.0), (j, i, 1.0), (i, j - i, math.sqrt(2.0)), (i, j + i, math.sqrt(2.0)),
                          (j, i - 2 * j, math.sqrt(5.0)), (j, i + 2 * j, math.sqrt(5.0)),
                          (i, j - 2 * i, math.sqrt(5.0)), (i, j + 2 * i, math.sqrt(5.0))]:
        order = np.lexsort((u, line))
        first = np.r_[True, line[order][1:] != line[order][:-1]]
        place = np.empty(n, int)
        place[order] = np.arange(n) + np.cumsum(first)  # where each cell sits in the laid-out lines
        source = np.full(n + first.sum(), n)
        source[place] = np.arange(n)
        stop = blocked[source]
        u_laid = np.append(u, 0)[source] * step
        forward = u_laid + np.cumsum(stop) * _BIG
        backward = -u_laid[::-1] + np.cumsum(stop[::-1]) * _BIG
        families.append((place, source, stop, stop[::-1].copy(), forward, backward))
    distance = np.full(n + 1, np.inf)
    distance[below[0] * shape[1] + below[1]] = 0.0
    while True:
        before = distance.copy()
        for place, source, stop, stop_back, forward, backward in families:
            laid = _relax_runs(distance[source], stop, forward)
            laid = _relax_runs(laid[::-1].copy(), stop_back, backward)[::-1]
            distance[:n] = laid[place]
        if not np.any(distance < before - 1e-6):  # round-off of the offsets is ~1e-9
            return distance[goal[0] * shape[1] + goal[1]] * cell


def _checked_path(start, target, centres, radii):
    """`shortest_path`, after checking its pieces: they join start to target, keep out of every disc
    (sampled every centimetre), arcs run on their circle, and their lengths add up to the length."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    radii = np.asarray(radii, float).reshape(-1)
    path = shortest_path(start, target, centres, radii)
    np.testing.assert_allclose(path.points[[0, -1]], [start, target], atol=1e-12)
    total = 0.0
    for a, b, circle, sweep in zip(path.points[:-1], path.points[1:], path.circle, path.sweep):
        if circle < 0:
            piece = np.linalg.norm(b - a)
            samples = a + np.linspace(0.0, 1.0, 2 + int(piece / 0.01))[:, None] * (b - a)
        else:
            centre, r = centres[circle], radii[circle]
            np.testing.assert_allclose(np.linalg.norm([a - centre, b - centre], axis=1), r, rtol=1e-9)
            begin = math.atan2(*(a - centre)[::-1])
            np.testing.assert_allclose(centre + r * np.array([math.cos(begin + sweep), math.sin(begin + sweep)]),
                                       b, atol=1e-9)
            piece = r * abs(sweep)
            angles = begin + np.linspace(0.0, sweep, 2 + int(piece / 0.01))
            samples = centre + r * np.column_stack([np.cos(angles), np.sin(angles)])
        gaps = np.linalg.norm(samples[:, None] - centres[None], axis=-1) - radii
        assert gaps.min() > -1e-9
        total += piece
    assert total == pytest.approx(path.length, rel=1e-12)
    return path


# --- hand-computed cases ---------------------------------------------------------------------------


def test_no_obstacle_is_the_straight_line_and_padding_is_ignored():
    start, target = (1.0, -2.0), (4.0, 2.0)
    assert _solve(start, target, [], 0.8) == (True, 5.0)
    # Garbage in invalid slots (one would cover the start) changes nothing.
    world = make_world(start, target, num_slots=4)
    world = type(world)(world.start, world.heading, world.target, world.target_radius,
                        np.array([[1.0, -2.0, 3.0], [4.0, 2.0, 1.0], [2.5, 0.0, 0.5], [9.0, 9.0, 9.0]]),
                        world.valid)
    passable, length = shortest_paths(world, 0.8)
    assert passable and length == 5.0


def test_one_obstacle_across_the_line_gives_two_tangents_and_an_arc():
    start, target, centre, robot, obstacle = np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([5.0, 0.3]), 0.5, 1.0
    r = robot + obstacle
    to_start, to_target = start - centre, target - centre
    d_s, d_t = np.linalg.norm(to_start), np.linalg.norm(to_target)
    # The path passes below the centre: the angle at the centre between start and target, less the two
    # angles between each end's direction and its tangent point, is the arc.
    between = math.acos(to_start @ to_target / (d_s * d_t))
    arc = between - math.acos(r / d_s) - math.acos(r / d_t)
    expected = math.sqrt(d_s ** 2 - r ** 2) + math.sqrt(d_t ** 2 - r ** 2) + r * arc
    passable, length = _solve(start, target, [(*centre, obstacle)], robot)
    assert passable and length == pytest.approx(expected, rel=1e-12)
    assert length > 10.0 + 0.1
    path = _checked_path(start, target, [centre], [r])
    assert np.all(path.points[1:-1, 1] < 0)  # below the line
    np.testing.assert_array_equal(path.circle, [-1, 0, -1])  # tangent, arc, tangent
    # Symmetric in start and target, and the same after a rigid motion.
    assert _solve(target, start, [(*centre, obstacle)], robot)[1] == pytest.approx(expected, rel=1e-12)
    angle, shift = 0.7, np.array([3.0, -11.0])
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = _solve(turn @ start + shift, turn @ target + shift, [(*(turn @ centre + shift), obstacle)], robot)
    assert moved[1] == pytest.approx(expected, rel=1e-12)


def test_tangent_obstacle_does_not_block_and_nested_obstacle_changes_nothing():
    # The inflated disc touches the straight line: tangency is allowed.
    assert _solve((0.0, 0.0), (10.0, 0.0), [(5.0, 1.5, 1.0)], 0.5) == (True, 10.0)
    alone = _solve((0.0, 0.0), (10.0, 0.0), [(5.0, 0.3, 1.0)], 0.5)
    nested = _solve((0.0, 0.0), (10.0, 0.0), [(5.0, 0.3, 1.0), (5.2, 0.1, 0.5), (5.0, 0.3, 1.0)], 0.5)
    assert nested[0] and nested[1] == pytest.approx(alone[1], rel=1e-12)


def _wall(gap_half_width, radius=0.4, spacing=0.5, reach=4.0):
    """Overlapping discs along x = 0 for gap_half_width <= |y| <= reach, a gap around y = 0."""
    ys = np.arange(gap_half_width, reach + 1e-9, spacing)
    return [(0.0, s * y, radius) for y in ys for s in (1.0, -1.0)]


def test_wall_with_a_gap_wider_than_the_robot_is_crossed_through_the_gap():
    wall = _wall(1.0)  # obstacle surfaces 1.2 m apart at the gap
    start, target = (-3.0, -2.0), (3.0, 2.0)
    straight = math.hypot(6.0, 4.0)
    assert _solve(start, target, wall, 0.3) == (True, pytest.approx(straight, rel=1e-12))
    # A 1.0 m robot still fits the 1.2 m gap, but has to bend its path in it.
    passable, length = _solve(start, target, wall, 0.5)
    assert passable and straight < length < straight * 1.05
    path = _checked_path(start, target, np.array(wall)[:, :2], np.array(wall)[:, 2] + 0.5)
    assert np.all(np.abs(path.points[:, 0]) < 3.1) and np.all(np.abs(path.points[1:-1, 1]) < 1.0)  # the gap
    grid = _grid_length(start, target, np.array(wall)[:, :2], np.array(wall)[:, 2] + 0.5, 0.02)
    assert length <= grid <= length * 1.03


def test_wall_with_a_gap_narrower_than_the_robot_is_passed_around_its_end():
    wall = _wall(1.0)
    centres, robot = np.array(wall)[:, :2], 0.7  # a 1.4 m robot, a 1.2 m gap
    r = 0.4 + robot
    start, target = (-3.0, 0.0), (3.0, 0.0)
    passable, length = _solve(start, target, wall, robot)
    # Around the end disc at (0, 4): two tangents from (∓3, 0) and the arc between their tangent points.
    d = math.hypot(3.0, 4.0)
    tangent = math.sqrt(d ** 2 - r ** 2)
    touch = math.atan2(-4.0, -3.0) - math.acos(r / d) + 2 * math.pi  # angle of the start's tangent point
    expected = 2 * tangent + r * (2 * touch - math.pi)  # from `touch` down to π − touch
    assert passable and length == pytest.approx(expected, rel=1e-12)
    assert length > 2 * 6.0
    grid = _grid_length(start, target, centres, np.full(len(wall), r), 0.02)
    assert length <= grid <= length * 1.03


def test_arc_of_a_circle_covered_by_another_disc_is_not_followed():
    # A small disc sits on the top of a big one. The tangents from the start and the target touch the
    # big circle on either side of the small disc, and the big circle's arc between them runs inside the
    # small disc: the path has to climb over the bump instead.
    centres, radii = np.array([(0.0, 0.0), (0.0, 2.0)]), np.array([2.0, 0.4])
    start, target = (-5.0, 0.5), (5.0, 0.5)
    path = _checked_path(start, target, centres, radii)
    assert 1 in path.circle and path.points[:, 1].max() > 2.35
    alone = shortest_path(start, target, centres[:1], radii[:1]).length
    grid = _grid_length(start, target, centres, radii, 0.02)
    assert alone + 0.2 < path.length <= grid <= path.length * 1.03


def test_closed_ring_around_the_target_is_not_passable():
    angles = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
    ring = [(5.0 + 3.0 * math.cos(a), 5.0 + 3.0 * math.sin(a), 0.5) for a in angles]  # discs overlap
    for robot in (0.0, 0.3):
        assert _solve((-2.0, 1.0), (5.0, 5.0), ring, robot) == (False, math.inf)
        assert _solve((5.0, 5.0), (-2.0, 1.0), ring, robot) == (False, math.inf)
    assert _solve((5.5, 4.0), (5.0, 5.0), ring, 0.3) == (True, pytest.approx(math.hypot(0.5, 1.0)))
    centres = np.array(ring)[:, :2]
    assert _grid_length((-2.0, 1.0), (5.0, 5.0), centres, np.full(24, 0.8), 0.05) == math.inf
    # Opened by removing one disc, the ring lets a small robot in.
    passable, length = _solve((-2.0, 1.0), (5.0, 5.0), ring[1:], 0.1)
    grid = _grid_length((-2.0, 1.0), (5.0, 5.0), centres[1:], np.full(23, 0.6), 0.02)
    assert passable and length <= grid <= length * 1.05


def test_start_or_target_inside_an_inflated_disc_is_not_passable():
    assert _solve((0.0, 0.0), (10.0, 0.0), [(0.5, 0.0, 0.3)], 0.5) == (False, math.inf)
    assert _solve((0.0, 0.0), (10.0, 0.0), [(9.5, 0.5, 0.3)], 0.5) == (False, math.inf)  # 0.71 < 0.8
    passable, length = _solve((0.0, 0.0), (10.0, 0.0), [(9.5, 0.5, 0.3)], 0.3)  # 0.71 > 0.6
    assert passable and 10.0 < length < 10.1


# --- random worlds -----------------------------------------------------------------------------------


def test_random_paper_worlds_agree_with_the_grid():
    batch, robot, cell = worlds.generate(3, np.arange(20), "paper", 25), 0.8, 0.05
    passable, length = shortest_paths(batch, robot)
    obstacles, valid = np.asarray(batch.obstacles, float), np.asarray(batch.valid)
    start, target = np.asarray(batch.start, float), np.asarray(batch.target, float)
    # Grid paths keep out of the inflated discs: they are no shorter than the exact path, and exist only
    # where it does. Where an exact path clears the discs by a cell, the grid follows it within its 2.7 %.
    wider_passable, wider_length = shortest_paths(batch, robot + cell)
    for b in range(len(length)):
        circles = obstacles[b][valid[b]]
        grid = _grid_length(start[b], target[b], circles[:, :2], circles[:, 2] + robot, cell)
        if passable[b]:
            path = _checked_path(start[b], target[b], circles[:, :2], circles[:, 2] + robot)
            assert path.length == pytest.approx(length[b], rel=1e-12)
        assert np.isfinite(grid) == passable[b] or (passable[b] and not wider_passable[b]), b
        if np.isfinite(grid):
            straight = np.linalg.norm(target[b] - start[b])
            assert straight <= length[b] <= grid + 1e-9 <= length[b] * 1.08, b
            assert grid <= wider_length[b] * 1.03, b
    assert np.all(passable == wider_passable)  # these worlds have no marginal gap: agreement is exact


def test_padding_with_garbage_and_per_world_radius():
    batch = worlds.generate(5, np.arange(6), "paper", 25)
    radii = np.array([0.3, 0.8, 1.2, 0.8, 0.5, 1.5])
    passable, length = shortest_paths(batch, radii)
    for b in range(6):
        one = type(batch)(*(np.asarray(leaf)[b] for leaf in (batch.start, batch.heading, batch.target,
                                                              batch.target_radius, batch.obstacles, batch.valid)))
        assert shortest_paths(one, radii[b]) == (passable[b], length[b])
    rng = np.random.default_rng(0)
    garbage = np.column_stack([rng.uniform(10, 26, (6, 5, 2)).reshape(-1, 2), rng.uniform(0, 9, 30)])
    padded = type(batch)(batch.start, batch.heading, batch.target, batch.target_radius,
                         np.concatenate([np.asarray(batch.obstacles), garbage.reshape(6, 5, 3)], axis=1),
                         np.concatenate([np.asarray(batch.valid), np.zeros((6, 5), bool)], axis=1))
    padded_passable, padded_length = shortest_paths(padded, radii)
    np.testing.assert_array_equal(padded_passable, passable)
    np.testing.assert_array_equal(padded_length, length)
    # A larger robot never has a shorter path.
    assert np.all(shortest_paths(batch, radii + 0.2)[1] >= length - 1e-9)


def _reference(batch, radii):
    """passable, length of every world by the eager NumPy tangent graph (`shortest_path`)."""
    obstacles, valid = np.asarray(batch.obstacles, float), np.asarray(batch.valid)
    start, target = np.asarray(batch.start, float), np.asarray(batch.target, float)
    length = np.array([shortest_path(start[b], target[b], obstacles[b][valid[b]][:, :2],
                                     obstacles[b][valid[b]][:, 2] + radii[b]).length for b in range(len(start))])
    return np.isfinite(length), length


def test_the_disc_tests_in_passes_give_the_lengths_of_one_pass(monkeypatch):
    """`_segments_blocked` tests segment × disc pairs PAIRS_PER_PASS at a time (bounded memory): passes of
    a few segments each give every length bit for bit."""
    from orbital_jax.oracle import tangent_graph as oracle

    batch = worlds.generate(4, np.arange(12), "dense")
    radii = np.full(12, 0.8)
    passable, length = _reference(batch, radii)
    monkeypatch.setattr(oracle, "PAIRS_PER_PASS", 7 * batch.obstacles.shape[1])  # 7 segments a pass
    passable_in_passes, length_in_passes = _reference(batch, radii)
    np.testing.assert_array_equal(passable, passable_in_passes)
    np.testing.assert_array_equal(length, length_in_passes)
    assert passable.mean() > 0.5


@pytest.mark.parametrize("family", ["paper", "sparse", "dense", "u-trap"])
def test_the_lazy_batch_search_agrees_with_the_whole_tangent_graph(family):
    """`shortest_paths` (oracle.search: lazy A*, only the graph it reaches) against `shortest_path` (the
    whole graph) on 150 worlds, with robot radii from 0.1 to 1.6 m: wider robots merge discs into
    overlapping clusters (covered arcs), nest them and close gaps (impassable worlds)."""
    batch = worlds.generate(11, np.arange(150), family)
    radii = np.random.default_rng(3).uniform(0.1, 1.6, 150)
    passable, length = shortest_paths(batch, radii)
    expected_passable, expected_length = _reference(batch, radii)
    np.testing.assert_array_equal(passable, expected_passable)
    np.testing.assert_allclose(length[passable], expected_length[passable], rtol=1e-12)
    assert not passable.all() or family in ("paper", "sparse")  # impassable worlds compared too
    straight = np.linalg.norm(np.asarray(batch.target) - np.asarray(batch.start), axis=1)
    assert np.mean(length[passable] > straight[passable] + 1e-6) > 0.9  # few free straight lines


def test_a_search_that_runs_out_of_room_goes_on_in_more():
    """Searches started with room for 1 state (and for the start's tangents only: `search` raises a
    room of 1 entry to that) run out, double their room, move their arrays over and go on, many times
    over: the same lengths as with `lengths`' room."""
    from orbital_jax.oracle.search import lengths, lengths_in_room

    batch = worlds.generate(5, np.arange(60), "dense")
    args = (np.asarray(batch.start, np.float64), np.asarray(batch.target, np.float64),
            np.asarray(batch.obstacles, np.float64), np.asarray(batch.valid), np.full(60, 0.3))
    room = np.array([1, 1])
    np.testing.assert_array_equal(lengths_in_room(*args, room), lengths(*args))
    assert room[1] >= 8 and room[0] >= 256  # dense worlds need about 10 states and 10³ entries


def test_the_lazy_search_agrees_on_degenerate_geometry():
    """Small random scenes with what the families never draw: coincident and touching discs, zero radii,
    no obstacle at all, the target at the start, ends near or inside discs."""
    from orbital_jax.oracle.search import lengths

    rng = np.random.default_rng(7)
    kinds = set()
    for _ in range(1000):
        k = int(rng.integers(0, 12))
        centres, radii = rng.uniform(0, 10, (k, 2)), rng.uniform(0, 2.5, k) * (rng.random(k) > 0.1)
        if k > 2 and rng.random() < 0.3:
            centres[1] = centres[0]
        if k > 3 and rng.random() < 0.3:
            radii[2] = radii[3] = 1.0
            centres[3] = centres[2] + [2.0, 0.0]
        start, target = rng.uniform(-1, 11, 2), rng.uniform(-1, 11, 2)
        if rng.random() < 0.05:
            target = start.copy()
        expected = shortest_path(start, target, centres, radii).length
        obstacles = np.concatenate([centres, radii[:, None]], axis=1)[None]
        got = lengths(start[None], target[None], obstacles, np.ones((1, k), bool), np.zeros(1))[0]
        assert got == pytest.approx(expected, rel=1e-12) or (math.isinf(got) and math.isinf(expected))
        kinds.add("impassable" if math.isinf(expected) else "straight" if expected == np.linalg.norm(target - start)
                  else "around")
    assert kinds == {"impassable", "straight", "around"}


def _search_args(batch, radii):
    return (np.ascontiguousarray(batch.start, np.float64), np.ascontiguousarray(batch.target, np.float64),
            np.ascontiguousarray(batch.obstacles, np.float64), np.ascontiguousarray(batch.valid),
            np.asarray(radii, np.float64))


def test_the_interpreted_search_is_the_compiled_one_bit_for_bit():
    """`search.interpreted()` (the same functions run by Python, what a small survey uses before Numba has
    compiled them) gives the compiled search's lengths bit for bit: every family with robot radii from 0.1
    to 1.6 m, and small scenes of coincident, touching and zero-radius discs."""
    from orbital_jax.oracle import search

    rng = np.random.default_rng(5)
    batches = [worlds.generate(2, np.arange(30), family) for family in ("paper", "sparse", "dense", "u-trap")]
    scenes = []
    for _ in range(150):
        k = int(rng.integers(1, 10))
        centres, radii = rng.uniform(0, 10, (k, 2)), rng.uniform(0, 2.5, k) * (rng.random(k) > 0.1)
        if k > 2:
            centres[1] = centres[0]
        scenes.append(make_world(rng.uniform(-1, 11, 2), rng.uniform(-1, 11, 2),
                                 np.concatenate([centres, radii[:, None]], axis=1), num_slots=10))
    batches.append(stack_worlds(scenes))
    interpreted = search.interpreted()
    for batch in batches:
        args = _search_args(batch, rng.uniform(0.1, 1.6, len(batch.start)))
        with np.errstate(all="ignore"):
            plain = interpreted(*args)
        compiled = search.lengths(*args)
        assert plain.tobytes() == compiled.tobytes()
        assert np.isfinite(compiled).any()


def test_a_small_batch_waits_for_no_compile_and_a_large_one_uses_it(monkeypatch):
    """`shortest_paths` while Numba's search is not compiled: a batch of at most INTERPRETED_WORK worlds ×
    slots is searched by the interpreter (the compiled search is never called), a larger one by Numba."""
    from orbital_jax.oracle import batch as oracle_batch
    from orbital_jax.oracle import search

    small = worlds.generate(6, np.arange(oracle_batch.INTERPRETED_WORK // 25), "paper")
    expected = shortest_paths(small, 0.8)
    search.interpreted()  # built (once) from the module's own functions, before they are replaced here
    called = []
    monkeypatch.setattr(search, "is_compiled", lambda args: False)
    monkeypatch.setattr(search, "lengths", lambda *args: called.append(len(args[0])) or np.zeros(len(args[0])))
    got = shortest_paths(small, 0.8)
    assert called == [] and got[1].tobytes() == expected[1].tobytes()
    large = worlds.generate(6, np.arange(oracle_batch.INTERPRETED_WORK // 25 + 1), "paper")
    shortest_paths(large, 0.8)
    assert called == [len(large.start)]
