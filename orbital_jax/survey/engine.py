"""Monte-Carlo survey: many worlds × several configurations (modes, ablations, sweep points) in one
compiled program per chunk shape.

Configurations are a `Params` pytree with a leading axis (every leaf traced), worlds a `World` batch.
Each chunk is a queue of (config, world) jobs served by a fixed number of slots inside one
`lax.while_loop`: a finished job hands in its outcome and its slot takes the next job, so the batch stays
full of live worlds. Metrics are reduced in the state; no trajectory is kept. Worlds run in fixed-size
chunks (the last one padded, its padding dropped), so one compiled program serves a whole run.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from functools import partial
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P
from tqdm.auto import tqdm

from orbital_jax.core import tree
from orbital_jax.core.traces import traced
from orbital_jax.core.types import OUTCOME_NAMES, Params, World
from orbital_jax.sim.metrics import outcome
from orbital_jax.sim.noise import Noise
from orbital_jax.sim.simulate import finished, init_state, noise_for, planner_for, step
from orbital_jax.survey import neighbours

# The catalogue of modes and configurations (survey.modes), also read through the engine by notebooks and
# tests (`from orbital_jax.survey import engine as survey`; survey.make_configs); the package imports modes.
from orbital_jax.survey.modes import (  # noqa: F401
    MODES,
    PLANNER_OF,
    PLUS,
    WORLD_PARAMS,
    Config,
    horizon,
    make_configs,
    planner_of,
    stack_params,
    world_groups,
)


def planner_groups(configs: Sequence[Config]) -> dict:
    """The configurations' indices grouped by the planner each runs (`simulate.planner_for` of its
    family and params; in order of first appearance): one compiled program per group."""
    groups: dict = {}
    for c, config in enumerate(configs):
        groups.setdefault(planner_for(config.params, config.planner), []).append(c)
    return groups


def _cast(batch, dtype):
    """Floating-point leaves as `dtype` (numpy), the others as they are."""
    return jax.tree.map(lambda a: np.asarray(a).astype(dtype) if np.asarray(a).dtype.kind == "f" else np.asarray(a),
                        batch)


def _slot_gather(batch, index):
    """The slots `index` of every leaf of a batch whose slot axis is last."""
    return jax.tree.map(lambda a: jnp.take(a, index, axis=-1), batch)


def _slots_last(batch):
    """A batch with its leading batch axis moved last: the layout `simulate` takes a batch in."""
    return jax.tree.map(lambda a: jnp.moveaxis(a, 0, -1), batch)


# Periods between two refills. A refill costs about two and a half periods per slot; a paper-survey job
# runs about 1250 periods, so a finished job's wait (16 periods on average) costs less (docs/benchmarks.md).
REFILL_EVERY = 32


def slot_widths(slots: int, min_slots: int | None = None) -> tuple[int, ...]:
    """The slot counts a chunk runs with: `slots`, then halved each time the queue is dry and half of
    them would hold every live job, down to `min_slots` (at least 1; None: `slots`, no halving). Each
    width compiles its own copy of the loop: ~2.5 s each on 2 cores (docs/benchmarks.md)."""
    widths = [slots]
    while widths[-1] // 2 >= max(slots if min_slots is None else min_slots, 1):
        widths.append(widths[-1] // 2)
    return tuple(widths)


# Jobs a process runs from which halving the slots pays (`default_min_slots`): each narrower width is a
# copy of the loop in the program, which doubled the default survey's compile (3.8 → 7.6 s cold on 2 cores)
# and its load from the persistent cache (0.7 → 1.4 s), while the saving is per chunk: none measurable at
# 8000 jobs, 0.7–1.3 s of 8 s at 40 000 (`orbital-survey --no-oracle --processes 1 --worlds 20000
# --min-slots 128`, then 256, twice each, warm: docs/speed.md).
HALVING_FROM_JOBS = 20_000


def default_min_slots(jobs: int, slots: int) -> int:
    """The `min_slots` of a process that runs `jobs` jobs: half the slots from HALVING_FROM_JOBS jobs on,
    else `slots` (no halving: one width, one copy of the loop)."""
    return max(slots // 2, 1) if jobs >= HALVING_FROM_JOBS else slots


class _Queue(NamedTuple):
    """One chunk's queue of jobs (every config × every world, world-major: the configs of one world are
    neighbours) and what its slots read: `evaluate_chunk`'s loop, one method per part of it."""

    columns: World  # the chunk's worlds, slots last (without obstacles when lists hold them: `_header`)
    worlds: World  # the chunk's worlds, slot axis first (the lists' rebuilds read their obstacles)
    params: Params  # (configs,)
    num_configs: int
    jobs: int
    live_jobs: Any  # the jobs of real worlds (traced)
    every: int  # periods between two refills
    num_steps: Any  # the horizon, in periods (traced: one program serves every horizon)
    planner: Any
    noise: Noise
    lists: neighbours.Tiers | None

    def inputs(self, job):
        """Each slot's world (slots last) and params, for its job (−1: none, served job 0's)."""
        job = jnp.maximum(job, 0)
        return _slot_gather(self.columns, job // self.num_configs), tree.take(self.params, job % self.num_configs)

    def rows_of(self, job):
        """Each slot's world, slot axis first: a list's rebuild reads its N obstacles so."""
        return tree.take(self.worlds, jnp.maximum(job, 0) // self.num_configs)

    def run_periods(self, count, states, seen, world, p, failed, skins):
        """`count` periods of every slot on `seen` (a job stops at num_steps inside them); with lists,
        each tier's skin (its build's position, time and reach; `world` the slots' own, for the obstacles'
        speed) is checked at every pose a period moves to (the next one perceives from it, or the outcome
        judges it)."""
        def period(_, carry):
            s, failed = carry
            stepped = step(s, seen, p, self.planner, self.noise)
            new = jax.tree.map(lambda a, b: jnp.where(s.t < self.num_steps, a, b), stepped, s)
            if skins:
                moved = ~finished(s, p) & (s.t < self.num_steps)
                for origin, t0, reach in skins:
                    failed = failed | (moved & neighbours.stale(new.pose[:2], new.t, origin, t0, world, p, reach))
            return new, failed

        return jax.lax.fori_loop(0, count, period, (states, failed))

    def tier(self, i, states, world, rows, p, failed, skins):
        """lists.periods[i] periods of every slot on tier i's lists, rebuilt first from `rows` (tier
        i − 1's views, slot axis first; the chunk's worlds for tier 0), whose indices the planner's memory
        holds. Returns the states, the failures and the view the last pose is judged on: the last tier's,
        which holds the nearest obstacles of every pose within its skin."""
        lists, planner = self.lists, self.planner
        reach = neighbours.skin(p, world, lists.periods[i] + 1)
        skins = skins + ((states.pose[:2], states.t, reach),)
        last = i + 1 == len(lists.periods)
        # `previous`: the orbital planner's avoided obstacle (the only planner `supported`)
        seen, ids, total = neighbours.rebuild(states, rows, p, states.memory.obstacle, lists.capacities[i], reach,
                                              slots_last=last)
        failed = failed | (total > lists.capacities[i])
        states = dataclasses.replace(states, memory=planner.reindex(states.memory,
                                                                    lambda k: neighbours.to_view(k, ids)))
        if last:
            (states, failed), judged = self.run_periods(lists.periods[i], states, seen, world, p, failed, skins), seen
        else:
            def inner(_, carry):
                states, failed, _ = carry
                return self.tier(i + 1, states, world, seen, p, failed, skins)

            blank = jax.eval_shape(lambda: self.tier(i + 1, states, world, seen, p, failed, skins))[2]
            states, failed, judged = jax.lax.fori_loop(
                0, lists.periods[i] // lists.periods[i + 1], inner,
                (states, failed, jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), blank)))
        states = dataclasses.replace(states, memory=planner.reindex(states.memory,
                                                                    lambda k: neighbours.from_view(k, ids)))
        return states, failed, judged

    def block(self, states, world, p, failed, job):
        """A refill interval of every slot: on the world itself, or on the slots' candidate lists, rebuilt
        from the chunk's worlds (`failed` gathers their failures). Returns the states, the failures and the
        world the final poses are judged on."""
        if self.lists is None:
            states, failed = self.run_periods(self.every, states, world, world, p, failed, ())
            return states, failed, world
        return self.tier(0, states, world, self.rows_of(job), p, failed, ())

    def body(self, carry):
        """One refill interval, then every finished slot hands its outcome in and takes the next job (the
        slots' worlds and params are carried: gathered once per refill)."""
        (states, job, world, p, failed), next_job, (results, list_failed), count = carry
        states, failed, judged = self.block(states, world, p, failed, job)
        handing_in = (job >= 0) & (finished(states, p) | (states.t >= self.num_steps))
        slot_of = jnp.where(handing_in, job, self.jobs)  # out of range: dropped
        results = jax.tree.map(lambda r, o: r.at[slot_of].set(o, mode="drop"), results,
                               outcome(states, judged, p))
        list_failed = list_failed.at[slot_of].set(failed, mode="drop")
        new_job = next_job + jnp.cumsum(handing_in, dtype=jnp.int32) - 1
        refill = handing_in & (new_job < self.live_jobs)
        job = jnp.where(handing_in, jnp.where(refill, new_job, -1), job)
        world, p = self.inputs(job)
        states = jax.tree.map(lambda a, b: jnp.where(refill, a, b), init_state(world, p, self.planner), states)
        failed = failed & ~refill
        next_job = next_job + jnp.sum(handing_in, dtype=jnp.int32)
        return (states, job, world, p, failed), next_job, (results, list_failed), count + self.every

    def running(self, carry, narrower: int):
        """Whether some job is live and they do not all fit `narrower` slots."""
        job, next_job = carry[0][1], carry[1]
        return jnp.any(job >= 0) & ((next_job < self.live_jobs) | (jnp.sum(job >= 0) > narrower))


