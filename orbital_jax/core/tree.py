"""Operations on batches of pytrees (World, Params, outcomes, trajectories) along their leading batch axis,
in one place for every module that slices, pads or stacks batches."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import numpy as np

from orbital_jax.core.types import World


def take(tree, index):
    """Every leaf's rows `index` (an int, slice or index array), as the leaves are: traced or NumPy."""
    return jax.tree.map(lambda a: a[index], tree)


def take_numpy(tree, index):
    """Every leaf's rows `index`, as NumPy arrays (a device array is copied to the host once)."""
    return jax.tree.map(lambda a: np.asarray(a)[index], tree)


def pad_repeating_last(tree, size: int):
    """The batch padded to `size` rows by repeating its last row (NumPy leaves)."""
    missing = size - jax.tree.leaves(tree)[0].shape[0]
    if missing == 0:
        return tree
    return jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[-1:], missing, axis=0)]), tree)


def stack(trees: Sequence):
    """One tree whose leaves stack those of `trees` on a new leading axis (NumPy)."""
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def pad_slots(batch: World, slots: int) -> World:
    """A World batch with its obstacle slots padded (invalid) to `slots` (NumPy)."""
    extra = slots - batch.obstacles.shape[1]
    if extra == 0:
        return batch
    motion = batch.motion
    if motion is not None:
        motion = dataclasses.replace(motion, velocity=np.pad(np.asarray(motion.velocity), ((0, 0), (0, extra), (0, 0))))
    return dataclasses.replace(jax.tree.map(np.asarray, batch),
                               obstacles=np.pad(np.asarray(batch.obstacles), ((0, 0), (0, extra), (0, 0))),
                               valid=np.pad(np.asarray(batch.valid), ((0, 0), (0, extra))), motion=motion)
