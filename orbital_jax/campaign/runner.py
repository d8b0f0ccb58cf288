"""A survey command's run (`orbital-survey`): its plan — every configuration, grouped by the worlds it
needs, and how to build those worlds chunk by chunk — its fingerprint (what a resume must match), and
its execution: this process's share of the worlds, chunk by chunk, each finished chunk kept on disk
(`checkpoint`) and an interrupted run's read back, then gathered from every process.

Bad input is a ValueError; the command turns it into one error line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from typing import Callable, NamedTuple, Sequence

import jax
import numpy as np
from jax.experimental import multihost_utils
from tqdm.auto import tqdm

from orbital_jax.campaign import compile_cache
from orbital_jax.campaign.checkpoint import FOLDER as CHECKPOINT_FOLDER
from orbital_jax.campaign.checkpoint import Checkpoint
from orbital_jax.campaign.parallel import world_share
from orbital_jax.core import tree
from orbital_jax.core.types import Motion, Params, World, stack_worlds
from orbital_jax.oracle.batch import INTERPRETED_WORK, compile_in_background, shortest_paths
from orbital_jax.outputs.failures import failure_entries
from orbital_jax.outputs.runs_table import config_rows, write_atomic
from orbital_jax.survey.engine import REFILL_EVERY, empty_results, run, slicer
from orbital_jax.survey.modes import PLUGINS, horizon, make_configs, world_groups
from orbital_jax.survey.neighbours import auto_capacities
from orbital_jax.timeline import mark
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import scenarios
from orbital_jax.worlds.families import FAMILY_PARAMS
from orbital_jax.worlds.worldfile import (
    build_batch,
    check_params,
    ends_in_influence,
    params_to_json,
    separated,
    world_ids,
)


@dataclasses.dataclass(frozen=True)
class Options:
    """How a plan runs: the compiled chunk (worlds per chunk, slots per device halved down to
    `min_slots`, devices), the precision, whether the shortest-path oracle runs, a progress bar, and the
    candidate lists (`Plan.list_capacities`: "auto", "off" or a capacity)."""

    chunk: int = 1024
    slots: int = 256
    min_slots: int = 128
    devices: int = 1
    dtype: type = np.float32
    oracle: bool = True
    progress: bool = True
    lists: str | int = "auto"


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a checked command runs: its configurations, grouped by the worlds they need, and the worlds."""

    base: Params  # defaults < world file's params < --param
    configs: list  # survey.Config, every mode at every sweep point
    groups: list  # config indices per world group (survey.world_groups)
    world_ids: np.ndarray  # the id of each world, in runs.csv and failures.json
    world_chunk: Callable  # (global world indices, group index) -> World batch built for that group
    num_steps: int  # static horizon: every configuration runs to its own t_max at its own dt
    families: list  # the worlds.Family of each group (None for a world file)
    seed: int
    worlds_file: str | None = None  # its path, or None for random worlds
    worlds_file_hash: str | None = None  # sha256 of its bytes
    moving: bool = False  # some obstacles move
    file_params: dict = dataclasses.field(default_factory=dict)  # the world file's own params (in `base`)

    @property
    def num_worlds(self) -> int:
        return len(self.world_ids)

    def obstacle_slots(self) -> int:
        """The obstacle slots of the plan's worlds (its families' widest, or its world file's)."""
        if self.families[0] is not None:
            return max(f.slots for f in self.families)
        return int(self.world_chunk(np.arange(1), 0).valid.shape[-1])

    def group_params(self, g: int) -> Params:
        return self.configs[self.groups[g][0]].params

    def list_capacities(self, g: int, lists: str | int) -> dict | None:
        """The candidate-list capacity of group g's orbital and reactive configurations (`survey.run`'s
        `lists`): `lists` itself for both when a number, None when "off"; with "auto", from the group's
        family (`neighbours.auto_capacities`), and None for a world file."""

        family = self.families[g]
        if lists == "off" or (lists == "auto" and family is None):
            return None
        if lists != "auto":
            return {True: int(lists), False: int(lists)}
        return auto_capacities(family, [self.configs[c].params for c in self.groups[g]], REFILL_EVERY)


