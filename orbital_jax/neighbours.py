"""Candidate lists: each world's step reads only the obstacles that can matter before the next rebuild.

The neighbour lists of molecular dynamics (jax-md's `partition.neighbor_list`), for obstacles. At a
rebuild, a full pass over the world's N obstacle slots lists, in increasing slot order, every obstacle
that can change the period's outcome until the robot has moved `skin` metres:

- Algorithm 1's test: D_i ≤ R_I,i + skin, D_i the distance from the centre to the segment [p, T]
  (orbital) or to p (reactive). The distance from a fixed point to [p, T] changes by at most the robot's
  displacement (the segment's points λp + (1 − λ)T move by λ|Δp|), and to p by exactly that, so an
  obstacle left out is not constrained before the robot has moved `skin`.
- the clearance: obstacles whose gap D_RO,i − R_R − R_O,i is within 2 skin of the least gap, or within
  one skin of the run's least clearance so far, m, whichever is lower. The obstacle nearest the robot at
  any later pose within `skin` was within 2 skin of the least gap; an obstacle more than a skin above m
  stays above m, so it changes neither `min_clearance` nor the penetration, and a collision with it
  (gap < 0, so m < 0) comes after the first one. The running metrics fold the same values as the full
  pass's.
- the obstacle avoided in the previous period (Rule 2's overlap test reads it).

Moving obstacles count their own displacement in: the list holds while |p − p_build| + s_max t ≤ skin,
s_max the fastest obstacle's speed and t the time since the build. The step then runs on the *view*, a
`World` of the K listed slots (`view`): every per-obstacle quantity is the full pass's, element for
element, and every reduction over obstacles is a minimum, an `any` or a first index in slot order, so
the outcomes are the full pass's bit for bit.

A rebuild happens at the start of each block of `survey.REFILL_EVERY` periods (when the survey refills
its slots, every slot at once: no branch), so `skin` = (v_max + s_max) dt · `survey.LIST_PERIODS` (a
block and one period more: the block's last pose, which the outcome judges on the view) covers a block
for any configuration whose speed stays within v_max. A list that overflows (more than K listed), or a
run that moves farther than `skin` within a block (the free attraction has no speed bound), is detected
and reported (`stale`), never used silently: the survey recomputes those worlds with the full pass.

Only the paper's planner without noise reads nothing but these obstacles (`supported`): the orbital-plus
mechanisms read whole obstacle groups and a per-world N × N geometry, the potential field sums over every
obstacle (in a different order over K slots than over N), the dynamic window's reach is its horizon, and
the perception noise draws one number per slot (K draws are not the N draws).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import jax
import jax.numpy as jnp

from . import motion, perception
from .noise import Noise
from .types import Params, World

SLACK = 1e-4  # [m] added to the listing radii (with 64 ulps of the coordinates): a rounding never matters


def supported(planner, noise: Noise) -> bool:
    """Whether candidate lists give the full pass's results for `planner` with `noise` (the docstring)."""
    from .planners.orbital import Orbital

    return planner == Orbital() and noise == Noise()


def fastest(world: World):
    """The speed of the world's fastest obstacle [m/s] (0 when none moves)."""
    if world.motion is None:
        return 0.0
    return jnp.max(jnp.hypot(world.motion.velocity[:, 0], world.motion.velocity[:, 1]), axis=0)


def skin(params: Params, world: World, periods: int):
    """How far the robot (at v_max) and the fastest obstacle together move in `periods` periods [m]."""
    return (params.v_max + fastest(world)) * params.dt * periods


def listed(p, t, world: World, params: Params, previous, reach, least=jnp.inf):
    """(N, ...) bool: the obstacle slots a list built at position p after t periods holds for `reach`
    metres of displacement (the docstring's three criteria); `previous` the obstacle slot avoided in the
    previous period (−1 if none), `least` the run's least clearance so far (`Metrics.min_clearance`)."""
    now = motion.world_at(world, t, params.dt)
    d_ro, _, _, d_seg, r_infl = perception.perceive(p, now, params)
    # A distance computed in the run's precision is off by a few ulps of the coordinates (hundreds of
    # metres in a large world: 1e-4 m in float32), so the radii get that much more too.
    scale = jnp.max(jnp.abs(world.target), axis=0) + jnp.max(jnp.abs(p), axis=0) + reach
    radius = reach + SLACK + 64.0 * jnp.finfo(world.obstacles.dtype).eps * scale
    constrained = jnp.where(params.orbital, d_seg, d_ro) <= r_infl + radius
    gap = jnp.where(now.valid, d_ro - params.robot_radius - now.obstacles[:, 2], jnp.inf)
    nearest = gap <= jnp.minimum(jnp.min(gap, axis=0) + 2.0 * radius, least + radius)
    n = world.valid.shape[0]
    index = jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (world.valid.ndim - 1))
    return world.valid & (constrained | nearest | (index == previous))


