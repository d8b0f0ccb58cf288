"""The shortest-path oracle's batch search: lazy A* over the tangent graph, compiled with Numba.

It computes the same length as `oracle.shortest_path` (the eager NumPy tangent graph, the plain
reference it is tested against) with the same tolerance rules (oracle's docstring), but builds only the
part of the graph that A* reaches: a 25-obstacle `paper` world costs about 35 µs instead of 1.6 ms.

- A state is an arrival on circle i along a tangent, with its turning sense σ (+1 counter-clockwise):
  a shortest path wraps i in the sense it arrived with and leaves along a tangent of the same sense
  (an outer tangent arrives at the next circle with sense σ, an inner one with −σ; the target has one
  tangent per sense). Its cost: the arc on i (radius × the angle swept, free only where no other disc
  covers it) plus the tangent segment.
- Each circle's departures (toward every other circle, and the target) are ordered once, at its first
  expansion, by a lower bound of what they add: the inner tangent's length (no tangent to that circle
  is shorter) + how far that circle lies from the target. Each expanded state pushes one cursor that
  walks that order: its key, g + the next bound, bounds every departure the state has not pushed yet,
  so A* meets each in time without building or pushing the ~2N tangents of every state; a departure's
  tangents (outer and inner, in the state's sense) are built when the cursor reaches it.
- Edges are checked lazily: a tangent segment is tested against the discs only when its arrival is
  popped (lazy A*: the first valid arrival popped at a node is its shortest, the heuristic — the
  straight-line distance to the target — being consistent).
- An arrival that an expanded one on the same circle and sense reaches at no greater cost by wrapping
  adds nothing (its departures are the other's, wrapped further), and is not expanded.

Every length agrees with `oracle.shortest_path` to round-off (tests/test_oracle.py).
"""

from __future__ import annotations

import functools
import math
import types

import numba as nb
import numpy as np

from orbital_jax.oracle.tangent_graph import RELATIVE_TOLERANCE, TWO_PI

_jit = nb.njit(cache=True, error_model="numpy")
INSERTION_SORT_MAX = 64  # departures `_order` sorts by insertion; more through a binary heap