def make_plan(base: Params, modes: Sequence[str], sweep: dict, points: Sequence[tuple], seed: int,
              num_worlds: int = 0, worlds_file: str | None = None, raw_worlds: list | None = None,
              file_params: dict | None = None, parsed: Parsed | None = None) -> Plan:
    """The plan of every mode × `sweep` grid at every family point. `points`: (the point's swept family
    values, the robot radius it sets or None, its worlds.Family); the worlds are `num_worlds` random ones
    of each point's family, or the `raw_worlds` parsed from `worlds_file` (its params already in `base`;
    points then [({}, None, None)]; `file_params` its own params), each group's built with its own params
    and checked before any work (or, in a --processes child, the worlds its parent `parsed`:
    `load_parsed`)."""

    configs, groups, families = [], [], []
    for point, robot, family in points:  # every family point: its modes × sweep grid, on its own worlds
        first = len(configs)
        configs += [dataclasses.replace(c, sweep=tuple(point.items()) + c.sweep)
                    for c in make_configs(base if robot is None else base.replace(robot_radius=robot), modes, sweep)]
        for group in world_groups(configs[first:]):
            groups.append([first + c for c in group])
            families.append(family)
    names = [c.name for c in configs]
    if len(set(names)) < len(names):
        raise ValueError("--sweep values that print alike: give them with fewer digits")
    for config in configs:
        check_params(config.params, where=config.name)
    digest = None
    if worlds_file:
        if parsed is None:
            with open(worlds_file, "rb") as handle:
                digest = hashlib.sha256(handle.read()).hexdigest()
            ids = world_ids(raw_worlds)
            batches = [build_batch(raw_worlds, configs[g[0]].params, seed) for g in groups]
        else:
            ids, batches, digest = parsed.ids, parsed.batches, parsed.digest
        moving = any(b.motion is not None for b in batches)

        def world_chunk(indices, g):
            return slicer(batches[g])(indices)
    else:
        ids = np.arange(num_worlds)
        slots = max(f.slots for f in families)  # one shape for every point: one compiled program
        moving = any(f.obstacle_speed > 0 for f in families)

        def world_chunk(indices, g):
            batch = worlds.generate(seed, indices, families[g], params=configs[groups[g][0]].params)
            return tree.pad_slots(batch, slots)

    return Plan(base, configs, groups, ids, world_chunk, horizon(configs), families, seed, worlds_file, digest,
                moving, dict(file_params or {}))


class Parsed(NamedTuple):
    """A world file as a survey's parent parsed and built it, for its --processes children
    (`save_parsed`, `load_parsed`): the file's params overrides, its world ids, each world group's batch,
    and the sha256 of its bytes."""

    overrides: dict
    ids: np.ndarray
    batches: list
    digest: str


PARSED = "worlds.npz"  # in the checkpoint's folder


WORLD_ARRAYS = ("start", "heading", "target", "target_radius", "obstacles", "valid", "key")  # a World's, but motion


def save_parsed(plan: Plan, folder: str) -> None:
    """`plan`'s world file as its parent parsed it (`Parsed`), into the checkpoint's `folder`."""
    arrays = {"overrides": np.array(json.dumps(plan.file_params)), "ids": plan.world_ids,
              "digest": np.array(plan.worlds_file_hash)}
    for g in range(len(plan.groups)):
        batch = plan.world_chunk(np.arange(plan.num_worlds), g)
        fields = {f: getattr(batch, f) for f in WORLD_ARRAYS}
        if batch.motion is not None:
            fields |= {"motion.velocity": batch.motion.velocity, "motion.bounds": batch.motion.bounds}
        arrays |= {f"{g}.{name}": np.asarray(value) for name, value in fields.items()}
    with open(os.path.join(folder, PARSED), "wb") as handle:
        np.savez(handle, **arrays)


def load_parsed(out: str) -> Parsed:
    """What the parent of a --processes child saved (`save_parsed`) in the checkpoint under `out`."""
    with np.load(os.path.join(out, CHECKPOINT_FOLDER, PARSED)) as stored:
        batches = []
        while f"{len(batches)}.start" in stored.files:
            g = len(batches)
            motion = Motion(stored[f"{g}.motion.velocity"], stored[f"{g}.motion.bounds"]) \
                if f"{g}.motion.velocity" in stored.files else None
            batches.append(World(*(stored[f"{g}.{f}"] for f in WORLD_ARRAYS), motion=motion))
        return Parsed(json.loads(str(stored["overrides"])), stored["ids"], batches, str(stored["digest"]))


