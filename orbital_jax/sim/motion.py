"""Moving obstacles (docs/robustness.md): each obstacle centre moves at a constant velocity and reflects
at the border of its world's rectangle (`types.Motion`); the radius does not change.

The position after t periods is a closed form of t (a triangle wave along each axis), so a run carries no
state for it, every chunk, slot and device computes the same numbers, and the reference
(`reference.obstacles_at`) writes the same formula in Python floats. The planners see the obstacles where
they are now (none of the paper's modes predicts; the robust planner estimates and predicts from what it
perceives), and collisions are judged against the moving discs.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from orbital_jax.core.types import Motion, World

# The stream of a world's key that draws its obstacles' velocities (`random_velocities`), apart from the
# one that drew its layout: a family's `obstacle_speed` changes how its obstacles move, never where they are.
MOTION_STREAM = 0x6D6F7665


def centres_at(centres, motion: Motion, time):
    """The centres (N, 2, ...) of `motion`'s obstacles `time` seconds after t = 0: c + v t, folded back
    into [lo, hi] along each axis where the bounds are finite (a reflection at each border). Obstacles
    with zero velocity stay exactly where they are."""
    lo, hi = motion.bounds[:2][None], motion.bounds[2:][None]  # (1, 2, ...): broadcast over obstacles
    travel = centres + motion.velocity * time
    span = hi - lo
    # Unfolded offset u in [0, 2 span): the first span goes out, the second comes back.
    u = jnp.mod(travel - lo, 2.0 * span)
    folded = lo + span - jnp.abs(u - span)
    moved = jnp.where(jnp.isfinite(span), folded, travel)
    moves = jnp.any(motion.velocity != 0, axis=1, keepdims=True)
    return jnp.where(moves, moved, centres)


def world_at(world: World, t, dt) -> World:
    """The world as it stands after `t` periods of `dt` seconds: `world` itself when nothing moves
    (`world.motion` is None), else its obstacle rows moved (`centres_at`)."""
    if world.motion is None:
        return world
    centres = centres_at(world.obstacles[:, :2], world.motion, t * dt)
    return dataclasses.replace(world, obstacles=jnp.concatenate([centres, world.obstacles[:, 2:]], axis=1))


def random_velocities(key, valid, speed, dtype):
    """Velocities of magnitude `speed` [m/s] in uniformly random directions, one per obstacle slot (zero
    for padding), drawn from the world key's `MOTION_STREAM`."""
    angle = jax.random.uniform(jax.random.fold_in(key, MOTION_STREAM), valid.shape, dtype, 0.0, 2.0 * jnp.pi)
    velocity = speed * jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)
    return jnp.where(valid[:, None], velocity, 0.0)
