"""failures.json's worlds: every world in which some configuration failed, as world-file entries with the
failure of each configuration, rebuilt as the run built them and streamed as they are written."""

from __future__ import annotations

import jax
import numpy as np

from orbital_jax.sim.noise import resolve
from orbital_jax.survey.modes import stack_params
from orbital_jax.survey.stats import failure_type
from orbital_jax.worlds.worldfile import batch_to_text


def failure_entries(plan, results: dict, block: int = 1024, indices: np.ndarray | None = None,
                    group: int | None = None):
    """failures.json's worlds: the failed ones as world-file entries (with their ids), as JSON text
    (`worldfile.batch_to_text`), built `block` at a time as they are written (at 10^6 worlds about
    400 000 fail: the file is streamed, not held in memory). A sweep over a world parameter builds each
    point's worlds with its own value: a world is written once, as built for the first group of
    configurations in which it failed. The results' columns are the worlds `indices` (global; default
    all); `group`: only the worlds written for it."""

    indices = np.arange(plan.num_worlds) if indices is None else np.asarray(indices)
    # Noisy runs replay only with their worlds' noise keys: failures.json then carries them.
    noisy = resolve(stack_params(plan.configs, np.float64)).drawn
    bad = results["collided"] | ~results["reached"]
    first = np.full(len(indices), len(plan.groups))
    for g in reversed(range(len(plan.groups))):
        first[bad[plan.groups[g]].any(axis=0)] = g
    for g in range(len(plan.groups)) if group is None else [group]:
        positions = np.flatnonzero(first == g)
        for start in range(0, positions.size, block):
            part = positions[start:start + block]
            # built at one shape (padded with the last world): the world generator compiles once, as the
            # survey's chunks (of `block` worlds) compiled it
            padded = indices[np.concatenate([part, np.full(block - len(part), part[-1])])]
            batch = jax.tree.map(np.asarray, plan.world_chunk(padded, g))  # from the device once
            metas = [{"failures": {cfg.name: failure_type(results["reached"][c, i], results["collided"][c, i],
                                                          results["switches"][c, i])
                                   for c, cfg in enumerate(plan.configs) if bad[c, i]}} for i in part]
            yield from batch_to_text(batch, range(len(part)), metas, plan.world_ids[indices[part]], with_key=noisy)