ORACLE_NOTICE = 100  # obstacles above which `end_warnings` says what the oracle costs


def end_warnings(plan: Plan, oracle: bool = False) -> list[str]:
    """One line per world of a world file whose start or target lies inside a circle of influence (the
    families never draw such worlds): the orbital controller may then circle for ever; one per
    configuration of a family whose t_max is shorter than the straight line from start to target takes at
    v_max (a large `size`): every run would time out; and, with the shortest-path `oracle`, one where a
    world has more than ORACLE_NOTICE obstacles: its cost grows faster than the runs'."""

    lines = []
    if oracle:
        if plan.worlds_file:
            slots = max(int(np.asarray(plan.world_chunk(np.arange(plan.num_worlds), g).valid).sum(-1).max(initial=0))
                        for g in range(len(plan.groups)))
        else:
            slots = max(family.slots for family in plan.families)
        if slots > ORACLE_NOTICE:
            lines.append(f"{slots} obstacles: the shortest-path oracle (passable, shortest_path, SPL) may cost more "
                         "than the runs at this size (about 0.09 s per world at 1000 obstacles); --no-oracle skips "
                         "it (docs/reference.md)")
    if not plan.worlds_file:
        for group, family in zip(plan.groups, plan.families):
            distance = math.dist(family.start, family.target)
            for c in group:
                params = plan.configs[c].params
                if float(params.t_max) * float(params.v_max) < distance:
                    lines.append(f"{plan.configs[c].name}: t_max = {float(params.t_max):g} s at v_max = "
                                 f"{float(params.v_max):g} m/s covers less than the {distance:.0f} m from start to "
                                 f"target (family size {family.size:g} m): every run times out; set --param t_max")
        return lines
    for g in range(len(plan.groups)):
        batch = plan.world_chunk(np.arange(plan.num_worlds), g)
        for i, world_id in enumerate(plan.world_ids):
            reasons = ends_in_influence(tree.take_numpy(batch, i), plan.group_params(g))
            if reasons:
                lines.append(f"world {world_id}: {'; '.join(reasons)}: avoidance may never end there "
                             "(docs/reference.md)")
    return lines


def fingerprint(plan: Plan, options: Options, processes: int | None = None) -> dict:
    """What makes a run's results what they are (`checkpoint`): a resume must match it. `processes`:
    the process count it runs as (default this run's)."""

    # The user's planners by where they came from; absent without one, so that a run of the built-in
    # planners keeps the fingerprint it always had (its checkpoints resume).
    plugins = {c.planner: PLUGINS[c.planner] for c in plan.configs if c.planner in PLUGINS}
    return {**({"planners": plugins} if plugins else {}),
            "seed": plan.seed, "worlds": plan.num_worlds, "worlds_file": plan.worlds_file_hash,
            "families": [repr(f) for f in plan.families], "configs": [c.name for c in plan.configs],
            "params": [params_to_json(c.params) for c in plan.configs], "horizon_steps": plan.num_steps,
            "dtype": np.dtype(options.dtype).name, "chunk": options.chunk,
            "processes": jax.process_count() if processes is None else processes,
            "jax_version": jax.__version__, "backend": jax.default_backend(),
            "oracle": options.oracle, "lists": options.lists,
            "world_ids": hashlib.sha256(np.asarray(plan.world_ids, np.int64).tobytes()).hexdigest()}


def _oracle(batch: World, robot_radius: float, rows: int) -> dict:
    """Whether each world of `batch` has a collision-free path for a robot of `robot_radius`, and its
    length (orbital_jax.oracle, exact), as `rows` equal rows (one per configuration of its group)."""

    passable, length = shortest_paths(batch, robot_radius)
    return {"passable": np.tile(passable, (rows, 1)), "shortest_path": np.tile(length, (rows, 1))}