@partial(jax.jit, static_argnames=("slots", "min_slots", "planner", "noise", "lists"))
def evaluate_chunk(worlds: World, params: Params, num_valid, num_steps, slots: int,
                   min_slots: int | None = None, planner=None, noise=None, lists: neighbours.Tiers | None = None):
    """Outcomes (configs, worlds) of one chunk whose first `num_valid` worlds are real (the rest is
    padding and is not run), each job run to at most `num_steps` periods (an int32 scalar, traced: the
    horizon is not compiled in, so one program serves every t_max), the number of periods run at each of
    the `slot_widths`, and (configs, worlds) whether a job's candidate list failed it (overflowed, or went
    stale: `neighbours`).

    The chunk is a queue of jobs, every config × every world. `slots` jobs run side by side (`step` on a
    batch whose slot axis comes last, see `simulate`); a slot whose world is finished hands its outcome
    in and takes the next job at the next refill, so the batch stays full of live worlds until the queue
    runs dry. From then on the live jobs are packed into half as many slots whenever they fit
    (`slot_widths`), so the chunk's last, longest jobs do not keep a full batch busy. A job's result does
    not depend on its slot or on when it starts: each starts from `init_state` and `step` freezes it
    once finished. `planner`: the planner every config of the chunk runs (static, `simulate.planner_for`;
    None: the orbital planner with its orbital-plus mechanisms); `noise`: the perturbations compiled in
    (static, `noise.Noise`; None: all of them); `run` passes the configs' own. `lists` (static,
    `neighbours.Tiers`): the step reads candidate lists (only where `neighbours.supported`), and the slots
    refill every `lists.periods[0]` periods; None: every slot, every period, a refill every REFILL_EVERY.
    """
    traced("chunk")
    noise = noise_for(params, noise)
    if lists is not None and not neighbours.supported(planner, noise):
        raise ValueError("candidate lists serve the paper's planner without noise only (neighbours.supported)")
    num_configs, num_worlds = params.dt.shape[0], worlds.start.shape[0]
    jobs = num_configs * num_worlds
    live_jobs = num_configs * num_valid
    # A slot's world is a column of the chunk's worlds laid out slots-last. With candidate lists a slot
    # carries its world without the obstacles (`_header`): the rebuilds read them from the chunk
    # (`rows_of`), and the step and the outcome read the list's view (`block`'s `seen`), never this header,
    # which would run obstacle-free.
    queue = _Queue(_slots_last(worlds if lists is None else _header(worlds)), worlds, params, num_configs, jobs,
                   live_jobs, REFILL_EVERY if lists is None else lists.periods[0], num_steps, planner, noise, lists)

    widths = slot_widths(slots, min_slots)
    job = jnp.where(jnp.arange(slots) < live_jobs, jnp.arange(slots), -1)
    world, p = queue.inputs(job)
    states = init_state(world, p, planner)
    blank = jax.tree.map(lambda x: jnp.zeros((jobs,), x.dtype), outcome(states, world, p)), jnp.zeros(jobs, bool)
    carry = ((states, job, world, p, jnp.zeros(slots, bool)), jnp.minimum(slots, live_jobs).astype(jnp.int32), blank,
             jnp.int32(0))
    periods = []
    for narrower in widths[1:] + (0,):
        in_slots, next_job, results, count = jax.lax.while_loop(functools.partial(queue.running, narrower=narrower),
                                                                queue.body, carry)
        periods.append(count)
        if narrower:  # the queue is dry: keep the live slots (stably, first) and drop the others
            in_slots = _slot_gather(in_slots, jnp.argsort(in_slots[1] < 0, stable=True)[:narrower])
        carry = (in_slots, next_job, results, jnp.int32(0))
    by_config = jax.tree.map(lambda r: jnp.swapaxes(r.reshape((num_worlds, num_configs) + r.shape[1:]), 0, 1),
                             results)
    return by_config[0], jnp.stack(periods), by_config[1]