def compact(mask, capacity: int):
    """The first `capacity` slots where `mask` (N, ...) holds, in increasing order, as (capacity, ...)
    int32 slot indices, whether each entry is one (fewer than `capacity` listed: the rest are padding, slot
    N − 1) and how many slots `mask` holds. Entry j is the first slot where the running count of `mask`
    reaches j + 1, found by a branch-free binary search on that count (log2 N gathers per entry)."""
    n = mask.shape[0]
    # (N, ...), nondecreasing along the slots; an associative scan: XLA's CPU cumsum is a quadratic reduce-window
    count = jax.lax.associative_scan(jnp.add, mask.astype(jnp.int32), axis=0)
    wanted = jnp.arange(1, capacity + 1, dtype=jnp.int32).reshape((capacity,) + (1,) * (mask.ndim - 1))
    wanted = jnp.broadcast_to(wanted, (capacity,) + mask.shape[1:])
    lo, hi = jnp.zeros_like(wanted), jnp.full_like(wanted, n)
    for _ in range(max(1, math.ceil(math.log2(n + 1)))):
        mid = (lo + hi) // 2
        short = jnp.take_along_axis(count, jnp.minimum(mid, n - 1), axis=0, mode="promise_in_bounds") < wanted
        lo, hi = jnp.where(short, mid + 1, lo), jnp.where(short, hi, mid)
    total = count[-1]
    return jnp.minimum(lo, n - 1), wanted <= total, total


def view(world: World, ids, present) -> World:
    """The world of the listed slots `ids` (K, ...) only (`present`: the entry is a listed slot, not
    padding), in their order: what the step reads between two rebuilds."""
    def rows(a):  # (N, c, ...) -> (K, c, ...): the listed rows of a per-obstacle table
        return jnp.take_along_axis(a, ids[:, None], axis=0, mode="promise_in_bounds")

    moving = None
    if world.motion is not None:
        moving = dataclasses.replace(world.motion, velocity=rows(world.motion.velocity))
    valid = jnp.take_along_axis(world.valid, ids, axis=0, mode="promise_in_bounds") & present
    return dataclasses.replace(world, obstacles=rows(world.obstacles), valid=valid, motion=moving)


def to_view(index, ids):
    """A slot index of the world (−1: none) as the entry of the view that holds it (−1 if none does)."""
    hit = ids == index[None]
    k = jnp.argmax(hit, axis=0).astype(jnp.int32)
    return jnp.where((index >= 0) & jnp.any(hit, axis=0), k, -1)


def from_view(index, ids):
    """An entry of the view (−1: none) as the world's slot index."""
    k = jnp.maximum(index, 0)
    slot = jnp.take_along_axis(ids, k[None], axis=0, mode="promise_in_bounds")[0]
    return jnp.where(index >= 0, slot, -1)


def stale(p, t, origin, t0, world: World, params: Params, reach):
    """Whether a list built at `origin` after `t0` periods may miss an obstacle at position p after t
    periods: the robot and the fastest obstacle have together moved farther than `reach`."""
    moved = jnp.hypot(p[0] - origin[0], p[1] - origin[1]) + fastest(world) * (t - t0) * params.dt
    return moved > reach


def capacity_for(slots: int, density: float, side: float, r_max: float, params: Params, orbital: bool,
                 periods: int, speed: float = 0.0) -> int:
    """A list capacity K for worlds of `slots` obstacle slots at `density` obstacles per m² in a square of
    `side` metres whose obstacles move at up to `speed` m/s: the expected count of obstacles within R_I +
    skin of the longest segment [p, T] (the square's diagonal; for reactive activation, within R_R +
    R_O + margin + 2 skin of p, which holds the clearance band near obstacles), at the largest radius, plus
    four standard deviations (a Poisson count) and 8, rounded up to a multiple of 8 and at most `slots`."""
    skin = (float(params.v_max) + speed) * float(params.dt) * periods
    reach = float(params.robot_radius) + r_max + float(params.margin) + skin * (1.0 if orbital else 2.0)
    length = math.sqrt(2.0) * side if orbital else 0.0
    mean = density * (2.0 * reach * length + math.pi * reach * reach)
    k = int(math.ceil((mean + 4.0 * math.sqrt(mean) + 8.0) / 8.0)) * 8
    return min(k, slots)


def auto_capacities(family, params: Sequence[Params], periods: int) -> dict | None:
    """The capacities of `capacity_for` for a `worlds.Family`'s orbital and reactive configurations
    (`survey.run`'s `lists`; the largest over the configurations' `params`), each kept only where it is at
    most half the family's slots (above, the rebuilds and a program of its own cost more than the slots
    saved); None if neither is."""
    density = family.slots / family.size ** 2
    capacities = {orbital: max(capacity_for(family.slots, density, family.size, family.r_max, p, orbital, periods,
                                            family.obstacle_speed) for p in params)
                  for orbital in (True, False)}
    return {orbital: k for orbital, k in capacities.items() if 2 * k <= family.slots} or None


def rebuild(states, rows: World, params: Params, previous, capacity: int, reach):
    """Every slot's list and view at once, from `rows`: each slot's world with its slot axis first
    (obstacles (slots, N, 3)), so that a world's N obstacles lie together and the listing pass, the count
    and the search run along them; `states`, `params`, `previous` and `reach` are the survey's, slot axis
    last. Returns the views (slot axis last, `view`), the listed slots (K, slots) and how many each world
    lists."""
    def one(pose, t, least, world, params, previous, reach):
        ids, present, total = compact(listed(pose[:2], t, world, params, previous, reach, least), capacity)
        return view(world, ids, present), ids, total

    seen, ids, total = jax.vmap(one, in_axes=(1, 0, 0, 0, 0, 0, 0))(states.pose, states.t, states.metrics.min_clearance,
                                                                   rows, params, previous, reach)
    return jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), seen), ids.T, total

