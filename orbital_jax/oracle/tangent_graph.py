"""Passability oracle: the exact shortest collision-free path of the robot in every world of a batch.

The robot is a disc of radius R_R in the unbounded plane (no walls). Its centre can move from the start to
the target T without collision iff a point can, among the obstacles inflated to radius R_O + R_R
(touching, i.e. tangency, is allowed). The shortest such path is a chain of straight segments tangent to
the inflated circles and of arcs along them (the standard result that shortest paths among disc
obstacles lie on their tangent, or visibility, graph), so it is found exactly, without a grid:

- nodes: the start, T, and the tangent points on the inflated circles;
- segment edges: start–T, start–circle and T–circle tangents (2 per circle), and the common tangents of
  every pair of circles (2 outer, and 2 inner where the discs do not overlap), each kept only if it
  enters no inflated disc's interior (one vectorised distance test of every segment to every disc);
- arc edges: between consecutive tangent points around each circle, kept only if no other disc covers
  part of the arc (where discs overlap, the part of a circle inside another disc is not usable);
- A* (heapq, the straight-line distance to T as its heuristic) from the start to T.

Circles lying inside another inflated disc (nested) are dropped first: they cannot touch a free path.
Paths never need the corners where two circles cross (a free-space wedge is never a shortcut), so the
tangent points are all the nodes the graph needs.

Tolerance: a segment or arc is blocked by a disc only if it comes closer to its centre than r − ε, with
ε = 1e-9 × the world's length scale (1 m + the largest absolute coordinate + the largest inflated
radius), angles on a circle of radius r with ε / r: tangent segments touch the circle they leave,
and round-off must not count that as entering it. Paths grazing a disc by less than ε count as free.

A start or target inside an inflated disc (closer to its centre than r − ε) makes the world not passable
(`passable` False, `length` inf). The random world families never do that at the robot radius they were
generated with (they keep both outside every circle of influence, larger than the inflated disc); a
larger `robot_radius` can.

`oracle.batch.shortest_paths` gives a batch's passability and lengths, computed by `oracle.search` (the
same graph searched lazily, compiled with Numba: about 35 µs per 25-obstacle `paper` world, 7 ms at 400
obstacles and 0.09 s at 1000, on one CPU core); `shortest_path` builds one world's whole graph here in NumPy and
returns the path itself. It is the plain reference the batch search is tested against (tests/
test_oracle.py), and costs about 1.6 ms per `paper` world, most of it building and testing the
candidate edges (A* visits few nodes).
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np

TWO_PI = 2.0 * np.pi
RELATIVE_TOLERANCE = 1e-9  # ε / world length scale, see the module docstring


class Path(NamedTuple):
    """A shortest path: `points` (M, 2) from the start to the target; piece k, from points[k] to
    points[k + 1], is straight where circle[k] = -1, else an arc around obstacle circle[k] (an index into
    the circles given) turning by sweep[k] [rad] (counter-clockwise positive). Empty when none exists."""

    length: float
    points: np.ndarray
    circle: np.ndarray
    sweep: np.ndarray


_NO_PATH = Path(np.inf, np.empty((0, 2)), np.empty(0, np.int64), np.empty(0))


def shortest_path(start, target, centres, radii) -> Path:
    """Shortest path of a point from `start` to `target` (each (2,)) avoiding the open discs `centres`
    (K, 2), `radii` (K,): the whole tangent graph, searched by A* (the plain reference of
    `shortest_paths`)."""
    start, target = np.asarray(start, np.float64), np.asarray(target, np.float64)
    centres = np.asarray(centres, np.float64).reshape(-1, 2)
    radii = np.asarray(radii, np.float64).reshape(-1)
    scale = 1.0 + max(np.abs(start).max(), np.abs(target).max(),
                      np.abs(centres).max(initial=0.0), radii.max(initial=0.0))
    tol = RELATIVE_TOLERANCE * scale
    ends = np.stack([start, target])
    if np.any(np.linalg.norm(ends[:, None] - centres[None], axis=-1) < radii - tol):
        return _NO_PATH  # (its segments would all be blocked too; this says why)
    kept = np.flatnonzero(~_nested(centres, radii, tol))
    centres, radii = centres[kept], radii[kept]

    segments = _candidate_segments(start, target, centres, radii)
    free = ~_segments_blocked(segments.p, segments.q, centres, radii, tol)
    if free[0]:  # start–T is segment 0: the straight line is free
        return Path(float(segments.length[0]), ends, np.array([-1]), np.zeros(1))
    segments = segments.select(free)

    # Nodes: 0 start, 1 target, then one per circle end of a free segment.
    end_circle = np.concatenate([segments.circle_p, segments.circle_q])
    end_angle = np.concatenate([segments.angle_p, segments.angle_q])
    on_circle = end_circle >= 0
    end_node = np.where(on_circle, 1 + np.cumsum(on_circle), -end_circle - 1)  # start 0, target 1
    node_circle, node_angle = end_circle[on_circle], end_angle[on_circle] % TWO_PI
    n_seg = len(segments.length)
    arc_u, arc_v, arc_circle, arc_sweep = _free_arcs(node_circle, node_angle, centres, radii, tol)
    u = np.concatenate([end_node[:n_seg], arc_u + 2])
    v = np.concatenate([end_node[n_seg:], arc_v + 2])
    circle = np.concatenate([np.full(n_seg, -1), arc_circle])
    sweep = np.concatenate([np.zeros(n_seg), arc_sweep])
    weight = np.concatenate([segments.length, radii[arc_circle] * arc_sweep])
    positions = np.concatenate([ends, _on_circle(centres, radii, node_circle, node_angle)])
    length, edges = _a_star(u, v, weight, np.linalg.norm(positions - target, axis=-1), source=0, goal=1)
    if not np.isfinite(length):
        return _NO_PATH

    forward = np.array([e >= 0 for e in edges])  # edge e taken from u to v (>= 0) or v to u (~e)
    index = np.array([e if e >= 0 else ~e for e in edges], np.int64)
    nodes = np.r_[np.where(forward, u[index], v[index]), 1]
    pieces_circle = circle[index]
    return Path(length, positions[nodes], np.where(pieces_circle >= 0, kept[pieces_circle], -1),
                np.where(forward, sweep[index], -sweep[index]))


def _nested(centres, radii, tol):
    """Circles inside another disc (of two equal discs, the later one)."""
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    inside = gap + radii[:, None] <= radii[None, :] + tol  # [i, j]: disc i lies in disc j
    np.fill_diagonal(inside, False)
    mutual = inside & inside.T
    index = np.arange(len(radii))
    return np.any(inside & (~mutual | (index[None, :] < index[:, None])), axis=1)


class _Segments:
    """Candidate straight edges: ends p and q; each end lies on circle `circle_*` (>= 0) at angle
    `angle_*`, or is the start (circle -1) or the target (circle -2)."""

    def __init__(self, p, q, circle_p, angle_p, circle_q, angle_q):
        self.p, self.q = p, q
        self.circle_p, self.angle_p, self.circle_q, self.angle_q = circle_p, angle_p, circle_q, angle_q
        self.length = np.linalg.norm(q - p, axis=-1)

    def select(self, mask):
        return _Segments(self.p[mask], self.q[mask], self.circle_p[mask], self.angle_p[mask],
                         self.circle_q[mask], self.angle_q[mask])


def _on_circle(centres, radii, index, angle):
    return centres[index] + radii[index, None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _candidate_segments(start, target, centres, radii) -> _Segments:
    """Start–T first, then the point–circle tangents, then the common tangents of every pair."""
    k = len(radii)
    p, q, circle_p, angle_p, circle_q, angle_q = [start[None]], [target[None]], [[-1]], [[0.0]], [[-2]], [[0.0]]

    circle = np.arange(k)
    for code, point in ((-1, start), (-2, target)):
        away = point - centres  # from each centre to the point
        gap = np.linalg.norm(away, axis=-1)
        towards = np.arctan2(away[:, 1], away[:, 0])
        spread = np.arccos(np.clip(radii / np.maximum(gap, 1e-300), -1.0, 1.0))
        for sign in (1.0, -1.0):
            angle = towards + sign * spread
            p.append(np.broadcast_to(point, (k, 2))), circle_p.append(np.full(k, code)), angle_p.append(np.zeros(k))
            q.append(_on_circle(centres, radii, circle, angle)), circle_q.append(circle), angle_q.append(angle)

    i, j = np.triu_indices(k, 1)
    between = centres[j] - centres[i]
    gap = np.linalg.norm(between, axis=-1)
    direction = np.arctan2(between[:, 1], between[:, 0])
    # The normal at the tangent point of circle i makes angle ±arccos((r_i ∓ r_j) / d) with the line of
    # centres: outer tangents (same normal on both circles), inner ones (opposite normals).
    outer = gap > np.abs(radii[i] - radii[j])
    inner = gap >= radii[i] + radii[j]
    for exists, ratio, flip in ((outer, (radii[i] - radii[j]), 0.0), (inner, (radii[i] + radii[j]), np.pi)):
        ii, jj = i[exists], j[exists]
        spread = np.arccos(np.clip(ratio[exists] / gap[exists], -1.0, 1.0))
        for sign in (1.0, -1.0):
            angle_i = direction[exists] + sign * spread
            angle_j = angle_i + flip
            p.append(_on_circle(centres, radii, ii, angle_i)), circle_p.append(ii), angle_p.append(angle_i)
            q.append(_on_circle(centres, radii, jj, angle_j)), circle_q.append(jj), angle_q.append(angle_j)
    return _Segments(np.concatenate(p), np.concatenate(q), np.concatenate(circle_p).astype(np.int64),
                     np.concatenate(angle_p), np.concatenate(circle_q).astype(np.int64), np.concatenate(angle_q))


PAIRS_PER_PASS = 1 << 21  # segment × disc pairs `_segments_blocked` tests at once: bounded memory


def _segments_blocked(p, q, centres, radii, tol):
    """(S,) True where segment p–q comes closer than r − tol to some disc's centre (the closest point of
    each segment to each centre), PAIRS_PER_PASS segment × disc pairs at a time: a world of N discs has
    about 2 N² candidate segments, so all S × N pairs at once would take 2 N³ numbers (gigabytes at 400)."""
    reach2 = np.maximum(radii - tol, 0.0) ** 2
    step = max(1, PAIRS_PER_PASS // max(len(radii), 1))
    blocked = np.zeros(len(p), bool)
    for first in range(0, len(p), step):
        a, b = p[first:first + step], q[first:first + step]
        along_x, along_y = (b - a)[:, 0:1], (b - a)[:, 1:2]  # (S, 1)
        to_x, to_y = centres[None, :, 0] - a[:, 0:1], centres[None, :, 1] - a[:, 1:2]  # (S, K)
        length2 = np.maximum(along_x ** 2 + along_y ** 2, 1e-300)
        t = np.clip((to_x * along_x + to_y * along_y) / length2, 0.0, 1.0)
        miss_x, miss_y = to_x - t * along_x, to_y - t * along_y
        blocked[first:first + step] = np.any(miss_x ** 2 + miss_y ** 2 < reach2, axis=1)
    return blocked


def _covered_arcs(centres, radii):
    """Half-width (K, K) and centre angle of the arc of circle i inside disc j (half-width 0 if none)."""
    between = centres[None] - centres[:, None]  # [i, j]: c_j − c_i
    gap = np.linalg.norm(between, axis=-1)
    r_i, r_j = radii[:, None], radii[None, :]
    overlap = (gap < r_i + r_j) & (gap > np.abs(r_i - r_j))
    with np.errstate(divide="ignore", invalid="ignore"):
        cosine = (r_i ** 2 + gap ** 2 - r_j ** 2) / (2.0 * r_i * gap)
    half = np.where(overlap, np.arccos(np.clip(np.where(overlap, cosine, 1.0), -1.0, 1.0)), 0.0)
    return half, np.arctan2(between[..., 1], between[..., 0])


def _free_arcs(node_circle, node_angle, centres, radii, tol):
    """Arc edges (u, v, circle, sweep) between consecutive nodes around each circle, counter-clockwise
    from u to v, those that no other disc covers (a covered arc starting inside the arc or over its
    start; the latter only guards round-off, a node inside a disc having no free segment)."""
    order = np.lexsort((node_angle, node_circle))
    circle, angle = node_circle[order], node_angle[order]
    n = len(order)
    index = np.arange(n)
    first = np.r_[True, circle[1:] != circle[:-1]]
    last = np.r_[circle[1:] != circle[:-1], True]
    group_start = np.maximum.accumulate(np.where(first, index, 0))
    following = np.where(last, group_start, index + 1)
    real = following != index  # a circle with one node has no arc
    u, v = index[real], following[real]
    circle, span = circle[u], (angle[v] - angle[u]) % TWO_PI
    angle = angle[u]

    half, middle = _covered_arcs(centres, radii)
    half, middle = half[circle], middle[circle]  # (A, K)
    with np.errstate(divide="ignore"):  # a circle of radius 0 (a point): any angle is within tolerance
        angular_tol = (tol / radii[circle])[:, None]
    start = (middle - half - angle[:, None]) % TWO_PI  # where the covered arc begins, seen from u
    covered = (half > angular_tol) & ((start < span[:, None] - angular_tol)
                                      | (start + 2.0 * half > TWO_PI + angular_tol))
    free = ~np.any(covered, axis=1)
    return order[u[free]], order[v[free]], circle[free], span[free]


def _a_star(u, v, w, to_goal, source, goal):
    """Distance from `source` to `goal` on the undirected graph of edges (u, v, w), and the edges of a
    shortest path in order, each as its index e (taken from u to v) or ~e (from v to u): A* (Dijkstra
    ordered by distance + `to_goal`, each node's straight-line distance to the goal). The heuristic is
    consistent, since no edge (a segment, or an arc, longer than its chord) is shorter than the straight
    line between its ends, so the first time the goal is taken its distance is the shortest."""
    edge = np.arange(len(u))
    tails, heads = np.concatenate([u, v]), np.concatenate([v, u])
    order = np.argsort(tails, kind="stable")
    heads = heads[order].tolist()
    weights = np.concatenate([w, w])[order].tolist()
    labels = np.concatenate([edge, ~edge])[order].tolist()
    bounds = np.searchsorted(tails[order], np.arange(len(to_goal) + 1)).tolist()
    to_goal = to_goal.tolist()
    distance = [np.inf] * len(to_goal)
    previous = [(-1, 0)] * len(to_goal)  # (node, edge label) it was reached from
    distance[source] = 0.0
    queue = [(to_goal[source], 0.0, source)]
    done = [False] * len(to_goal)
    while queue:
        _, d, node = heapq.heappop(queue)
        if done[node]:
            continue
        if node == goal:
            path = []
            while node != source:
                node, label = previous[node]
                path.append(label)
            return d, path[::-1]
        done[node] = True
        for e in range(bounds[node], bounds[node + 1]):
            head = heads[e]
            candidate = d + weights[e]
            if candidate < distance[head]:
                distance[head] = candidate
                previous[head] = (node, labels[e])
                heapq.heappush(queue, (candidate + to_goal[head], candidate, head))
    return np.inf, []