def _header(worlds: World) -> World:
    """The worlds without their obstacles (one invalid slot each) and with the obstacles' speeds only
    (`neighbours.skin` reads them): what a slot carries while its candidate list holds the obstacles."""
    count = worlds.start.shape[0]
    moving = None
    if worlds.motion is not None:  # the fastest obstacle's velocity stands for all (only its speed is read)
        speed = jax.vmap(neighbours.fastest)(worlds)
        moving = dataclasses.replace(worlds.motion, velocity=jnp.stack([speed, jnp.zeros_like(speed)], -1)[:, None])
    return dataclasses.replace(worlds, obstacles=jnp.zeros((count, 1, 3), worlds.obstacles.dtype),
                               valid=jnp.zeros((count, 1), bool), motion=moving)


@functools.lru_cache(maxsize=None)
def _sharded_chunk(devices: int, slots: int, min_slots: int, planner, noise, lists=None):
    """`evaluate_chunk` on `devices` devices at once: the chunk's worlds are split into one queue per
    device along a 1-D mesh (`shard_map`), each device running its own loop with no communication."""
    mesh = jax.make_mesh((devices,), ("worlds",), axis_types=(jax.sharding.AxisType.Auto,),
                         devices=jax.local_devices()[:devices])

    def per_device(worlds, params, num_valid, num_steps):
        out, periods, failed = evaluate_chunk(tree.take(worlds, 0), params, num_valid[0], num_steps, slots, min_slots,
                                              planner, noise, lists)
        return jax.tree.map(lambda a: a[None], out), periods[None], failed[None]

    spec = P("worlds")
    # check_vma=False: the queue loop starts from constants (replicated) and carries per-device values.
    return jax.jit(jax.shard_map(per_device, mesh=mesh, in_specs=(spec, P(), spec, P()), out_specs=(spec, spec, spec),
                                 check_vma=False))