def _run_groups(plan: Plan, blocks: Sequence[np.ndarray], options: Options, progress: bool, load: dict,
                checkpoint, report_resumed: bool = True) -> dict:
    """Every configuration on the worlds of `blocks` (contiguous runs of global indices, one per process
    share), each world group on the worlds built for it, chunk by chunk: a chunk finished earlier (by an
    interrupted run, or by a local process) is read back from `checkpoint`, the others are computed and
    saved there as they finish. The results in configuration order, (configs, worlds of the blocks)."""
    width = sum(len(block) for block in blocks)
    oracle_compile = None
    # compiled (or loaded) beside the first chunk's programs, unless the interpreter takes the whole search
    if options.oracle and width * len(plan.groups) * plan.obstacle_slots() > INTERPRETED_WORK:
        oracle_compile = compile_in_background()
    table, resumed, chunks, computed = {}, 0, 0, 0
    bar = tqdm(total=width * len(plan.groups), unit="world", disable=not progress, desc="survey")
    for g, members in enumerate(plan.groups):
        offset = 0
        for block in blocks:
            for start in range(0, len(block), options.chunk):
                piece = block[start:start + options.chunk]
                stored = checkpoint.load(g, int(piece[0]), len(piece))
                if stored is None:
                    stats = {}
                    first = not computed  # its phases carry the loading of the compiled programs
                    if first:
                        say(progress, "compiling the survey's programs (a first run compiles them, later runs "
                                      "load them from the cache)…")
                        hits, began = compile_cache.loaded(), time.perf_counter()
                    # built once, for the run and for the oracle (the oracle used to build them again)
                    batch = jax.tree.map(np.asarray, plan.world_chunk(piece, g))
                    if first:
                        mark("first chunk: worlds built")
                    part = run(slicer(batch), len(piece),
                               [plan.configs[c] for c in members], plan.num_steps, chunk=options.chunk,
                               dtype=options.dtype, progress=False, slots=options.slots,
                               min_slots=options.min_slots, devices=options.devices, stats=stats,
                               lists=plan.list_capacities(g, options.lists))
                    if first:
                        mark("first chunk: run")
                        how = "loaded from the cache" if compile_cache.loaded() > hits else "compiled"
                        say(progress, f"programs {how}; the first chunk ran in {time.perf_counter() - began:.1f} s")
                    if options.oracle:
                        if oracle_compile is not None and oracle_compile.is_alive():
                            say(progress, "waiting for the shortest-path oracle's search to compile (a first run "
                                          "compiles it, later runs load it)…")
                            oracle_compile.join()
                        part |= _oracle(batch, float(plan.group_params(g).robot_radius), len(members))
                        if first:
                            mark("first chunk: oracle")
                    computed += 1
                    load["compile_s"] = load.get("compile_s", 0.0) + stats.pop("compile_s", 0.0)
                    checkpoint.save(g, int(piece[0]), len(piece), part, stats)
                else:
                    part, stats = stored
                    resumed += 1
                chunks += 1
                for key, value in stats.items():
                    load[key] = load.get(key, 0) + value
                for name, rows in part.items():
                    column = table.setdefault(name, np.zeros((len(plan.configs), width), rows.dtype))
                    column[members, offset + start:offset + start + len(piece)] = rows
                bar.update(len(piece))
            offset += len(block)
    bar.close()
    mark("every chunk")
    if resumed and report_resumed:
        print(f"orbital-survey: resumed: {resumed} of {chunks} chunks read back from the interrupted run"
              f"{f' (process {checkpoint.rank})' if checkpoint.rank else ''}", file=sys.stderr)
    return table


def say(progress: bool, text: str) -> None:
    """A phase line on the terminal (stderr, above the progress bar), when the run shows its progress."""
    if progress:
        tqdm.write(f"orbital-survey: {text}", file=sys.stderr)


class ProcessesFailed(RuntimeError):
    """A local process of `run_plan(..., local=...)` failed; `status` is its exit status."""

    def __init__(self, status: int):
        super().__init__(f"a local process failed with exit status {status}")
        self.status = status


