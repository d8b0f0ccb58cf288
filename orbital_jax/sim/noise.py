"""Uncertainty in what a planner perceives and in what the robot does (docs/robustness.md).

Each period the simulator (`simulate`) hands every planner the world as it is *perceived* instead of as
it is, and applies the planner's command with actuator noise:
- perception: each obstacle centre off by N(0, obstacle_noise²) per axis, each radius by
  N(0, radius_noise²) (kept ≥ 0), obstacles whose true surface lies farther than `sensing_range` from
  the robot's true position left out (`valid` False);
- the robot's own pose estimate: position off by N(0, pose_noise²) per axis, heading by
  N(0, heading_noise²);
- actuation: N(0, v_noise²) added to the applied v and N(0, w_noise²) to w, after the planner's saturation.
Collisions, the clearance and every metric are judged on the true geometry and motion.

The noise is white: every period redraws it from `fold_in(world key, t)` (`draws`), so it needs no state,
a world's run is the same bit for bit whatever its chunk, slot, device or process, and the reference
takes the very same draws. (A time-correlated noise would be a state of the run and a time constant per
quantity; white noise at the control rate is the common model of a range sensor's and an odometer's error
and the harder one for a reactive controller, which has no filter.) With a standard deviation of zero the
perturbed value is the true one exactly (x + 0·n = x), so a noise level of 0 in a noisy program runs the
noiseless run.

Which perturbations a program computes is static (`Noise`, resolved from the params like the planner):
the paper's noiseless runs compile none of this and keep their cost and their bits.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax.core.types import Params, World
from orbital_jax.method import perception

# The stream of a world's key (`world_key`) that its noise comes from, apart from its layout's.
NOISE_STREAM = 0x6E6F6973

# The Params fields of each perturbation group of `Noise`, and the value that switches it off.
GROUPS: dict[str, tuple[str, ...]] = {
    "perception": ("obstacle_noise", "radius_noise"),
    "pose": ("pose_noise", "heading_noise"),
    "actuator": ("v_noise", "w_noise"),
    "range": ("sensing_range",),
}
NOISE_PARAMS: tuple[str, ...] = tuple(name for names in GROUPS.values() for name in names)


@dataclasses.dataclass(frozen=True)
class Noise:
    """Which perturbations a program computes (static; `resolve` builds it from the params). All False:
    the noiseless simulator, exactly."""

    perception: bool = False
    pose: bool = False
    actuator: bool = False
    range: bool = False

    @property
    def drawn(self) -> bool:
        """Whether any random number is drawn (a sensing range alone draws none)."""
        return self.perception or self.pose or self.actuator


ALL = Noise(True, True, True, True)


def resolve(params: Params) -> Noise:
    """The perturbations that configurations `params` (scalars or stacked) may switch on: a group is
    compiled in if one of its fields is away from its off value (0, or an infinite range) in some
    configuration, or is a tracer (not known before the run)."""
    def on(name):
        value = getattr(params, name)
        if isinstance(value, jax.core.Tracer):
            return True
        value = np.asarray(value, np.float64)
        return bool(np.any(np.isfinite(value) if name == "sensing_range" else value != 0))

    return Noise(**{group: any(on(name) for name in names) for group, names in GROUPS.items()})


def world_key(seed: int, index) -> np.ndarray:
    """The noise key (2 uint32) of world `index` of run `seed`: the `NOISE_STREAM` of the key the world
    families draw world `index` from (`worlds.generate`), so a world file's world with id i and the
    family world i of the same seed share their noise."""
    with jax.enable_x64(False):
        keys = _world_keys(jnp.uint32(seed), jnp.atleast_1d(jnp.asarray(index, jnp.int32)))
    return np.asarray(keys).reshape(np.shape(index) + (2,))


@jax.jit
def _world_keys(seed, indices):
    base = jax.random.key(seed)
    return jax.vmap(lambda i: jax.random.key_data(
        jax.random.fold_in(jax.random.fold_in(base, i), NOISE_STREAM)))(indices)


class Draws(NamedTuple):
    """One period's standard normal draws of one world (batch axes last): `centre` (N, 2), `radius`
    (N,), `pose` (3,) for x, y, θ and `actuator` (2,) for v, w; None where its group is not compiled in."""

    centre: Any
    radius: Any
    pose: Any
    actuator: Any


def draws(key, t, num_slots: int, dtype, noise: Noise = ALL) -> Draws:
    """The standard normal draws of period `t` of the world with noise key `key` (2 uint32): each group
    from its own stream of `fold_in(key, t)`, so switching one group on or off never changes another's
    draws. `key` and `t` may carry batch axes after their own (the survey's slots): the draws then
    carry them last too."""
    if not jax.config.jax_threefry_partitionable:  # else a world's draws would depend on its slot count
        raise RuntimeError("orbital_jax's noise draws need jax_threefry_partitionable=True (JAX's default)")
    key, t = jnp.asarray(key), jnp.asarray(t)
    if key.ndim > 1:
        return jax.vmap(lambda k, s: draws(k, s, num_slots, dtype, noise), in_axes=(-1, -1), out_axes=-1)(key, t)
    period = jax.random.fold_in(jax.random.wrap_key_data(key), t)

    def normal(stream, shape, on):
        return jax.random.normal(jax.random.fold_in(period, stream), shape, dtype) if on else None

    return Draws(centre=normal(0, (num_slots, 2), noise.perception), radius=normal(1, (num_slots,), noise.perception),
                 pose=normal(2, (3,), noise.pose), actuator=normal(3, (2,), noise.actuator))


def perceive(noise: Noise, world: World, p, theta, d_ro, t, params: Params):
    """What the planner perceives in period `t` (docs/robustness.md): the perceived world, the estimated
    position and heading, D_RO of the perceived obstacles from the estimated position, and the period's
    `Draws` (None when nothing is drawn). `world` and `d_ro` are the truth (obstacles where they are now,
    distances from the true position). Without noise, `world`, `p`, `theta` and `d_ro` themselves."""
    if noise == Noise():
        return world, p, theta, d_ro, None
    if world.key is None and noise.drawn:
        raise ValueError("noise needs each world's key: build worlds with key=noise.world_key(seed, i) "
                         "(the families and world files do)")
    drawn = draws(world.key, t, world.valid.shape[0], jnp.result_type(world.obstacles), noise) if noise.drawn else None
    obstacles, valid = world.obstacles, world.valid
    if noise.range:
        valid = valid & (d_ro - obstacles[:, 2] <= params.sensing_range)
    if noise.perception:
        centres = obstacles[:, :2] + params.obstacle_noise * drawn.centre
        radii = jnp.maximum(obstacles[:, 2] + params.radius_noise * drawn.radius, 0.0)
        obstacles = jnp.concatenate([centres, radii[:, None]], axis=1)
    if noise.pose:
        p = p + params.pose_noise * drawn.pose[:2]
        theta = theta + params.heading_noise * drawn.pose[2]
    seen = dataclasses.replace(world, obstacles=obstacles, valid=valid)
    if noise.perception or noise.pose:
        d_ro = perception.distances(p, seen)
    return seen, p, theta, d_ro, drawn


def actuate(noise: Noise, v, w, drawn: Draws | None, params: Params):
    """The (v, w) the robot applies: the planner's command, plus the actuator noise when compiled in."""
    if not noise.actuator:
        return v, w
    return v + params.v_noise * drawn.actuator[0], w + params.w_noise * drawn.actuator[1]
