"""Random world families, generated with `jax.random`, vectorised over worlds.

World i of a run is drawn from `fold_in(PRNGKey(seed), i)`, so it is the same whatever the chunk size,
device count, batch order or precision (x64 or not). Every family keeps the start and the target outside every circle of
influence (an obstacle whose circle holds the target would keep the orbital controller active for ever).

Families (the square is the paper's fig. 11 frame by default, x and y in [10, 26] m, side `size` = 16 m;
start and target at opposite corners, 1 m inside; a larger `size` keeps the lower corner at (10, 10)):
- `paper`: `obstacles` (25) obstacles, centres uniform in the square, radii uniform in [0.3, 0.8] m;
  obstacles may overlap each other, as random placement gives (our reading of §VI, see README).
- `sparse`: the same, but no two circles of influence may overlap (`max_overlap` = 0), so fewer than
  `obstacles` may fit: the rest of the slots stay invalid.
- `dense`: 1.6 × `obstacles` obstacles of radius [0.5, 1.2] m, overlaps allowed.
- `u-trap`: two U-shaped groups of 7 obstacles across the start–target line, each opening toward the
  robot, with random place and tilt, plus random obstacles of radius [0.3, 0.6] m filling the remaining
  slots.

A `Family` holds a family's parameters, the difficulty axis of a survey: `obstacles`, the radius range
`r_min`..`r_max` and `max_overlap`, the deepest two circles of influence may overlap,
R_I,i + R_I,j − |c_i − c_j| ≤ max_overlap [m] (candidates are kept greedily, in draw order; inf: no bound,
0: no overlap). Two obstacles leave the robot a gap of 2 (R_R + margin) − overlap between their surfaces,
so with the default margin the gap stays wider than the robot while the overlap is at most 2 · margin
= 1 m. The bound applies to the random obstacles (not to the U groups of `u-trap`). With `obstacle_speed`
> 0 every obstacle moves at that speed in a random direction, its centre reflecting at the square's
border (`motion`); the layout at t = 0 is the standing family's. Every world also carries its noise key
(`noise.world_key`). World i is drawn from
the same key at every point of a family sweep (common random numbers): the points differ only by what
their parameters change.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax.core.traces import traced
from orbital_jax.core.types import Motion, Params, World
from orbital_jax.sim.motion import random_velocities
from orbital_jax.sim.noise import NOISE_STREAM

FAMILIES = ("paper", "sparse", "dense", "u-trap")
FAMILY_PARAMS = ("obstacles", "r_min", "r_max", "max_overlap", "obstacle_speed", "size")


@dataclasses.dataclass(frozen=True)
class Family:
    """A world family and its parameters (the generator compiles once per name, obstacle count, and
    whether overlaps are bounded and obstacles move: `_Drawn`)."""

    name: str = "paper"
    obstacles: int = 25  # obstacles drawn (dense: 1.6 × as many slots)
    r_min: float = 0.3  # obstacle radius range [m]
    r_max: float = 0.8
    max_overlap: float = math.inf  # deepest overlap of two circles of influence [m]
    obstacle_speed: float = 0.0  # each obstacle's speed, in a random direction, reflecting at the square's border [m/s]
    size: float = 16.0  # the side of the square [m]; start and target 1 m inside its opposite corners

    @property
    def start(self) -> tuple[float, float]:
        """The robot's start [m], 1 m inside the square's lower corner."""
        return (LOW + 1.0, LOW + 1.0)

    @property
    def target(self) -> tuple[float, float]:
        """The target [m], 1 m inside the square's upper corner."""
        return (LOW + self.size - 1.0, LOW + self.size - 1.0)

    @property
    def slots(self) -> int:
        """Obstacle slots the family's worlds have."""
        return int(math.ceil(1.6 * self.obstacles)) if self.name == "dense" else self.obstacles

    def changes(self) -> dict:
        """The parameters that differ from the family's defaults."""
        default = make_family(self.name)
        return {k: getattr(self, k) for k in FAMILY_PARAMS if getattr(self, k) != getattr(default, k)}


