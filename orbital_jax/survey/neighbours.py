"""Candidate lists: each world's step reads only the obstacles that can matter before the next rebuild.

The neighbour lists of molecular dynamics (jax-md's `partition.neighbor_list`), for obstacles. At a
rebuild, a full pass over the world's N obstacle slots lists, in increasing slot order, every obstacle
that can change the period's outcome until the robot has moved `skin` metres:

- Algorithm 1's test: D_i ≤ R_I,i + skin, D_i the distance from the centre to the segment [p, T]
  (orbital) or to p (reactive). The distance from a fixed point to [p, T] changes by at most the robot's
  displacement (the segment's points p + λ(T − p) move by (1 − λ)|Δp|), and to p by exactly that, so an
  obstacle left out is not constrained before the robot has moved `skin`. Of those, only obstacles
  whose nearness n_i (Rule 1's key, D_RO,i − R_I,i) is within 2 skin of the least nearness of a *firm*
  obstacle, one constrained at every pose within the skin (D_i + (1 − λ_i) skin ≤ R_I,i, λ_i the place
  along [p, T] nearest the centre; D_i + skin ≤ R_I,i for moving obstacles or reactive activation):
  Rule 1 picks no obstacle of a larger nearness than a constrained one, and nearness moves by at most
  the displacement.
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

The lists come in tiers (`Tiers`): tier 0 is rebuilt from the N slots at the start of each refill
interval of the survey (every slot at once: no branch), each further tier from the view of the one before,
more often, and the step reads the last one. A tier listed from the view of a tier whose skin covers its
own is exact too: what can matter within the inner skin is on the outer view, and the minima the
criteria take over that view (the least gap, the least firm nearness) are the full pass's or larger,
which only lists more. A tier rebuilt every P periods has `skin` = (v_max + s_max) dt (P + 1) (the interval and
one period more: its last pose, which the outcome judges on the last tier's view), which covers the
interval for any configuration whose speed stays within v_max. A list that overflows (more than its K
listed), or a run that moves farther than a tier's skin within its interval (the free attraction has no
speed bound), is detected and reported (`stale`), never used silently: the survey recomputes those worlds
with the full pass.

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

from orbital_jax.core.types import Params, World
from orbital_jax.method import perception
from orbital_jax.planners.base import ListedPlanner
from orbital_jax.sim import motion
from orbital_jax.sim.noise import Noise
from orbital_jax.worlds.families import generate

SLACK = 1e-4  # [m] added to the listing radii (with 64 ulps of the coordinates): a rounding never matters


def supported(planner, noise: Noise) -> bool:
    """Whether candidate lists give the full pass's results for `planner` with `noise` (the docstring)."""

    return isinstance(planner, ListedPlanner) and planner.exact_on_lists and noise == Noise()


def fastest(world: World):
    """The speed of the world's fastest obstacle [m/s] (0 when none moves)."""
    if world.motion is None:
        return 0.0
    return jnp.max(jnp.hypot(world.motion.velocity[:, 0], world.motion.velocity[:, 1]), axis=0)


def skin(params: Params, world: World, periods):
    """How far the robot (at v_max) and the fastest obstacle together move in `periods` periods [m]
    (`periods` may be traced)."""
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
    distance = jnp.where(params.orbital, d_seg, d_ro)
    # Rule 1 picks, at every pose within `reach`, an obstacle no farther (nearness) than any obstacle that
    # is constrained at all of them ('firm'), so only obstacles within 2 reach of the least firm nearness
    # can be picked. The segment's nearest point to a centre, p + λ(T − p), moves by (1 − λ)|Δp|: far
    # along the segment an obstacle stays constrained (a moving one moves itself: no such factor).
    slack = 2.0 * (radius - reach)
    if world.motion is None:
        drift = jnp.where(params.orbital, 1.0 - perception.segment_fraction(p, now), 1.0)
    else:
        drift = 1.0
    firm = now.valid & (distance + drift * reach + slack <= r_infl)
    nearness = d_ro - jnp.where(params.rule1_edge, r_infl, 0.0)
    bound = jnp.min(jnp.where(firm, nearness, jnp.inf), axis=0)
    constrained = (distance <= r_infl + radius) & (nearness <= bound + 2.0 * radius)
    gap = jnp.where(now.valid, d_ro - params.robot_radius - now.obstacles[:, 2], jnp.inf)
    nearest = gap <= jnp.minimum(jnp.min(gap, axis=0) + 2.0 * radius, least + radius)
    n = world.valid.shape[0]
    index = jnp.arange(n, dtype=jnp.int32).reshape((n,) + (1,) * (world.valid.ndim - 1))
    return world.valid & (constrained | nearest | (index == previous))


