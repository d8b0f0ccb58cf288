"""Random world families, generated with `jax.random`, vectorised over worlds.

World i of a run is drawn from `fold_in(PRNGKey(seed), i)`, so it is the same whatever the chunk size,
device count, batch order or precision (x64 or not). Every family keeps the start and the target outside every circle of
influence (an obstacle whose circle holds the target would keep the orbital controller active for ever).

Families (the square is the paper's fig. 11 frame, x and y in [10, 26] m; start and target at opposite
corners, 1 m inside):
- `paper`: `num_obstacles` (25) obstacles, centres uniform in the square, radii uniform in [0.3, 0.8] m;
  obstacles may overlap each other, as random placement gives (our reading of §VI, see README).
- `sparse`: obstacles accepted one by one only if no two circles of influence overlap (so fewer than
  `num_obstacles` may fit: the rest of the slots stay invalid).
- `dense`: 1.6 × `num_obstacles` obstacles of radius [0.5, 1.2] m, overlaps allowed.
- `u-trap`: two U-shaped groups of 7 obstacles across the start–target line, each opening toward the
  robot, with random place and tilt, plus random obstacles filling the remaining slots.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp

from .types import Params, World

FAMILIES = ("paper", "sparse", "dense", "u-trap")
LOW, HIGH = 10.0, 26.0  # the square of fig. 11 [m]
START = (LOW + 1.0, LOW + 1.0)
TARGET = (HIGH - 1.0, HIGH - 1.0)
_CANDIDATES = 8  # candidate draws per slot for rejection sampling


def num_slots(family: str, num_obstacles: int) -> int:
    """Obstacle slots a family uses for `num_obstacles` (dense draws more)."""
    return int(math.ceil(1.6 * num_obstacles)) if family == "dense" else num_obstacles


def _clear_of_ends(centres, radii, params: Params):
    """Candidates whose circle of influence leaves the start and the target outside (with 5 cm to spare)."""
    r_infl = params.robot_radius + radii + params.margin + 0.05
    ends = jnp.array([START, TARGET])
    gaps = jnp.linalg.norm(centres[:, None, :] - ends[None], axis=-1)
    return jnp.all(gaps > r_infl[:, None], axis=-1)


def _first_accepted(accepted, centres, radii, n):
    """The first `n` accepted candidates as (n, 3) slots and their validity."""
    order = jnp.argsort(~accepted, stable=True)[:n]
    obstacles = jnp.concatenate([centres, radii[:, None]], axis=-1)[order]
    return obstacles, accepted[order]


def _random_obstacles(key, n, r_min, r_max, params, separated):
    """n obstacles by rejection from n·_CANDIDATES uniform draws; with `separated`, greedily keep only
    candidates whose circle of influence overlaps no earlier kept one."""
    m = n * _CANDIDATES
    k_xy, k_r = jax.random.split(key)
    centres = jax.random.uniform(k_xy, (m, 2), minval=LOW, maxval=HIGH)
    radii = jax.random.uniform(k_r, (m,), minval=r_min, maxval=r_max)
    ok = _clear_of_ends(centres, radii, params)
    if separated:
        r_infl = params.robot_radius + radii + params.margin
        reach = jnp.linalg.norm(centres[:, None] - centres[None], axis=-1) < r_infl[:, None] + r_infl[None]

        def keep(i, kept):
            clash = jnp.any(kept & reach[i] & (jnp.arange(m) < i))
            return kept.at[i].set(ok[i] & ~clash & (jnp.sum(kept) < n))

        ok = jax.lax.fori_loop(0, m, keep, jnp.zeros(m, bool))
    return _first_accepted(ok, centres, radii, n)


def _u_group(key, params):
    """Seven obstacles of radius 0.6 m in a U (three at the bottom, two on each arm) opening toward the
    start, centred near a random point of the start–target diagonal, tilted by up to ±30°."""
    k_s, k_t = jax.random.split(key)
    along = jax.random.uniform(k_s, minval=0.3, maxval=0.7)
    tilt = jax.random.uniform(k_t, minval=-math.pi / 6, maxval=math.pi / 6)
    start, target = jnp.array(START), jnp.array(TARGET)
    centre = start + along * (target - start)
    heading = jnp.arctan2(*(target - start)[::-1]) + tilt
    # U in its own frame: bottom across the way at x = +1.6, arms reaching back toward the robot.
    local = jnp.array([[1.6, -2.2], [1.6, 0.0], [1.6, 2.2], [0.0, -2.6], [0.0, 2.6], [-1.6, -2.6],
                       [-1.6, 2.6]])
    c, s = jnp.cos(heading), jnp.sin(heading)
    rotated = local @ jnp.array([[c, s], [-s, c]])
    return jnp.concatenate([centre + rotated, jnp.full((7, 1), 0.6)], axis=-1)


def _u_trap(key, n, params):
    k1, k2, k3 = jax.random.split(key, 3)
    groups = jnp.concatenate([_u_group(k1, params), _u_group(k2, params)])
    groups = groups[: min(n, len(groups))]
    rest, rest_valid = _random_obstacles(k3, n - len(groups), 0.3, 0.6, params, False) if n > len(
        groups) else (jnp.zeros((0, 3)), jnp.zeros((0,), bool))
    valid_groups = _clear_of_ends(groups[:, :2], groups[:, 2], params)
    return jnp.concatenate([groups, rest]), jnp.concatenate([valid_groups, rest_valid])


def _one_world(key, family: str, num_obstacles: int, params: Params) -> World:
    n = num_slots(family, num_obstacles)
    if family == "paper":
        obstacles, valid = _random_obstacles(key, n, 0.3, 0.8, params, False)
    elif family == "sparse":
        obstacles, valid = _random_obstacles(key, n, 0.3, 0.8, params, True)
    elif family == "dense":
        obstacles, valid = _random_obstacles(key, n, 0.5, 1.2, params, False)
    else:
        obstacles, valid = _u_trap(key, n, params)
    start, target = jnp.array(START), jnp.array(TARGET)
    heading = jnp.arctan2(target[1] - start[1], target[0] - start[0])
    return World(start, heading, target, jnp.asarray(params.target_radius, start.dtype),
                 jnp.where(valid[:, None], obstacles, 0.0), valid)


def generate(seed: int, indices, family: str = "paper", num_obstacles: int = 25,
             params: Params = Params()) -> World:
    """Worlds for the global world `indices` (a 1-D array) of run `seed`, batched on the leading axis."""
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; choose one of {', '.join(FAMILIES)}")
    if num_obstacles < 1:
        raise ValueError(f"--obstacles must be at least 1, got {num_obstacles}")
    # Drawn in 32 bits whatever the run's precision, then cast to it: `jax.random` draws other numbers in
    # float64, and a seed must give the same worlds with and without x64 (float32 values are exact there).
    with jax.enable_x64(False):
        batch = _generate(jnp.uint32(seed), jnp.asarray(indices, jnp.int32), params, family, num_obstacles)
    real = jnp.result_type(float)
    return jax.tree.map(lambda a: a.astype(real) if jnp.issubdtype(a.dtype, jnp.floating) else a, batch)


@partial(jax.jit, static_argnames=("family", "num_obstacles"))
def _generate(seed, indices, params: Params, family: str, num_obstacles: int) -> World:
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(indices)
    return jax.vmap(lambda k: _one_world(k, family, num_obstacles, params))(keys)
