"""The oracle over a batch of worlds: the lazy A* of `oracle.search` (Numba) on every world, and its compile
started beside a survey's first chunk. Numba is imported only when a search runs (a survey with
`--no-oracle`, or one that never reaches the oracle, does not pay for it)."""

from __future__ import annotations

import threading

import numpy as np

from orbital_jax.core.types import World


def compile_in_background() -> threading.Thread:
    """Compile the batch search (or load it from Numba's cache) in a thread: a survey starts it before its
    first chunk, whose JAX programs compile beside it (XLA and LLVM release the GIL), instead of after
    them. `shortest_paths` called meanwhile waits for it (Numba's compiler lock)."""
    world = np.zeros((1, 2)), np.ones((1, 2)), np.zeros((1, 1, 3)), np.zeros((1, 1), bool), np.zeros(1)

    def compile_search():
        from orbital_jax.oracle.search import (
            lengths,  # deferred: Numba, imported in this thread
        )

        lengths(*world)

    thread = threading.Thread(target=compile_search, name="orbital-jax-oracle-compile", daemon=True)
    thread.start()
    return thread


# The largest search (worlds × obstacle slots) the Python interpreter takes on (`search.interpreted`) while
# Numba has not compiled the search: 64 worlds of 25 obstacles, under half a second, where the compile
# takes about 9 s of one core (docs/speed.md).
INTERPRETED_WORK = 64 * 25


def shortest_paths(worlds: World, robot_radius: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`passable` (B,) bool and `length` (B,) float64 [m] of the shortest path of the robot's centre from
    start to target, among the valid obstacles inflated by `robot_radius` (a scalar, or one per world);
    `length` is inf where not passable. A single (unbatched) world gives 0-d arrays. A batch of at most
    INTERPRETED_WORK worlds × slots is searched by the interpreter while Numba's search is not compiled
    (the same lengths bit for bit), so a small survey on a fresh machine does not wait for the compile."""
    from orbital_jax.oracle import search  # deferred: Numba, imported only where the oracle runs

    start = np.asarray(worlds.start, np.float64)
    single = start.ndim == 1
    start = np.ascontiguousarray(start.reshape(-1, 2))
    batch = len(start)
    target = np.ascontiguousarray(np.asarray(worlds.target, np.float64).reshape(batch, 2))
    obstacles = np.ascontiguousarray(np.asarray(worlds.obstacles, np.float64).reshape(batch, -1, 3))
    valid = np.ascontiguousarray(np.asarray(worlds.valid, bool).reshape(batch, -1))
    radius = np.ascontiguousarray(np.broadcast_to(np.asarray(robot_radius, np.float64), (batch,)))
    args = start, target, obstacles, valid, radius
    length = None
    if obstacles.shape[0] * obstacles.shape[1] <= INTERPRETED_WORK and not search.is_compiled(args):
        try:
            with np.errstate(all="ignore"):
                length = search.interpreted()(*args)
        except (ArithmeticError, ValueError):  # where Numba's numpy error model gives inf or nan
            length = None
    if length is None:
        length = search.lengths(*args)
    passable = np.isfinite(length)
    if single:
        return passable[0], length[0]
    return passable, length