def compact(mask, capacity: int):
    """The first `capacity` slots where `mask` (N, ...) holds, in increasing order, as (capacity, ...)
    int32 slot indices, whether each entry is one (fewer than `capacity` listed: the rest are padding, slot
    N − 1) and how many slots `mask` holds.

    The mask is packed into 32-bit words (slot 32 w + b at bit b of word w), so the running count is
    over N / 32 word population counts, not over N slots. Entry j (rank j) lies in the first word whose
    running count exceeds j (a comparison against every word's: no gather), at the bit where that word's
    count from its low end reaches the remaining rank (a branch-free select in five halvings)."""
    n = mask.shape[0]
    words = -(-n // 32)
    batch = mask.shape[1:]
    lanes = (1,) * len(batch)
    bits = jnp.pad(mask, ((0, 32 * words - n),) + ((0, 0),) * len(batch)).reshape((words, 32) + batch)
    shift = jnp.arange(32, dtype=jnp.uint32).reshape((1, 32) + lanes)
    word = jnp.sum(bits.astype(jnp.uint32) << shift, axis=1, dtype=jnp.uint32)  # disjoint bits: the sum is an or
    count = jax.lax.population_count(word).astype(jnp.int32)
    upto = jnp.cumsum(count, axis=0)  # (words, ...) the slots listed up to each word's end
    total = upto[-1]
    rank = jnp.arange(capacity, dtype=jnp.int32).reshape((capacity,) + lanes)
    w = jnp.minimum(jnp.sum(upto[None] <= rank[:, None], axis=1, dtype=jnp.int32), words - 1)
    w = jnp.broadcast_to(w, (capacity,) + batch)
    held = jnp.take_along_axis(word, w, axis=0, mode="promise_in_bounds")
    r = rank - jnp.take_along_axis(upto - count, w, axis=0, mode="promise_in_bounds")  # rank within the word
    bit = jnp.zeros_like(r)
    for width in (16, 8, 4, 2, 1):  # the r-th set bit: skip the low `width` bits when they hold at most r
        low = jax.lax.population_count((held >> bit.astype(jnp.uint32)) & jnp.uint32((1 << width) - 1))
        skip = r >= low.astype(jnp.int32)
        r, bit = jnp.where(skip, r - low.astype(jnp.int32), r), jnp.where(skip, bit + width, bit)
    present = rank < total
    return jnp.where(present, 32 * w + bit, n - 1), present, total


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


PROBE_WORLDS, PROBE_POSES = 64, 16  # the sample `occupancy` measures a family's lists on
HEADROOM = 1.25  # capacity over the most obstacles the sample listed (jax-md's capacity_multiplier)


@jax.jit
def _counts(positions, batch: World, params: Params, periods):
    """(poses, worlds) how many obstacles `listed` holds at each position of each world of `batch`."""
    def one(p, world):
        return jnp.sum(listed(p, 0, world, params, jnp.int32(-1), skin(params, world, periods)), axis=0)

    return jax.vmap(jax.vmap(one), in_axes=(0, None))(positions, batch)


def occupancy(batch: World, params: Params, periods: int, poses: int = PROBE_POSES) -> int:
    """The most obstacles a list of a skin of `periods` periods holds (`listed` at t = 0, nothing avoided
    before, no clearance yet) at `poses` positions per world of `batch` (leading axis), drawn uniformly on
    the rectangle between each world's start and target from a fixed stream: the same batch and params
    always give the same count."""
    start, target = jnp.asarray(batch.start), jnp.asarray(batch.target)
    u = jax.random.uniform(jax.random.key(0), (poses,) + start.shape, start.dtype)
    return int(jnp.max(_counts(start + u * (target - start), batch, params, periods)))


def capacity(count: int, slots: int) -> int:
    """A list capacity for a measured `count`: HEADROOM times it plus 8, rounded up to a multiple of 8,
    at most `slots`."""
    return min(slots, int(math.ceil((HEADROOM * count + 8.0) / 8.0)) * 8)


TIERED = (128, 16)  # the rebuild intervals of `auto_capacities`'s two tiers [periods] (docs/benchmarks.md)
# Fewer slots get no lists from `auto_capacities` (and no probe, which costs compiles): a pass over them
# costs little, and none of the four families at the paper's density lists below half of 56 slots.
MIN_SLOTS = 64


def auto_capacities(family, params: Sequence[Params], single: int) -> dict | None:
    """The candidate lists (`survey.run`'s `lists`, `Tiers`) of a `worlds.Family`'s orbital and reactive
    configurations. Two tiers rebuilt every TIERED periods where the outer one holds at most half the
    family's slots, else one tier rebuilt every `single` periods (the survey's refill interval) where it
    holds at most half, else none (above, the rebuilds and a program of its own cost more than the slots
    saved); None if no activation gets lists. Each capacity is `capacity` of the `occupancy` of
    PROBE_WORLDS worlds of the family (seed 0) with that tier's skin (its interval and one period more:
    the last pose), the largest over the configurations' `params`. A run that lists more than its
    capacity somewhere is not wrong, only slower: `survey` recomputes it. None below MIN_SLOTS slots."""

    if family.slots < MIN_SLOTS:
        return None
    sample = generate(0, jnp.arange(PROBE_WORLDS), family, params=params[0])

    def tiers(orbital: bool, periods) -> Tiers | None:
        capacities = tuple(capacity(max(occupancy(sample, p.replace(orbital=orbital), q + 1) for p in params),
                                    family.slots) for q in periods)
        return Tiers(capacities, periods) if 2 * capacities[0] <= family.slots else None

    chosen = {orbital: tiers(orbital, TIERED) or tiers(orbital, (single,)) for orbital in (True, False)}
    return {orbital: t for orbital, t in chosen.items() if t is not None} or None


def rebuild(states, rows: World, params: Params, previous, capacity: int, reach, slots_last: bool = True):
    """Every slot's list and view at once, from `rows`: each slot's world (or the view of its list one tier
    out) with its slot axis first (obstacles (slots, N, 3)), so that a world's N obstacles lie together and
    the listing pass, the count and the search run along them; `states`, `params`, `previous` and `reach`
    are the survey's, slot axis last. Returns the views (slot axis last, `view`, what the step reads; or
    first, what a tier further in is rebuilt from), the listed slots (K, slots) and how many each world
    lists."""
    def one(pose, t, least, world, params, previous, reach):
        ids, present, total = compact(listed(pose[:2], t, world, params, previous, reach, least), capacity)
        return view(world, ids, present), ids, total

    seen, ids, total = jax.vmap(one, in_axes=(1, 0, 0, 0, 0, 0, 0))(states.pose, states.t, states.metrics.min_clearance,
                                                                   rows, params, previous, reach)
    if slots_last:
        seen = jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), seen)
    return seen, ids.T, total