def _split(batch: World, count: int, part: int, devices: int):
    """A chunk's `count` real worlds (`batch`), padded to `part` per device and split along a leading
    device axis, and how many of each device's are real."""
    padded = tree.pad_repeating_last(batch, part * devices)
    split = jax.tree.map(lambda a: a.reshape((devices, part) + a.shape[1:]), padded)
    return split, np.clip(count - part * np.arange(devices), 0, part).astype(np.int32)


def _by_config(column, configs: int, worlds: int) -> np.ndarray:
    """(devices, configs, part) -> (configs, worlds of the chunk), a writable copy."""
    return np.array(np.moveaxis(np.asarray(column), 0, 1).reshape(configs, -1)[:, :worlds])


@functools.lru_cache(maxsize=16)
def _compiled(function, structure, leaves: tuple):
    """`function` (a `_sharded_chunk`) compiled, or loaded from JAX's persistent cache, for arguments of
    tree `structure` whose leaves have the (shape, dtype) of `leaves`: once per process, so that the
    surveys of a session, or of a test suite, that share a program do not trace and lower it again."""
    args = jax.tree.unflatten(structure, [jax.ShapeDtypeStruct(shape, dtype) for shape, dtype in leaves])
    return function.lower(*args).compile()


def _compile(function, *args):
    """`_compiled` for these arguments."""
    leaves, structure = jax.tree.flatten(args)
    return _compiled(function, structure, tuple((a.shape, a.dtype) for a in leaves))


class _Program:
    """One compiled program of a survey: its configurations (`members`, in the survey's order), their
    stacked params, the slot widths it runs at, and its sharded chunk function with the full pass
    (`full`) and with candidate lists (`listed`, None without); each compiled on first use, timed."""

    def __init__(self, members, params, num_steps, widths, full, listed):
        self.members, self.params, self.num_steps, self.widths = members, params, num_steps, widths
        self.functions = {"full": full, "listed": listed}
        self.compiled = {}

    def run(self, which: str, split, num_valid, stats):
        """(outcomes, periods per width, list failures) of one chunk, on the device, fetched."""
        if which not in self.compiled:  # compiled (or loaded from the persistent cache) on first use, timed
            started = time.perf_counter()
            self.compiled[which] = _compile(self.functions[which], split, self.params, num_valid, self.num_steps)
            if stats is not None:
                stats["compile_s"] = stats.get("compile_s", 0.0) + time.perf_counter() - started
        return jax.device_get(self.compiled[which](split, self.params, num_valid, self.num_steps))