_DEFAULTS = {"paper": {}, "sparse": {"max_overlap": 0.0}, "dense": {"r_min": 0.5, "r_max": 1.2},
             "u-trap": {"r_max": 0.6}}


def make_family(name: str = "paper", **changes) -> Family:
    """The family `name` with its default parameters, `changes` applied and checked."""
    if name not in FAMILIES:
        raise ValueError(f"unknown family {name!r}; choose one of {', '.join(FAMILIES)}")
    unknown = set(changes) - set(FAMILY_PARAMS)
    if unknown:
        raise ValueError(f"unknown family parameter {sorted(unknown)[0]!r}; known: {', '.join(FAMILY_PARAMS)}")
    f = Family(name, **{**_DEFAULTS[name], **changes})
    if not math.isfinite(f.obstacles) or f.obstacles != int(f.obstacles) or f.obstacles < 1:
        raise ValueError(f"obstacles must be a whole number of at least 1, got {f.obstacles}")
    if not 0 < f.r_min <= f.r_max < math.inf:
        raise ValueError(f"obstacle radii need 0 < r_min <= r_max, got r_min = {f.r_min}, r_max = {f.r_max}")
    if not f.max_overlap >= 0:
        raise ValueError(f"max_overlap must be >= 0 (inf for no bound), got {f.max_overlap}")
    if not 0 <= f.obstacle_speed < math.inf:
        raise ValueError(f"obstacle_speed must be finite and >= 0, got {f.obstacle_speed}")
    if not 4.0 <= f.size < math.inf:
        raise ValueError(f"size must be finite and at least 4 m (start and target 1 m inside opposite corners), "
                         f"got {f.size}")
    return dataclasses.replace(f, obstacles=int(f.obstacles), r_min=float(f.r_min), r_max=float(f.r_max),
                               max_overlap=float(f.max_overlap), obstacle_speed=float(f.obstacle_speed),
                               size=float(f.size))


LOW = 10.0  # the lower corner of the square (fig. 11's frame: [10, 26] m at the default size) [m]
_CANDIDATES = 8  # candidate draws per slot for rejection sampling


@partial(jax.tree_util.register_dataclass, data_fields=["r_min", "r_max", "max_overlap", "obstacle_speed", "high", "far"],
         meta_fields=["name", "slots", "bounded", "moving"])
@dataclasses.dataclass(frozen=True)
class _Drawn:
    """A Family as the generator reads it: what shapes the program static (the name, the slot count, and
    whether overlaps are bounded and obstacles move), its numbers traced float32 scalars, so that one
    program draws every point of a sweep of r_min, r_max, max_overlap, obstacle_speed or size. Each
    number is the float32 of the Python value a program compiled per point held as a constant (the
    corners computed in Python's float64, then rounded), so the worlds are the same bit for bit."""

    name: str
    slots: int
    bounded: bool  # max_overlap < inf
    moving: bool  # obstacle_speed > 0
    r_min: jax.Array
    r_max: jax.Array
    max_overlap: jax.Array
    obstacle_speed: jax.Array
    high: jax.Array  # LOW + size: the square's upper corner [m]
    far: jax.Array  # LOW + size − 1: the target's coordinates [m]

    @staticmethod
    def of(f: Family) -> _Drawn:
        numbers = (f.r_min, f.r_max, f.max_overlap, f.obstacle_speed, LOW + f.size, f.target[0])
        return _Drawn(f.name, f.slots, f.max_overlap != math.inf, f.obstacle_speed > 0, *map(np.float32, numbers))

    start = Family.start  # LOW + 1 on both axes, whatever the size

    @property
    def target(self):
        return (self.far, self.far)