@_jit
def _dist(ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    return math.sqrt(dx * dx + dy * dy)


@_jit
def _blocked(px, py, qx, qy, cx, cy, reach2):
    """Whether segment p–q comes closer than sqrt(reach2) to some centre (oracle._segments_blocked)."""
    ax, ay = qx - px, qy - py
    length2 = max(ax * ax + ay * ay, 1e-300)
    for m in range(len(cx)):
        tx, ty = cx[m] - px, cy[m] - py
        t = min(max((tx * ax + ty * ay) / length2, 0.0), 1.0)
        mx, my = tx - t * ax, ty - t * ay
        if mx * mx + my * my < reach2[m]:
            return True
    return False


@_jit
def _covered_arcs(i, cx, cy, rad, middle, half):
    """The arcs of circle i that other discs cover (oracle._covered_arcs), as (middle angle, half-width)
    in middle[i k:], half[i k:]; returns their count."""
    k = len(rad)
    n = i * k
    for j in range(k):
        if j != i and _crossing(cx, cy, rad, i, j):
            dx, dy = cx[j] - cx[i], cy[j] - cy[i]
            gap2 = dx * dx + dy * dy
            cosine = (rad[i] * rad[i] + gap2 - rad[j] * rad[j]) / (2.0 * rad[i] * math.sqrt(gap2))
            half[n] = math.acos(min(1.0, max(-1.0, cosine)))
            middle[n] = math.atan2(dy, dx)
            n += 1
    return n - i * k


@_jit
def _crossing(cx, cy, rad, i, j):
    """Whether circles i and j cross (each disc holds part of the other's circle)."""
    dx, dy = cx[j] - cx[i], cy[j] - cy[i]
    gap2 = dx * dx + dy * dy
    apart, sum_ = rad[i] - rad[j], rad[i] + rad[j]
    return apart * apart < gap2 < sum_ * sum_


@_jit
def _arc_free(i, first, span, arcs, middle, half, angular_tol):
    """Whether the counter-clockwise arc of circle i from angle `first` sweeping `span` is free of its
    `arcs`[i] covered arcs (`_covered_arcs`; oracle._free_arcs' test)."""
    k = len(arcs)
    for e in range(i * k, i * k + arcs[i]):
        if half[e] <= angular_tol:
            continue
        start = _turn(middle[e] - half[e] - first)
        if start < span - angular_tol or start + 2.0 * half[e] > TWO_PI + angular_tol:
            return False
    return True


@_jit
def _turn(x):
    """x % 2π for −4π ≤ x < 4π without a call to fmod (each step is exact, or rounds as % does)."""
    if x < 0.0:
        x += TWO_PI
        if x < 0.0:
            x += TWO_PI
    elif x >= TWO_PI:
        x -= TWO_PI
    return x


@_jit
def _sweep(theta_from, theta_to, sense):
    """The angle swept from theta_from to theta_to turning with `sense`, in [0, 2π), and where that arc
    starts counter-clockwise."""
    if sense > 0:
        return _turn(theta_to - theta_from), theta_from
    return _turn(theta_from - theta_to), theta_to


@_jit
def _tangent(px, py, cx, cy, r, sign):
    """The point where a tangent from (px, py) touches circle (cx, cy, r): the normal from the centre,
    turned by `sign` × arccos(r / distance) from the direction of the point."""
    ux, uy = px - cx, py - cy
    d = math.sqrt(ux * ux + uy * uy)
    a = min(1.0, r / d)
    b = sign * math.sqrt(max(0.0, 1.0 - a * a))
    return cx + r * (a * ux - b * uy) / d, cy + r * (b * ux + a * uy) / d


@_jit
def _push(key, entry, n, f, e):
    """Add entry e with key f to the binary heap of n entries (key, entry)."""
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if key[parent] <= f:
            break
        key[i], entry[i] = key[parent], entry[parent]
        i = parent
    key[i], entry[i] = f, e


@_jit
def _drop_top(key, entry, n):
    """Remove the top of the binary heap of n entries."""
    n -= 1
    f, e = key[n], entry[n]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        if child + 1 < n and key[child + 1] < key[child]:
            child += 1
        if f <= key[child]:
            break
        key[i], entry[i] = key[child], entry[child]
        i = child
    key[i], entry[i] = f, e


@_jit
def _wider(a, n):
    """Rows of a copied into n columns."""
    out = np.empty((a.shape[0], n), a.dtype)
    for r in range(a.shape[0]):  # by loops: a slice assignment compiles Numba's broadcasting, seconds of it
        for c in range(a.shape[1]):
            out[r, c] = a[r, c]
    return out


@_jit
def _a_star(sx, sy, tx, ty, cx, cy, rad, tol, reach2, beyond, entry_f, entry_i, state_f, state_i,
            circle_i, arc_f, order, bound, slot_last, closed, at):
    """`lengths_in_room`'s A*, all of it in the arrays it is handed, so that it stops when its heap entries or
    states are full (returning −1 or −2 before it pops the next entry) and goes on from there in larger
    ones. It returns the length otherwise. (Its arrays are never replaced inside the loop: Numba
    reference-counts an array variable reassigned in a loop at every turn, which cost a third of the
    search when the arrays grew in place.)"""
    k = len(rad)
    room, state_room = entry_f.shape[1], state_f.shape[1]
    # Each circle's departures in increasing lower bound (`_order`) and the arcs other discs cover
    # (`_covered_arcs`), once, at its first expansion: order[first[i]:first[i] + k] holds j (−1: the
    # target) at bound[...]; arcs[i] of them in middle[i k:], half[i k:].
    first, arcs, middle, half = circle_i[0], circle_i[1], arc_f[0], arc_f[1]
    # Expanded states (arrivals): circle, sense, angle, cost g, and the previous one of its slot
    # (slot 2i: circle i counter-clockwise, 2i + 1 clockwise; slot_last: its latest).
    s_theta, s_g, s_circle, s_sense, s_prev = state_f[0], state_f[1], state_i[0], state_i[1], state_i[2]
    # Heap entries: an arrival (a tangent p–q reaching `node` on `circle` with `sense`, at cost g; node
    # −1: the target), or a cursor (node −2; `circle` holds its state, `sense` the position of that
    # state's next departure in its circle's order). The binary heap (key, entry) orders them.
    e_px, e_py, e_qx, e_qy, e_g, heap_key = entry_f[0], entry_f[1], entry_f[2], entry_f[3], entry_f[4], entry_f[5]
    e_node, e_circle, e_sense, heap_entry = entry_i[0], entry_i[1], entry_i[2], entry_i[3]
    # Nodes (`closed` once popped): the start's tangent point 2j + (σ < 0); then
    # 2k + 4 (i k + j) + 2 (inner) + (σ < 0).
    lines = np.empty((2, 7))  # the (at most 2) tangents of one departure: p, q, node, circle, sense
    entries, heap, states, used = at[0], at[1], at[2], at[3]  # all 0 at the start

    if entries == 0:
        for j in range(2 * k):
            qx, qy = _tangent(sx, sy, cx[j // 2], cy[j // 2], rad[j // 2], 1.0 - 2.0 * (j % 2))  # +: arrives CCW
            e_px[entries], e_py[entries], e_qx[entries], e_qy[entries] = sx, sy, qx, qy
            e_g[entries] = _dist(sx, sy, qx, qy)
            e_node[entries], e_circle[entries], e_sense[entries] = j, j // 2, 1 - 2 * (j % 2)
            _push(heap_key, heap_entry, heap, e_g[entries] + _dist(qx, qy, tx, ty), entries)
            heap += 1
            entries += 1

    while heap > 0:
        if entries + 3 > room or states == state_room:  # a pop adds at most 3 entries and 1 state
            at[0], at[1], at[2], at[3] = entries, heap, states, used
            return -1.0 if entries + 3 > room else -2.0
        e = heap_entry[0]
        _drop_top(heap_key, heap_entry, heap)
        heap -= 1
        if e_node[e] == -2:  # a cursor: push its state's next departure, and move on
            st, pos = e_circle[e], e_sense[e]
            i, sense = s_circle[st], s_sense[st]
            j = order[first[i] + pos]
            count = _departure(i, j, sense, tx, ty, cx, cy, rad, lines)
            for a in range(count):
                node = int(lines[a, 4])
                if node >= 0 and closed[node]:
                    continue
                theta = math.atan2(lines[a, 1] - cy[i], lines[a, 0] - cx[i])
                span, start = _sweep(s_theta[st], theta, sense)
                if not _arc_free(i, start, span, arcs, middle, half, tol / rad[i]):
                    continue
                e_px[entries], e_py[entries], e_qx[entries], e_qy[entries] = lines[a, 0], lines[a, 1], lines[a, 2], lines[a, 3]
                e_g[entries] = s_g[st] + rad[i] * span + _dist(lines[a, 0], lines[a, 1], lines[a, 2], lines[a, 3])
                e_node[entries], e_circle[entries], e_sense[entries] = node, int(lines[a, 5]), int(lines[a, 6])
                _push(heap_key, heap_entry, heap, e_g[entries] + _dist(lines[a, 2], lines[a, 3], tx, ty), entries)
                heap += 1
                entries += 1
            if pos + 1 < k:
                e_node[entries], e_circle[entries], e_sense[entries] = -2, st, pos + 1
                _push(heap_key, heap_entry, heap, s_g[st] + bound[first[i] + pos + 1], entries)
                heap += 1
                entries += 1
            continue

        node = e_node[e]
        if node >= 0 and closed[node]:
            continue
        if _blocked(e_px[e], e_py[e], e_qx[e], e_qy[e], cx, cy, reach2):
            continue
        g = e_g[e]
        if node < 0:
            return g
        closed[node] = True
        i, sense = e_circle[e], e_sense[e]
        slot = 2 * i + (sense < 0)
        theta = math.atan2(e_qy[e] - cy[i], e_qx[e] - cx[i])
        dominated = False
        other = slot_last[slot]
        while other >= 0 and not dominated:
            span, start = _sweep(s_theta[other], theta, sense)
            dominated = s_g[other] + rad[i] * span <= g and _arc_free(i, start, span, arcs, middle, half, tol / rad[i])
            other = s_prev[other]
        if dominated:
            continue
        if first[i] < 0:
            first[i] = used
            _order(i, tx, ty, cx, cy, rad, beyond, order[used:used + k], bound[used:used + k])
            used += k
            arcs[i] = _covered_arcs(i, cx, cy, rad, middle, half)
        s_circle[states], s_sense[states], s_theta[states], s_g[states] = i, sense, theta, g
        s_prev[states], slot_last[slot] = slot_last[slot], states
        e_node[entries], e_circle[entries], e_sense[entries] = -2, states, 0
        _push(heap_key, heap_entry, heap, g + bound[first[i]], entries)
        heap += 1
        entries += 1
        states += 1
    return np.inf


@_jit
def _order(i, tx, ty, cx, cy, rad, beyond, order, bound):
    """Circle i's departures (j ≠ i, and −1 the target: k in all) by increasing lower bound of the
    segment + straight line to the target they add: the inner tangent's length (no tangent to j is
    shorter) + `beyond`[j]; for the target, its tangent's length."""
    k = len(rad)
    a = 0
    for j in range(-1, k):
        if j == i:
            continue
        if j < 0:
            ux, uy = tx - cx[i], ty - cy[i]  # products, not ** 2: the interpreter's pow may round otherwise
            key = math.sqrt(max(ux * ux + uy * uy - rad[i] * rad[i], 0.0))
        else:
            ux, uy, both = cx[j] - cx[i], cy[j] - cy[i], rad[i] + rad[j]
            key = math.sqrt(max(ux * ux + uy * uy - both * both, 0.0)) + beyond[j]
        order[a], bound[a] = j, key
        a += 1
    if k > INSERTION_SORT_MAX:  # through a binary heap, A*'s own (Numba's np.argsort compiled for seconds)
        key, item = np.empty(k), np.empty(k, np.int64)
        for a in range(k):
            _push(key, item, a, bound[a], order[a])
        for a in range(k):
            order[a], bound[a] = item[0], key[0]
            _drop_top(key, item, k - a)
        return
    for a in range(1, k):  # insertion sort: no allocation, fastest for a few dozen entries
        j, key = order[a], bound[a]
        b = a
        while b > 0 and bound[b - 1] > key:
            order[b], bound[b] = order[b - 1], bound[b - 1]
            b -= 1
        order[b], bound[b] = j, key


@_jit
def _departure(i, j, sense, tx, ty, cx, cy, rad, lines):
    """The tangents leaving circle i turning `sense` toward j (−1: the target), as rows of `lines`
    (p, q, arrival node, circle, sense); returns their count: 1 to the target; to a circle, the outer
    tangent (arriving with `sense`; if neither disc holds the other) and the inner one (arriving with
    −sense; if the discs are apart)."""
    k = len(rad)
    r = rad[i]
    if j < 0:  # leaving counter-clockwise toward a point is arriving at it clockwise, reversed
        px, py = _tangent(tx, ty, cx[i], cy[i], r, -float(sense))
        lines[0, 0], lines[0, 1], lines[0, 2], lines[0, 3] = px, py, tx, ty
        lines[0, 4], lines[0, 5], lines[0, 6] = -1, -1, 0
        return 1
    ex, ey = cx[j] - cx[i], cy[j] - cy[i]
    d = math.sqrt(ex * ex + ey * ey)
    ex, ey = ex / d, ey / d
    n = 0
    for inner in range(2):
        if (inner == 0 and not d > abs(r - rad[j])) or (inner == 1 and not d >= r + rad[j]):
            continue
        c = min(1.0, max(-1.0, ((r + rad[j]) if inner else (r - rad[j])) / d))
        s = -sense * math.sqrt(max(0.0, 1.0 - c * c))  # the normal at i: turned by −σ arccos(c) from c_i → c_j
        nx, ny = c * ex - s * ey, c * ey + s * ex
        flip = -1.0 if inner else 1.0  # the inner tangent touches j on the opposite normal
        lines[n, 0], lines[n, 1] = cx[i] + r * nx, cy[i] + r * ny
        lines[n, 2], lines[n, 3] = cx[j] + flip * rad[j] * nx, cy[j] + flip * rad[j] * ny
        lines[n, 4] = 2 * k + 4 * (i * k + j) + 2 * inner + (sense < 0)
        lines[n, 5], lines[n, 6] = j, -sense if inner else sense
        n += 1
    return n


@_jit
def _nested(cx, cy, rad, tol):
    """Circles inside another disc (of two equal discs, the later one): oracle._nested."""
    k = len(rad)
    inside = np.zeros(k, np.bool_)
    for i in range(k):
        for j in range(k):
            if i != j and not inside[i]:
                gap = _dist(cx[i], cy[i], cx[j], cy[j])
                if gap + rad[i] <= rad[j] + tol and (not gap + rad[j] <= rad[i] + tol or j < i):
                    inside[i] = True
    return inside


def lengths(start, target, obstacles, valid, radius):
    """(B,) shortest-path lengths of the robot's centre (inf: none), the worlds' obstacles (B, N, 3)
    where `valid` (B, N), inflated by `radius` (B,): as oracle.shortest_path world by world. (Plain
    Python around `lengths_in_room`: one compiled entry fewer to compile.)"""
    n = obstacles.shape[1]
    return lengths_in_room(start, target, obstacles, valid, radius, np.array([16 * n + 64, 4 * n + 16]))


@_jit
def lengths_in_room(start, target, obstacles, valid, radius, room):
    """`lengths`, its searches making room at first for room[0] heap entries and room[1] expanded states
    (doubled, in `room`, when a world needs more: a 25-obstacle world needs about 300 and 10).

    Per world: the length of the shortest path from its start to its target around the open discs, the
    valid obstacles inflated by the robot's radius (inf where an end lies inside one, or where no path
    exists), by A* (`_a_star`), which a search that runs out of heap entries or states resumes in arrays
    of twice the room. (One compiled function for the loop over worlds and the setup of each search: each
    level of compiled calls took LLVM another pass over the whole search.)"""
    out = np.empty(start.shape[0])
    n = obstacles.shape[1]
    # Each world's discs compacted into these by loops (Numba's fancy and boolean indexing compile for
    # seconds): the valid ones, then those no other disc holds.
    cx, cy, rad = np.empty(n), np.empty(n), np.empty(n)
    kx, ky, kr = np.empty(n), np.empty(n), np.empty(n)
    for w in range(start.shape[0]):
        count = 0
        for m in range(n):
            if valid[w, m]:
                cx[count], cy[count], rad[count] = obstacles[w, m, 0], obstacles[w, m, 1], obstacles[w, m, 2] + radius[w]
                count += 1
        sx, sy, tx, ty = start[w, 0], start[w, 1], target[w, 0], target[w, 1]
        scale = 1.0 + max(abs(sx), abs(sy), abs(tx), abs(ty))
        for m in range(count):
            scale = max(scale, 1.0 + max(abs(cx[m]), abs(cy[m]), rad[m]))
        tol = RELATIVE_TOLERANCE * scale
        out[w] = np.inf
        ends_free = True  # an end inside a disc: not passable
        for m in range(count):
            ends_free &= _dist(sx, sy, cx[m], cy[m]) >= rad[m] - tol and _dist(tx, ty, cx[m], cy[m]) >= rad[m] - tol
        if not ends_free:
            continue
        nested = _nested(cx[:count], cy[:count], rad[:count], tol)
        k = 0
        for m in range(count):
            if not nested[m]:
                kx[k], ky[k], kr[k] = cx[m], cy[m], rad[m]
                k += 1
        dx, dy, dr = kx[:k], ky[:k], kr[:k]
        reach2 = np.empty(k)
        for m in range(k):
            reach = max(dr[m] - tol, 0.0)
            reach2[m] = reach * reach
        if not _blocked(sx, sy, tx, ty, dx, dy, reach2):
            out[w] = _dist(sx, sy, tx, ty)
            continue
        beyond = np.empty(k)  # |c_j − T| − r_j: no point of circle j is nearer the target
        for j in range(k):
            beyond[j] = max(_dist(dx[j], dy[j], tx, ty) - dr[j], 0.0)
        room[0], room[1] = max(room[0], 2 * k + 3), max(room[1], 1)  # the start's tangents, a cursor's entries
        entry_f, entry_i = np.empty((6, room[0])), np.empty((4, room[0]), np.int64)
        state_f, state_i = np.empty((2, room[1])), np.empty((3, room[1]), np.int64)
        circle_i = np.empty((2, k), np.int64)
        for j in range(k):
            circle_i[0, j], circle_i[1, j] = -1, -1
        arc_f, order, bound = np.empty((2, k * k)), np.empty(k * k, np.int64), np.empty(k * k)
        slot_last = np.empty(2 * k, np.int64)
        for j in range(2 * k):
            slot_last[j] = -1
        closed = np.zeros(2 * k + 4 * k * k, np.bool_)
        at = np.zeros(4, np.int64)
        while True:
            found = _a_star(sx, sy, tx, ty, dx, dy, dr, tol, reach2, beyond, entry_f, entry_i, state_f, state_i,
                            circle_i, arc_f, order, bound, slot_last, closed, at)
            if found >= 0.0:
                out[w] = found
                break
            if found == -1.0:
                room[0] *= 2
                entry_f, entry_i = _wider(entry_f, room[0]), _wider(entry_i, room[0])
            else:
                room[1] *= 2
                state_f, state_i = _wider(state_f, room[1]), _wider(state_i, room[1])
    return out


def is_compiled(args) -> bool:
    """Whether `lengths_in_room` for the arguments `args` of `lengths` (and its room array) is compiled in
    this process or in Numba's cache beside this module (calling it then costs a load, not a compile)."""
    signature = tuple(nb.typeof(a) for a in (*args, np.zeros(2, np.int64)))
    dispatcher = lengths_in_room
    if signature in dispatcher.overloads:
        return True
    try:  # Dispatcher.compile's own test (Numba's cache API is not public: where it moves, say "no")
        return dispatcher._cache.load_overload(signature, dispatcher.targetctx) is not None
    except AttributeError:
        return False


@functools.cache
def interpreted():
    """`lengths` run by the Python interpreter: this module's functions as the Python they are compiled from,
    calling each other. The same lengths bit for bit (the same IEEE operations in the same order: Numba
    neither reorders nor fuses them without fastmath, and calls the C library's atan2 and acos as Python's
    math does; tests/test_oracle.py holds them to it), at 2–7 ms per 25-obstacle world, without the seconds
    Numba takes to compile the search. It raises where Numba's numpy error model gives inf or nan."""
    namespace = dict(globals())
    for name, value in globals().items():
        f = getattr(value, "py_func", value)  # a compiled function's Python, or a plain one of this module
        if isinstance(f, types.FunctionType) and f.__module__ == __name__:
            namespace[name] = types.FunctionType(f.__code__, namespace, f.__name__, f.__defaults__, f.__closure__)
    return namespace["lengths"]