@dataclasses.dataclass(frozen=True)
class Tiers:
    """The candidate lists of a survey program (static): tier i holds at most `capacities[i]` obstacles and
    is rebuilt every `periods[i]` periods from the view of tier i − 1 (tier 0 from the world's N slots).
    Tier 0's interval is the survey's refill interval and each interval is a multiple of the next; the step
    reads the last tier. A tier further in is cheaper to rebuild (it lists from K, not N) and its shorter
    skin lists fewer obstacles, so the step reads fewer."""

    capacities: tuple[int, ...]
    periods: tuple[int, ...]

    def __post_init__(self):
        if not self.capacities or len(self.capacities) != len(self.periods):
            raise ValueError(f"one rebuild interval per tier, got {self.capacities} and {self.periods}")
        if any(k < 1 for k in self.capacities) or any(p < 1 for p in self.periods):
            raise ValueError(f"capacities and intervals must be at least 1, got {self.capacities}, {self.periods}")
        if any(a % b for a, b in zip(self.periods, self.periods[1:])):
            raise ValueError(f"each rebuild interval must be a multiple of the next, got {self.periods}")

    def __str__(self) -> str:
        """'K/P' of each tier, outermost first: '320/128 + 32/16'."""
        return " + ".join(f"{k}/{p}" for k, p in zip(self.capacities, self.periods))