def _clear_of_ends(centres, radii, params: Params, f: _Drawn):
    """Candidates whose circle of influence leaves the start and the target outside (with 5 cm to spare)."""
    r_infl = params.robot_radius + radii + params.margin + 0.05
    clear = jnp.ones(radii.shape, bool)
    for end_x, end_y in (f.start, f.target):
        # By coordinates: XLA's CPU code for a norm over a last axis of 2 took 60 % of a paper world's
        # generation; this is the same sum of two squares, so the same worlds.
        dx, dy = centres[:, 0] - end_x, centres[:, 1] - end_y
        clear &= jnp.sqrt(dx * dx + dy * dy) > r_infl
    return clear


def _first_accepted(accepted, centres, radii, n):
    """The first `n` accepted candidates as (n, 3) slots and their validity. The candidates are put
    accepted first, each part in draw order (the stable argsort of ~accepted), by scattering them to
    their running counts: XLA's CPU sort took half a paper world's generation."""
    m = accepted.shape[0]
    place = jnp.where(accepted, jnp.cumsum(accepted) - 1, jnp.sum(accepted) + jnp.cumsum(~accepted) - 1)
    order = jnp.zeros(m, jnp.int32).at[place].set(jnp.arange(m, dtype=jnp.int32), unique_indices=True)[:n]
    obstacles = jnp.stack([centres[order, 0], centres[order, 1], radii[order]], axis=-1)
    return obstacles, accepted[order]


def _random_obstacles(key, n, params, f: _Drawn):
    """n obstacles of family f by rejection from n·_CANDIDATES uniform draws in its square; with a finite
    `max_overlap`, greedily keep only candidates whose circle of influence overlaps no earlier kept one by
    more than it."""
    m = n * _CANDIDATES
    k_xy, k_r = jax.random.split(key)
    centres = jax.random.uniform(k_xy, (m, 2), minval=LOW, maxval=f.high)
    radii = jax.random.uniform(k_r, (m,), minval=f.r_min, maxval=f.r_max)
    ok = _clear_of_ends(centres, radii, params, f)
    if f.bounded:
        r_infl = params.robot_radius + radii + params.margin

        def keep(i, kept):
            # candidate i's overlaps, one row at a time: the m × m matrix is gigabytes for a thousand slots
            overlap = r_infl[i] + r_infl - jnp.linalg.norm(centres[i][None] - centres, axis=-1)
            clash = jnp.any(kept & (overlap > f.max_overlap) & (jnp.arange(m) < i))
            return kept.at[i].set(ok[i] & ~clash & (jnp.sum(kept) < n))

        ok = jax.lax.fori_loop(0, m, keep, jnp.zeros(m, bool))
    return _first_accepted(ok, centres, radii, n)


def _u_group(key, params, f: _Drawn):
    """Seven obstacles of radius 0.6 m in a U (three at the bottom, two on each arm) opening toward the
    start, centred near a random point of the start–target diagonal, tilted by up to ±30°."""
    k_s, k_t = jax.random.split(key)
    along = jax.random.uniform(k_s, minval=0.3, maxval=0.7)
    tilt = jax.random.uniform(k_t, minval=-math.pi / 6, maxval=math.pi / 6)
    start, target = jnp.array(f.start), jnp.array(f.target)
    centre = start + along * (target - start)
    heading = jnp.arctan2(*(target - start)[::-1]) + tilt
    # U in its own frame: bottom across the way at x = +1.6, arms reaching back toward the robot.
    local = jnp.array([[1.6, -2.2], [1.6, 0.0], [1.6, 2.2], [0.0, -2.6], [0.0, 2.6], [-1.6, -2.6],
                       [-1.6, 2.6]])
    c, s = jnp.cos(heading), jnp.sin(heading)
    rotated = local @ jnp.array([[c, s], [-s, c]])
    return jnp.concatenate([centre + rotated, jnp.full((7, 1), 0.6)], axis=-1)