def _tiers(entry, slot_count: int) -> neighbours.Tiers | None:
    """`run`'s `lists` entry of an activation as `neighbours.Tiers` (a capacity K: one tier, rebuilt every
    REFILL_EVERY periods), without its outer tiers of at least `slot_count` obstacles (those list
    nothing out); None when no tier is left."""
    if entry is None:
        return None
    tiers = entry if isinstance(entry, neighbours.Tiers) else neighbours.Tiers((int(entry),), (REFILL_EVERY,))
    keep = [i for i, k in enumerate(tiers.capacities) if k < slot_count]
    if not keep:
        return None
    return neighbours.Tiers(tiers.capacities[keep[0]:], tiers.periods[keep[0]:])


def _programs(configs, slot_count, lists, devices, num_steps, slots, min_slots, part, real, dtype) -> list:
    """The survey's programs (`_Program`): one per planner (see `run`), split by activation where
    candidate lists of fewer than `slot_count` obstacles serve it."""
    programs = []
    for planner, group in planner_groups(configs).items():
        noise = noise_for(stack_params([configs[c] for c in group], dtype))
        listable = lists is not None and neighbours.supported(planner, noise)
        split = {}  # tiers -> members: with lists, one program per activation
        for c in group:
            tiers = _tiers(lists.get(bool(configs[c].params.orbital)), slot_count) if listable else None
            split.setdefault(tiers, []).append(c)
        for tiers, members in split.items():
            width = min(slots, part * len(members), 1 << max(real * len(members) - 1, 0).bit_length())
            params = jax.tree.map(jnp.asarray, stack_params([configs[c] for c in members], dtype))
            widths = slot_widths(width, min_slots)
            # The narrowest width, or None for one: every min_slots that gives these widths, one program.
            narrowest = widths[-1] if len(widths) > 1 else None
            full = _sharded_chunk(devices, width, narrowest, planner, noise)
            programs.append(_Program(members, params, jnp.int32(num_steps), np.array(widths), full,
                                     _sharded_chunk(devices, width, narrowest, planner, noise, tiers)
                                     if tiers is not None else None))
    return programs


