"""Monte-Carlo survey: many worlds × several configurations (modes, ablations, sweep points) in one
compiled program per chunk shape.

Configurations are a `Params` pytree with a leading axis (every leaf traced), worlds a `World` batch.
The kernel is `vmap(configs) ∘ vmap(worlds)` of `step` inside one `lax.while_loop` that stops as soon as
every world of the chunk is finished (or `num_steps` is reached): a finished world is frozen by `step`
itself, so results do not depend on the chunk size or on when the loop stops. Metrics are reduced in the
state; no trajectory is kept. Worlds run in fixed-size chunks (the last one padded, its padding dropped).
"""

from __future__ import annotations

import dataclasses
import itertools
from functools import partial
from typing import Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .metrics import outcome
from .simulate import finished, init_state, step
from .types import FLAG_NAMES, OUTCOME_NAMES, PARAM_NAMES, Outcome, Params, World

# Named configurations: Params overrides on top of the run's base params.
MODES: dict[str, dict[str, bool]] = {
    "orbital": {"orbital": True},
    "reactive": {"orbital": False},
    "orbital-no-rule2": {"orbital": True, "rule2": False},
    "orbital-no-rule3": {"orbital": True, "rule3": False},
    "reactive-no-rule2": {"orbital": False, "rule2": False},
    "reactive-no-rule3": {"orbital": False, "rule3": False},
    "orbital-rule1-centre": {"orbital": True, "rule1_edge": False},
}

TRACE_COUNT = {"chunk": 0}  # incremented each time the chunk kernel is traced (tests count compilations)


@dataclasses.dataclass(frozen=True)
class Config:
    """One evaluated configuration: a mode name, the sweep values of its grid point and its Params."""

    mode: str
    sweep: tuple[tuple[str, float], ...]
    params: Params


def make_configs(base: Params, modes: Sequence[str], sweep: Mapping[str, Sequence[float]] = {}) -> list[Config]:
    """Every mode at every point of the sweep grid (the product of the sweep values)."""
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise ValueError(f"unknown mode {unknown[0]!r}; choose from {', '.join(MODES)}")
    bad = [k for k in sweep if k not in PARAM_NAMES]
    if bad:
        raise ValueError(f"unknown parameter {bad[0]!r} in --sweep")
    keys = list(sweep)
    configs = []
    for values in itertools.product(*(sweep[k] for k in keys)):
        point = tuple(zip(keys, values))
        for mode in modes:
            configs.append(Config(mode, point, base.replace(**dict(point), **MODES[mode])))
    return configs


def stack_params(configs: Sequence[Config], dtype) -> Params:
    """The configurations as one Params pytree with a leading axis (flags bool, the rest `dtype`)."""
    columns = {}
    for name in PARAM_NAMES:
        values = [getattr(c.params, name) for c in configs]
        columns[name] = np.asarray(values, dtype=bool if name in FLAG_NAMES else dtype)
    return Params(**columns)


@partial(jax.jit, static_argnames=("num_steps",))
def evaluate_chunk(worlds: World, params: Params, num_steps: int) -> Outcome:
    """Outcomes (configs, worlds) of one chunk: all configs × all worlds stepped together until every one
    is finished or `num_steps` periods have run."""
    TRACE_COUNT["chunk"] += 1
    over_worlds = lambda f, *ax: jax.vmap(f, in_axes=ax)  # noqa: E731
    init = jax.vmap(over_worlds(init_state, 0, None), in_axes=(None, 0))
    advance = jax.vmap(over_worlds(step, 0, 0, None), in_axes=(0, None, 0))
    done = jax.vmap(over_worlds(finished, 0, None), in_axes=(0, 0))

    def cond(carry):
        t, states = carry
        return (t < num_steps) & ~jnp.all(done(states, params))

    def body(carry):
        t, states = carry
        return t + 1, advance(states, worlds, params)

    _, final = jax.lax.while_loop(cond, body, (jnp.int32(0), init(worlds, params)))
    report = jax.vmap(over_worlds(outcome, 0, 0, None), in_axes=(0, None, 0))
    return report(final, worlds, params)


def _pad(batch: World, size: int) -> World:
    """Pad a World batch to `size` worlds by repeating its last world."""
    missing = size - batch.start.shape[0]
    if missing == 0:
        return batch
    return jax.tree.map(lambda a: np.concatenate([a, np.repeat(a[-1:], missing, axis=0)]), batch)


def run(
    world_chunk: Callable[[np.ndarray], World],
    num_worlds: int,
    configs: Sequence[Config],
    num_steps: int,
    chunk: int = 1024,
    dtype=np.float32,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Evaluate `num_worlds` worlds (built chunk by chunk by `world_chunk(indices)`) under every config.

    Returns the Outcome fields as numpy arrays of shape (len(configs), num_worlds).
    """
    if chunk < 1:
        raise ValueError(f"--chunk must be at least 1, got {chunk}")
    params = jax.tree.map(jnp.asarray, stack_params(configs, dtype))

    results = {name: [] for name in OUTCOME_NAMES}
    bar = tqdm(total=num_worlds, unit="world", disable=not progress, desc="survey")
    for first in range(0, num_worlds, chunk):
        indices = np.arange(first, min(first + chunk, num_worlds))
        batch = jax.tree.map(np.asarray, world_chunk(indices))
        batch = jax.tree.map(lambda a: a.astype(dtype) if a.dtype.kind == "f" else a, _pad(batch, chunk))
        out = jax.device_get(evaluate_chunk(batch, params, num_steps))
        for name in OUTCOME_NAMES:
            results[name].append(np.asarray(getattr(out, name))[:, : len(indices)])
        bar.update(len(indices))
    bar.close()
    return {name: np.concatenate(parts, axis=1) for name, parts in results.items()}


def slicer(worlds: World) -> Callable[[np.ndarray], World]:
    """A `world_chunk` function over an in-memory World batch."""
    return lambda indices: jax.tree.map(lambda a: np.asarray(a)[indices], worlds)