def _u_trap(key, f: _Drawn, params):
    k1, k2, k3 = jax.random.split(key, 3)
    n = f.slots
    groups = jnp.concatenate([_u_group(k1, params, f), _u_group(k2, params, f)])
    groups = groups[: min(n, len(groups))]
    if n > len(groups):
        rest, rest_valid = _random_obstacles(k3, n - len(groups), params, f)
    else:
        rest, rest_valid = jnp.zeros((0, 3)), jnp.zeros((0,), bool)
    valid_groups = _clear_of_ends(groups[:, :2], groups[:, 2], params, f)
    return jnp.concatenate([groups, rest]), jnp.concatenate([valid_groups, rest_valid])


def _one_world(key, f: _Drawn, params: Params) -> World:
    if f.name == "u-trap":
        obstacles, valid = _u_trap(key, f, params)
    else:
        obstacles, valid = _random_obstacles(key, f.slots, params, f)
    start, target = jnp.array(f.start), jnp.array(f.target)
    heading = jnp.arctan2(target[1] - start[1], target[0] - start[0])
    moving = None
    if f.moving:
        moving = Motion(random_velocities(key, valid, f.obstacle_speed, start.dtype),
                        jnp.stack([LOW, LOW, f.high, f.high]).astype(start.dtype))
    return World(start, heading, target, jnp.asarray(params.target_radius, start.dtype),
                 jnp.where(valid[:, None], obstacles, 0.0), valid,
                 jax.random.key_data(jax.random.fold_in(key, NOISE_STREAM)), moving)


# The generator compiles for batches of these sizes only: a batch of n worlds is drawn as the smallest
# power of two ≥ max(n, MIN_BATCH) (world i does not depend on its batch, `_generate`) and cut to n, so
# that the surveys, their tests and failures.json's rebuilds share a few programs (each took 1.5–5 s to
# compile) instead of one per world count; a padding world costs ~8 µs.
MIN_BATCH = 64


def batch_size(count: int) -> int:
    """The compiled batch size that holds `count` worlds."""
    return max(MIN_BATCH, 1 << max(count - 1, 0).bit_length())


def generate(seed: int, indices, family: str | Family = "paper", num_obstacles: int = 25,
             params: Params = Params()) -> World:
    """Worlds for the global world `indices` (a 1-D array) of run `seed`, batched on the leading axis, as
    NumPy arrays: `family` a name (with `num_obstacles` obstacles) or a `Family`."""
    if isinstance(family, str):
        if num_obstacles < 1:
            raise ValueError(f"--obstacles must be at least 1, got {num_obstacles}")
        family = make_family(family, obstacles=num_obstacles)
    indices = np.asarray(indices, np.int64).reshape(-1)
    count = len(indices)
    padded = np.concatenate([indices, np.full(batch_size(count) - count, indices[-1] if count else 0)])
    # Only the params that place the obstacles and the target are read, as float32 scalars: the program
    # is the same whatever types the caller's params have.
    ends = tuple(np.float32(getattr(params, k)) for k in ("robot_radius", "margin", "target_radius"))
    # Drawn in 32 bits whatever the run's precision, then cast to it: `jax.random` draws other numbers in
    # float64, and a seed must give the same worlds with and without x64 (float32 values are exact there).
    with jax.enable_x64(False):
        batch = _generate(jnp.uint32(seed), jnp.asarray(padded, jnp.int32), ends, _Drawn.of(family))
    real = np.dtype(jnp.result_type(float))
    return jax.tree.map(lambda a: np.asarray(a)[:count].astype(real if np.issubdtype(a.dtype, np.floating) else a.dtype),
                        batch)


@jax.jit
def _generate(seed, indices, ends, family: _Drawn) -> World:
    traced("worlds")
    robot_radius, margin, target_radius = ends
    params = Params().replace(robot_radius=robot_radius, margin=margin, target_radius=target_radius)
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(indices)
    return jax.vmap(lambda k: _one_world(k, family, params))(keys)