def run(
    world_chunk: Callable[[np.ndarray], World],
    num_worlds: int,
    configs: Sequence[Config],
    num_steps: int | None = None,
    chunk: int = 1024,
    dtype=np.float32,
    progress: bool = True,
    slots: int = 256,
    min_slots: int | None = 128,
    devices: int = 1,
    stats: dict | None = None,
    lists: Mapping[bool, int | neighbours.Tiers] | None = None,
    sized_for: int | None = None,
) -> dict[str, np.ndarray]:
    """Evaluate `num_worlds` worlds (built chunk by chunk by `world_chunk(indices)`) under every config.

    Each chunk is sharded over `devices` devices along the world axis (`shard_map` over a 1-D mesh; on a
    CPU, host devices, one per core), each device serving its part with `slots` jobs side by side, halved
    down to `min_slots` as its queue runs dry (`slot_widths`). A step launches about fifty kernels
    whatever the slot count, so more slots spread that cost, while a chunk runs out of jobs sooner (fewer
    live slots at its end): 256 slots halved to 128 and chunks of 1024 worlds are the default on 2 cores
    (docs/benchmarks.md). Only the per-world outcomes are kept: memory is bounded by the
    chunk, whatever `num_worlds`.
    `num_steps` caps every run (default `horizon(configs)`: each configuration runs to its own t_max at
    its own dt; a smaller cap stops the runs there). Returns the Outcome fields as numpy arrays
    (len(configs), num_worlds); `stats`, if given, receives the computed slot-steps, the live
    world-steps and the seconds spent compiling (or loading from JAX's persistent cache) the programs.
    `lists` maps an activation (`Params.orbital`: True orbital, False reactive) to the candidate lists its
    configurations run with (`neighbours`, where `neighbours.supported`): a capacity K (one tier rebuilt
    every REFILL_EVERY periods) or `neighbours.Tiers`, the tiers of K below the slot count (`_tiers`); their
    configurations then run in a program of their own per activation. The worlds
    where a list failed a job (overflow, or a run faster than its skin) are recomputed with the full pass,
    and the column `list_overflow` (present whenever lists ran) says which jobs that was.
    `sized_for`: size the programs as for a run of that many worlds (default `num_worlds`), so that a
    small run beside a survey (`campaign.fig11_gain`) reuses the survey's compiled programs; the results
    do not depend on it (a job's outcome does not depend on the slots, tests/test_survey.py).
    """
    num_steps = horizon(configs) if num_steps is None else num_steps
    if chunk < 1 or slots < 1 or (min_slots is not None and min_slots < 1):
        raise ValueError(f"chunk, slots and min_slots must be at least 1, got {chunk}, {slots} and {min_slots}")
    if not 1 <= devices <= len(jax.local_devices()):
        raise ValueError(f"--devices {devices}: this process has {len(jax.local_devices())} device(s)")
    # One program per planner (`planners`: the paper's orbital configurations, those that switch an
    # orbital-plus mechanism on, the potential field, each grid of the dynamic window): each is
    # evaluated on every chunk, and the rows come back in the configurations' order. The paper's modes so
    # run their own program whatever else is surveyed.
    part = -(-chunk // devices)  # worlds per device and chunk
    # A survey smaller than a chunk computes no more slots than the power of two that holds its jobs: an
    # idle slot costs a live one's period (a thousand times the paper's for PythonRobotics' window).
    real = -(-min(num_worlds if sized_for is None else sized_for, chunk) // devices)
    programs, results = None, {}
    bar = tqdm(total=num_worlds, unit="world", disable=not progress, desc="survey")
    for first in range(0, num_worlds, chunk):
        indices = np.arange(first, min(first + chunk, num_worlds))
        batch = jax.tree.map(np.asarray, world_chunk(indices))
        batch = _cast(batch, dtype)
        split, num_valid = _split(batch, len(indices), part, devices)
        if programs is None:
            programs = _programs(configs, batch.valid.shape[-1], lists, devices, num_steps, slots, min_slots,
                                 part, real, dtype)
            listed = any(program.functions["listed"] is not None for program in programs)
        out = {}
        for program in programs:
            evaluate = "full" if program.functions["listed"] is None else "listed"
            got, periods, failed = program.run(evaluate, split, num_valid, stats)
            got = {n: _by_config(getattr(got, n), len(program.members), len(indices)) for n in OUTCOME_NAMES}
            failed = _by_config(failed, len(program.members), len(indices))
            again = np.flatnonzero(failed.any(axis=0))
            if len(again):  # a list missed something: those worlds again with the full pass, exactly
                subset = _split(tree.take(batch, again), len(again), part, devices)
                redo, redo_periods, _ = program.run("full", *subset, stats)
                for n in OUTCOME_NAMES:
                    got[n][:, again] = _by_config(getattr(redo, n), len(program.members), len(again))
                periods = periods + redo_periods
            if listed:
                got["list_overflow"] = failed
            for n, rows in got.items():
                column = out.setdefault(n, [None] * len(configs))
                for row, c in enumerate(program.members):
                    column[c] = rows[row]  # back in the configurations' order
            if stats is not None:
                stats["slot_steps"] = stats.get("slot_steps", 0) + int(np.sum(periods.astype(np.int64)
                                                                              * program.widths))
        out = {n: np.stack(column) for n, column in out.items()}
        if stats is not None:
            stats["live_steps"] = stats.get("live_steps", 0) + int(out["steps"].sum())
        for name, rows in out.items():
            results.setdefault(name, []).append(rows)
        bar.update(len(indices))
    bar.close()
    return {name: np.concatenate(parts, axis=1) for name, parts in results.items()}


def empty_results(sample: World, configs: Sequence[Config], dtype) -> dict[str, np.ndarray]:
    """What `run` returns for no worlds: (len(configs), 0) columns of the types a run gives them (found
    from `sample`, a batch of one world, without running it)."""
    world = tree.take(_cast(sample, dtype), 0)
    params = tree.take(stack_params(configs[:1], dtype), 0)
    types = jax.eval_shape(lambda w, p: outcome(init_state(w, p), w, p), world, params)
    return {name: np.zeros((len(configs), 0), getattr(types, name).dtype) for name in OUTCOME_NAMES}


def slicer(worlds: World) -> Callable[[np.ndarray], World]:
    """A `world_chunk` function over an in-memory World batch."""
    return functools.partial(tree.take_numpy, worlds)