def run_share(plan: Plan, options: Options, out: str, rank: int, count: int) -> None:
    """One of `count` local processes (`run_plan(..., local=...)`): compute share `rank` of the worlds,
    each chunk kept on disk under `out` (the run's checkpoint, which the parent has started), chunks
    finished by an interrupted run skipped; then its share's rows and failed worlds (`SharedOutputs`), its
    compile seconds and (process 0) the fig. 11 gain, for the parent, which writes the outputs."""

    checkpoint = Checkpoint(out, fingerprint(plan, options, count), rank)
    checkpoint.join()
    load, share = {}, world_share(plan.num_worlds, count, rank)
    # process 0 shows its share's progress and phases: the parent has nothing to show until they end
    results = _run_groups(plan, [share], options, options.progress and rank == 0, load, checkpoint)
    checkpoint.record_compile(load.get("compile_s", 0.0))
    if rank == 0:  # beside its share, with its compiled program: the parent would load one afresh
        checkpoint.record("fig11", {"gain": fig11_gain(plan, options, sized_for=len(share))})
        mark("fig. 11 gain")
    SharedOutputs(checkpoint.folder, count).write(plan, results, share, rank, options.chunk)
    mark("texts written")


def run_plan(plan: Plan, options: Options, out: str, resume: bool = False, local: tuple | None = None):
    """Run the plan and return (results (configs, worlds), the slot statistics summed over processes with
    the compile seconds and the process count, the checkpoint). Finished chunks are kept under `out`
    (`checkpoint.Checkpoint`); `resume` reads back an interrupted run's.

    Three layouts: one process; `jax.distributed` processes (a cluster), each computing its share (a
    contiguous block of global indices), gathered into every process; or `local` = (count, start): this
    process starts the checkpoint, `start()` runs `count` local processes (each `run_share`, on its own
    core) and returns their exit status, then this process reads their chunks back. Local processes are
    independent JAX programs, not a distributed one: each loads the same compiled programs from the
    persistent cache (jax.distributed's process 1 and up never write it, so they compiled afresh on
    every run) and nothing is gathered over the network."""
    if local is not None:
        count, start = local
        checkpoint = Checkpoint(out, fingerprint(plan, options, count))
        checkpoint.start(resume)
        if plan.worlds_file:  # the children take the worlds checked and built here, not the file
            save_parsed(plan, checkpoint.folder)
        mark("checkpoint started")
        status = start()
        mark("local processes ended")
        if status:
            raise ProcessesFailed(status)
        checkpoint.join()  # every share's chunks, as the processes left them
        load = {}
        blocks = [world_share(plan.num_worlds, count, r) for r in range(count)]
        results = _run_groups(plan, blocks, options, False, load, checkpoint, report_resumed=False)
        return results, load | {"compile_s": checkpoint.compile_seconds(), "processes": count}, checkpoint
    count, rank = jax.process_count(), jax.process_index()
    mine = world_share(plan.num_worlds, count, rank)
    load = {"processes": count}
    checkpoint = Checkpoint(out, fingerprint(plan, options), rank)
    if rank == 0:
        checkpoint.start(resume)
    if count > 1:  # process 0 has cleared or checked the partial results before the others read them
        multihost_utils.sync_global_devices("orbital-survey checkpoint")
    if rank != 0:
        checkpoint.start(resume)
    if len(mine):
        results = _run_groups(plan, [mine], options, options.progress and rank == 0, load, checkpoint)
    else:  # fewer worlds than processes: this one gathers empty columns of the same types
        results = empty_results(plan.world_chunk(np.arange(1), 0), plan.configs, options.dtype)
        if options.oracle:
            results |= {"passable": np.zeros((len(plan.configs), 0), bool),
                        "shortest_path": np.zeros((len(plan.configs), 0), np.float64)}
        if any(plan.list_capacities(g, options.lists) for g in range(len(plan.groups))):  # as the others have
            results |= {"list_overflow": np.zeros((len(plan.configs), 0), bool)}
    if count == 1:
        return results, load, checkpoint
    share = -(-plan.num_worlds // count)
    padded = {k: np.zeros((len(plan.configs), share), v.dtype) for k, v in results.items()}
    for k in padded:
        padded[k][:, : len(mine)] = results[k]
    gathered = multihost_utils.process_allgather(padded)
    merged = {k: np.concatenate(list(v), axis=1)[:, :plan.num_worlds] for k, v in gathered.items()}
    totals = multihost_utils.process_allgather(np.array([load.get("live_steps", 0), load.get("slot_steps", 0)]))
    return merged, {"live_steps": int(totals[:, 0].sum()), "slot_steps": int(totals[:, 1].sum()),
                    "compile_s": load.get("compile_s", 0.0), "processes": count}, checkpoint


def fig11_gain(plan: Plan, options: Options, sized_for: int | None = None) -> float | None:
    """Orbital vs reactive on the fig. 11 world (1 − T_orbital/T_reactive), None when the plan has not
    both modes at the base params or one fails there. Run with the survey's chunk, slots and devices, its
    programs sized as for the `sized_for` worlds this process surveyed (default its share): the default
    survey's compiled program then runs it, a few hundredths of a second instead of a compile."""

    # the fig. 11 world and the base params do not change along a sweep of the obstacle family alone
    modes = [c.mode for c in plan.configs if all(k in FAMILY_PARAMS for k, _ in c.sweep)]
    if plan.worlds_file or not {"orbital", "reactive"} <= set(modes):
        return None
    if sized_for is None:
        sized_for = len(world_share(plan.num_worlds, jax.process_count(), jax.process_index()))
    pair = make_configs(plan.base, ["orbital", "reactive"])
    world = stack_worlds([scenarios.fig11(plan.base)])
    r = run(slicer(world), 1, pair, plan.num_steps, chunk=options.chunk, dtype=options.dtype, progress=False,
            slots=options.slots, min_slots=options.min_slots, devices=options.devices, sized_for=sized_for)
    if not r["reached"].all():
        return None
    return float(1 - r["time_to_target"][0, 0] / r["time_to_target"][1, 0])


class SharedOutputs:
    """The runs.csv rows and failures.json worlds of each local process's share, which the process
    writes (`write`) into the run's checkpoint folder: the formatting runs on every core, and the parent
    joins the texts in order (`runs`, `failures`) into the files one process would have written."""

    def __init__(self, folder: str, count: int):
        self.folder, self.count = folder, count

    def _runs(self, c: int, rank: int) -> str:
        return os.path.join(self.folder, f"runs-c{c}-r{rank}.csv")

    def _failures(self, g: int, rank: int) -> str:
        return os.path.join(self.folder, f"failures-g{g}-r{rank}.json")

    def write(self, plan: Plan, results: dict, indices: np.ndarray, rank: int, block: int) -> None:
        """Process `rank`'s texts, of the results on its worlds `indices` (global)."""

        if not len(indices):  # a share without worlds (fewer worlds than processes): empty texts
            for path in [self._runs(c, rank) for c in range(len(plan.configs))] + \
                        [self._failures(g, rank) for g in range(len(plan.groups))]:
                write_atomic(path, "")
            return
        for c, config in enumerate(plan.configs):
            write_atomic(self._runs(c, rank), config_rows(config, c, results, plan.world_ids[indices]))
        for g in range(len(plan.groups)):
            write_atomic(self._failures(g, rank), separated(failure_entries(plan, results, block, indices, g)))

    def complete(self, plan: Plan) -> bool:
        """Whether every process wrote its texts."""
        return all(os.path.isfile(self._runs(c, r)) for c in range(len(plan.configs)) for r in range(self.count)) \
            and all(os.path.isfile(self._failures(g, r)) for g in range(len(plan.groups)) for r in range(self.count))

    def runs(self, plan: Plan):
        """runs.csv after its header, as text blocks: every configuration's rows, process by process."""
        for c in range(len(plan.configs)):
            for r in range(self.count):
                yield from _blocks(self._runs(c, r))

    def failures(self, plan: Plan):
        """failures.json's worlds as `worldfile.iter_dump_parts` parts, group by group, process by process."""
        for g in range(len(plan.groups)):
            for r in range(self.count):
                yield _blocks(self._failures(g, r))


def _blocks(path: str, size: int = 1 << 20):
    """The text of a file, `size` characters at a time."""
    with open(path, encoding="utf-8", newline="") as handle:
        yield from iter(lambda: handle.read(size), "")
