"""orbital-survey: the paper's Monte-Carlo survey (§VI) and larger ones, from the command line.

With no flags: 1000 worlds of the `paper` family, orbital vs reactive, results in out/survey/.
Bad input gets one error line and exit status 2, before anything is written; `--compare` exits 1 when
the run differs from the baseline table.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import os
import platform
import sys
import time
from typing import Callable

import numpy as np

from experiments._cli import Parser, UsageError, check_out_dir


# Random-world flags: None when not given, so that a world file given with them is an error, not ignored.
RANDOM_WORLD_DEFAULTS = {"worlds": 1000, "family": "paper", "obstacles": 25}
# Family parameters (worlds.FAMILY_PARAMS) and the robot's radius, which a family point sets for its runs.
FAMILY_KEYS = ("obstacles", "r_min", "r_max", "max_overlap", "obstacle_speed", "robot_radius")
OUTPUTS = ("runs.csv", "summary.json", "failures.json")


def build_parser() -> argparse.ArgumentParser:
    from orbital_jax.survey import MODES
    from orbital_jax.types import PARAM_NAMES
    from orbital_jax.worlds import FAMILIES

    p = Parser(prog="orbital-survey", description=__doc__.splitlines()[0],
               epilog="Params, from lowest to highest precedence: the defaults (docs/reference.md), the world "
                      "file's \"params\", --param, --sweep; the modes set their own flags, which --param and "
                      "--sweep may not set. Params fields: " + ", ".join(PARAM_NAMES) + ". Uncertainty "
                      "(docs/robustness.md), each redrawn every period from the world's key: obstacle_noise [m] "
                      "and radius_noise [m] (standard deviations of each perceived obstacle centre, per axis, "
                      "and radius), pose_noise [m] and heading_noise [rad] (of the robot's own pose "
                      "estimate), sensing_range [m] (obstacles whose surface is farther are not seen; inf, "
                      "the default: unlimited), v_noise [m/s] and w_noise [rad/s] (added to the applied "
                      "speeds); family parameter obstacle_speed [m/s] (each obstacle moves at it in a random "
                      "direction). Outputs and their columns: docs/reference.md.")
    p.add_argument("--worlds", type=int, help="number of random worlds (default 1000)")
    p.add_argument("--obstacles", type=int, help="obstacles per world (default 25)")
    p.add_argument("--family", help=f"random world family: {', '.join(FAMILIES)} (default paper)")
    p.add_argument("--family-param", action="append", default=[], metavar="KEY=VALUE",
                   help=f"set a family parameter: {', '.join(FAMILY_KEYS)} (docs/reference.md)")
    p.add_argument("--family-sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a family parameter (inf allowed); each point's worlds are drawn for its values "
                        "(world i from the same key at every point), all points run in one batch; several "
                        "--family-sweep flags make a grid")
    p.add_argument("--seed", type=int, default=0,
                   help="world i is drawn from fold_in(key(seed), i), its noise from that key's noise "
                        "stream (a world file's world of id i too); also seeds the bootstrap (default 0)")
    p.add_argument("--modes", default="orbital,reactive",
                   help=f"comma-separated configurations, of: {', '.join(MODES)} (default orbital,reactive)")
    p.add_argument("--pair", action="append", default=[], metavar="A:B",
                   help="compute the paired time gain 1 − T_A/T_B of mode A over mode B (both in --modes) on "
                        "the worlds both reach; several --pair flags for several pairs (default: each "
                        "orbital… mode against the reactive… mode of the same suffix, and each other planner's mode "
                        "(apf, dwa…) against orbital)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="set a Params field; wins over the world file's params")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a Params field (wins over --param); several --sweep flags make a grid")
    p.add_argument("--chunk", type=int, default=1024, help="worlds per compiled chunk (default 1024)")
    p.add_argument("--slots", type=int, default=256,
                   help="jobs (world × config) run side by side on each device (default 256)")
    p.add_argument("--min-slots", type=int, default=128,
                   help="halve the slots down to this many as a chunk's queue runs dry (default 128)")
    p.add_argument("--devices", type=int, default=0,
                   help="devices to shard the worlds over (default 0: all; on a CPU, one per core)")
    p.add_argument("--x64", action="store_true", help="run in float64 (default float32)")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="compile every program afresh instead of loading it from the persistent cache "
                        "(default: ~/.cache/orbital_jax/xla, or the folder ORBITAL_JAX_COMPILE_CACHE names; "
                        "ORBITAL_JAX_COMPILE_CACHE=off turns it off)")
    p.add_argument("--worlds-file", metavar="FILE",
                   help="JSON world file (docs/reference.md) instead of random worlds; not with --worlds, "
                        "--family or --obstacles. Replays failures.json")
    p.add_argument("--out", default=os.path.join("out", "survey"),
                   help="output folder (default out/survey); earlier outputs of a survey there are replaced")
    p.add_argument("--compare", metavar="BASELINE.csv",
                   help="summarise the differences from this runs.csv and exit 1 if outcomes or times differ")
    p.add_argument("--tolerance", type=float, default=0.5, metavar="SECONDS",
                   help="--compare counts a time to target as changed when it moved by more than "
                        "max(SECONDS, 1 %% of the baseline's) (default 0.5)")
    p.add_argument("--plots", action="store_true", help="also write the survey plots into --out")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run of this same command in --out: compute only the chunks "
                        "it did not finish (each finished chunk is kept on disk as it completes); a different "
                        "configuration is refused")
    p.add_argument("--no-oracle", dest="oracle", action="store_false",
                   help="skip the shortest collision-free path of each world (runs.csv's passable and "
                        "shortest_path, SPL and success on passable worlds)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", metavar="HOST:PORT", help="multi-process run: address of process 0")
    p.add_argument("--num-processes", type=int, default=1, help="multi-process run: number of processes")
    p.add_argument("--process-id", type=int, default=0, help="multi-process run: this process's rank")
    p.add_argument("--processes", type=int, default=1,
                   help="run as this many local processes, one per CPU core (default 1; see README)")
    p.add_argument("--pin-core", type=int, help=argparse.SUPPRESS)  # set by --processes for each child
    return p


def _key_value(text: str, flag: str) -> tuple[str, str]:
    if "=" not in text:
        raise UsageError(f"{flag} {text!r}: expected KEY=VALUE")
    key, value = text.split("=", 1)
    return key.strip(), value.strip()


def _param_value(key: str, text: str, flag: str):
    from orbital_jax.worldfile import parse_param_value

    raw = text.lower()
    value = True if raw == "true" else False if raw == "false" else None
    if value is None:
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"{flag} {key}={text}: not a number") from None
    return parse_param_value(key, value, where=flag)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a checked command runs: its configurations, grouped by the worlds they need, and the worlds."""

    base: object  # Params: defaults < world file's params < --param
    configs: list  # survey.Config, every mode at every sweep point
    groups: list  # config indices per world group (survey.world_groups)
    world_ids: np.ndarray  # the id of each world, in runs.csv and failures.json
    world_chunk: Callable  # (global world indices, group index) -> World batch built for that group
    num_steps: int  # static horizon: every configuration runs to its own t_max at its own dt
    families: list  # the worlds.Family of each group (None for a world file)

    @property
    def num_worlds(self) -> int:
        return len(self.world_ids)

    def group_params(self, g: int):
        return self.configs[self.groups[g][0]].params


def _assignments(texts, flag: str) -> dict[str, str]:
    """KEY=VALUE texts as a dict; a key given twice is an error (the last one would silently win)."""
    out = {}
    for text in texts:
        key, value = _key_value(text, flag)
        if key in out:
            raise UsageError(f"{flag} {key} is given twice")
        out[key] = value
    return out


def _configure(args) -> Plan:
    """Validate every flag and input; returns what the run needs. Nothing is written here."""
    from orbital_jax import Params, stack_worlds, worlds
    from orbital_jax.survey import MODES, horizon, make_configs, slicer, world_groups
    from orbital_jax.worldfile import build, check_params, parse, read, world_ids

    given = [f"--{k}" for k in RANDOM_WORLD_DEFAULTS if getattr(args, k) is not None]
    given += [flag for flag in ("--family-param", "--family-sweep") if getattr(args, flag[2:].replace("-", "_"))]
    if args.worlds_file and given:
        raise UsageError(f"--worlds-file gives the worlds: leave out {' and '.join(given)}")
    if args.obstacles is not None and any(_key_value(t, "--family-param")[0] == "obstacles" for t in args.family_param):
        raise UsageError("--obstacles and --family-param obstacles: give one")
    for key, default in RANDOM_WORLD_DEFAULTS.items():
        setattr(args, key, default if getattr(args, key) is None else getattr(args, key))
    if args.worlds < 1:
        raise UsageError(f"--worlds must be at least 1, got {args.worlds}")
    if args.obstacles < 1:
        raise UsageError(f"--obstacles must be at least 1, got {args.obstacles}")
    if args.chunk < 1:
        raise UsageError(f"--chunk must be at least 1, got {args.chunk}")
    if args.slots < 1 or args.min_slots < 1:
        raise UsageError(f"--slots and --min-slots must be at least 1, got {args.slots} and {args.min_slots}")
    import jax

    available = len(jax.local_devices())
    if not 0 <= args.devices <= available:
        raise UsageError(f"--devices {args.devices}: {available} device(s) available")
    args.devices = args.devices or available
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed must be in [0, 2**32), got {args.seed}")
    if args.family not in worlds.FAMILIES:
        raise UsageError(f"--family {args.family!r}: choose one of {', '.join(worlds.FAMILIES)}")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    args.pairs = [_pair(text, modes) for text in args.pair]
    if len(set(args.pairs)) < len(args.pairs):
        raise UsageError("--pair: a pair is given twice")
    base = Params()
    if args.worlds_file:
        overrides, raw_worlds = parse(read(args.worlds_file), source=args.worlds_file)
        base = check_params(base.replace(**overrides), where=args.worlds_file)
        ids = world_ids(raw_worlds)
    overrides = _assignments(args.param, "--param")
    for key in overrides:
        setters = [m for m in modes if key in MODES.get(m, {})]
        if setters:
            raise UsageError(f"--param {key}: the mode {setters[0]!r} sets it; choose the modes instead")
    base = check_params(base.replace(**{k: _param_value(k, v, "--param") for k, v in overrides.items()}),
                        where="--param")
    sweep = {key: [_param_value(key, v, "--sweep") for v in values.split(",")]
             for key, values in _assignments(args.sweep, "--sweep").items()}
    points = _family_points(args, set(overrides) | set(sweep))
    if "robot_radius" in args.family_fixed:  # the run's robot: every output that records the run sees it
        base = check_params(base.replace(robot_radius=args.family_fixed["robot_radius"]), where="--family-param")
    configs, groups, families = [], [], []
    for point, robot in points:  # every family point: its modes × sweep grid, on its own worlds
        first = len(configs)
        configs += [dataclasses.replace(c, sweep=tuple(point.items()) + c.sweep)
                    for c in make_configs(base if robot is None else base.replace(robot_radius=robot), modes, sweep)]
        for group in world_groups(configs[first:]):
            groups.append([first + c for c in group])
            families.append(None if args.worlds_file else _make_family(args, point))
    names = [c.name for c in configs]
    if len(set(names)) < len(names):
        raise UsageError("--sweep values that print alike: give them with fewer digits")
    for config in configs:
        check_params(config.params, where=config.name)
    if args.worlds_file:  # each group's worlds built (and checked) with its own params, before any work
        batches = [stack_worlds(build(raw_worlds, configs[g[0]].params, args.seed)) for g in groups]

        def world_chunk(indices, g):
            return slicer(batches[g])(indices)
    else:
        ids = np.arange(args.worlds)
        slots = max(f.slots for f in families)  # one shape for every point: one compiled program

        def world_chunk(indices, g):
            batch = worlds.generate(args.seed, indices, families[g], params=configs[groups[g][0]].params)
            return _pad_slots(batch, slots)

    moving = (any(b.motion is not None for b in batches) if args.worlds_file
              else any(f.obstacle_speed > 0 for f in families))
    if moving and args.oracle:  # the oracle's shortest path is through standing obstacles
        print("orbital-survey: note: obstacles move: the shortest-path oracle (passable, shortest_path, SPL) "
              "assumes standing obstacles and is skipped", file=sys.stderr)
        args.oracle = False
    return Plan(base, configs, groups, ids, world_chunk, horizon(configs), families)


def _family_values(text: str, flag: str, key: str) -> list[float]:
    """The numbers of a family flag's value (obstacle counts as ints where they are whole)."""
    values = []
    for v in text.split(","):
        try:
            values.append(float(v))
        except ValueError:
            raise UsageError(f"{flag} {key}={v}: not a number") from None
    return [int(v) if key == "obstacles" and float(v).is_integer() else v for v in values]


def _family_points(args, param_keys: set) -> list[tuple[dict, float | None]]:
    """The family points: the grid of --family-sweep values (one point without it), each as its swept
    values and the robot radius it sets (None: the params'). --family-param values hold at every point."""
    fixed = _assignments(args.family_param, "--family-param")
    swept = _assignments(args.family_sweep, "--family-sweep")
    for key in list(fixed) + list(swept):
        if key not in FAMILY_KEYS:
            raise UsageError(f"unknown family parameter {key!r}; known: {', '.join(FAMILY_KEYS)}")
    both = set(fixed) & set(swept)
    if both:
        raise UsageError(f"--family-param and --family-sweep both set {sorted(both)[0]}")
    if "robot_radius" in (set(fixed) | set(swept)) and "robot_radius" in param_keys:
        raise UsageError("robot_radius is set by the family and by --param or --sweep: give it once")
    args.family_fixed = {k: _family_values(v, "--family-param", k)[0] for k, v in fixed.items()}
    grid = {k: _family_values(v, "--family-sweep", k) for k, v in swept.items()}
    args.family_grid = grid
    for key, values in grid.items():
        if len(set(values)) < len(values):
            raise UsageError(f"--family-sweep {key}: needs distinct values")
    points = [dict(zip(grid, values)) for values in itertools.product(*grid.values())]
    out = []
    for point in points:
        every = {**args.family_fixed, **point}
        _check_family_point(args, every)
        out.append((point, point.get("robot_radius")))  # a fixed one is the base params' (see _configure)
    return out


def _make_family(args, point: dict):
    """The worlds.Family of a family point (its robot radius goes to Params instead)."""
    from orbital_jax import worlds

    every = {"obstacles": args.obstacles, **args.family_fixed, **point}
    return worlds.make_family(args.family, **{k: v for k, v in every.items() if k != "robot_radius"})


def _check_family_point(args, values: dict) -> None:
    """A family point's values, checked (one error line) before any work."""
    if "robot_radius" in values and not 0 <= values["robot_radius"] < math.inf:
        raise UsageError(f"family parameter robot_radius must be finite and >= 0, got {values['robot_radius']}")
    try:
        _make_family(args, values)
    except ValueError as error:
        raise UsageError(f"family {args.family}: {error}") from None


def _pad_slots(batch, slots: int):
    """A World batch with its obstacle slots padded (invalid) to `slots`."""
    import jax

    extra = slots - batch.obstacles.shape[1]
    if extra == 0:
        return batch
    motion = batch.motion
    if motion is not None:
        motion = dataclasses.replace(motion, velocity=np.pad(np.asarray(motion.velocity), ((0, 0), (0, extra), (0, 0))))
    return dataclasses.replace(jax.tree.map(np.asarray, batch),
                               obstacles=np.pad(np.asarray(batch.obstacles), ((0, 0), (0, extra), (0, 0))),
                               valid=np.pad(np.asarray(batch.valid), ((0, 0), (0, extra))), motion=motion)


def _warn_about_ends(plan: Plan, args) -> None:
    """One warning line per world of a world file whose start or target lies inside a circle of
    influence (the families never draw such worlds): the orbital controller may then circle for ever."""
    from orbital_jax.worldfile import ends_in_influence

    if not args.worlds_file:
        return
    for g in range(len(plan.groups)):
        batch = plan.world_chunk(np.arange(plan.num_worlds), g)
        for i, world_id in enumerate(plan.world_ids):
            reasons = ends_in_influence(_world_at(batch, i), plan.group_params(g))
            if reasons:
                print(f"orbital-survey: warning: world {world_id}: {'; '.join(reasons)}: avoidance may never "
                      "end there (docs/reference.md)", file=sys.stderr)


def _world_at(batch, i):
    """World i of a batch, as numpy arrays."""
    import jax

    return jax.tree.map(lambda a: np.asarray(a)[i], batch)


def _pair(text: str, modes: list[str]) -> tuple[str, str]:
    """The (A, B) of `--pair A:B`, both modes of the run and different."""
    a, colon, b = text.partition(":")
    if not colon or not a.strip() or not b.strip():
        raise UsageError(f"--pair {text!r}: expected A:B, two modes of --modes")
    a, b = a.strip(), b.strip()
    missing = [m for m in (a, b) if m not in modes]
    if missing:
        raise UsageError(f"--pair {text}: {missing[0]!r} is not one of --modes ({', '.join(modes)})")
    if a == b:
        raise UsageError(f"--pair {text}: a mode against itself")
    return a, b


def _summary(plan: Plan, results, fig11_gain, args, wall) -> dict:
    import jax

    from orbital_jax.report import config_summaries, paired_summaries
    from orbital_jax.worldfile import params_to_json

    summary = {"configs": config_summaries(plan.configs, results, plan.groups, plan.families),
               "paired": paired_summaries(plan.configs, results, args.pairs, args.seed)}
    summary.update(
        fig11_gain=fig11_gain,
        run={
            "family": None if args.worlds_file else args.family,
            "worlds_file": args.worlds_file,
            "worlds": plan.num_worlds,
            "obstacles": None if args.worlds_file or "obstacles" in args.family_grid else
            int(args.family_fixed.get("obstacles", args.obstacles)),
            "family_params": None if args.worlds_file else args.family_fixed,
            "family_sweep": None if args.worlds_file else args.family_grid,
            "seed": args.seed,
            "dtype": "float64" if args.x64 else "float32",
            "chunk": args.chunk,
            "slots": args.slots,
            "min_slots": args.min_slots,
            "devices": args.devices,
            "params": params_to_json(plan.base),
            "horizon_steps": plan.num_steps,
            "jax_version": jax.__version__,
            "device": str(jax.devices()[0].device_kind),
            "backend": jax.default_backend(),
            "python": platform.python_version(),
            "wall_time_s": wall,
        },
    )
    return summary


def _failures(plan: Plan, results):
    """The failed worlds as world-file entries (with their ids), built 1024 at a time as they are written
    (at 10^6 worlds about 300 000 fail: the file is streamed, not held in memory). A sweep over a world
    parameter builds each point's worlds with its own value: a world is written once, as built for the
    first group of configurations in which it failed."""
    from orbital_jax.noise import resolve
    from orbital_jax.stats import failure_type
    from orbital_jax.survey import stack_params
    from orbital_jax.worldfile import world_to_json

    # Noisy runs replay only with their worlds' noise keys: failures.json then carries them.
    noisy = resolve(stack_params(plan.configs, np.float64)).drawn
    bad = results["collided"] | ~results["reached"]
    first = np.full(plan.num_worlds, len(plan.groups))
    for g in reversed(range(len(plan.groups))):
        first[bad[plan.groups[g]].any(axis=0)] = g
    for g in range(len(plan.groups)):
        positions = np.flatnonzero(first == g)
        for start in range(0, positions.size, 1024):
            part = positions[start:start + 1024]
            batch = plan.world_chunk(part, g)
            for j, i in enumerate(part):
                meta = {"failures": {
                    cfg.name: failure_type(results["reached"][c, i], results["collided"][c, i],
                                           results["switches"][c, i])
                    for c, cfg in enumerate(plan.configs) if bad[c, i]}}
                yield world_to_json(_world_at(batch, j), meta, id=plan.world_ids[i], with_key=noisy)


def _fig11_gain(plan: Plan, args, dtype):
    """Orbital vs reactive on the fig. 11 world. With the same chunk, slots and devices as the survey
    (the padding of a chunk is not run), the default run reuses the survey's compiled program."""
    from orbital_jax import scenarios, stack_worlds
    from orbital_jax.survey import make_configs, run, slicer

    from orbital_jax.worlds import FAMILY_PARAMS

    # the fig. 11 world and the base params do not change along a sweep of the obstacle family alone
    modes = [c.mode for c in plan.configs if all(k in FAMILY_PARAMS for k, _ in c.sweep)]
    if not {"orbital", "reactive"} <= set(modes):
        return None
    pair = make_configs(plan.base, ["orbital", "reactive"])
    world = stack_worlds([scenarios.fig11(plan.base)])
    r = run(slicer(world), 1, pair, plan.num_steps, chunk=args.chunk, dtype=dtype, progress=False,
            slots=args.slots, min_slots=args.min_slots, devices=args.devices)
    if not r["reached"].all():
        return None
    return float(1 - r["time_to_target"][0, 0] / r["time_to_target"][1, 0])


def _run_groups(plan: Plan, indices: np.ndarray, args, dtype, progress: bool, load: dict, checkpoint) -> dict:
    """Every configuration on the worlds `indices` (global), each world group on the worlds built for it,
    chunk by chunk: a chunk finished by an interrupted run is read back from `checkpoint`, the others are
    computed and saved there as they finish. The results in configuration order, (configs, worlds)."""
    from tqdm.auto import tqdm

    from orbital_jax.survey import run

    table, resumed, chunks = {}, 0, 0
    bar = tqdm(total=len(indices) * len(plan.groups), unit="world", disable=not progress, desc="survey")
    for g, members in enumerate(plan.groups):
        for start in range(0, len(indices), args.chunk):
            piece = indices[start:start + args.chunk]
            stored = checkpoint.load(g, int(piece[0]), len(piece))
            if stored is None:
                stats = {}
                part = run(lambda idx, g=g, piece=piece: plan.world_chunk(piece[idx], g), len(piece),
                           [plan.configs[c] for c in members], plan.num_steps, chunk=args.chunk, dtype=dtype,
                           progress=False, slots=args.slots, min_slots=args.min_slots, devices=args.devices,
                           stats=stats)
                if args.oracle:
                    part |= _oracle(plan, piece, g, args.chunk, False, len(members))
                load["compile_s"] = load.get("compile_s", 0.0) + stats.pop("compile_s", 0.0)
                checkpoint.save(g, int(piece[0]), len(piece), part, stats)
            else:
                part, stats = stored
                resumed += 1
            chunks += 1
            for key, value in stats.items():
                load[key] = load.get(key, 0) + value
            for name, rows in part.items():
                column = table.setdefault(name, np.zeros((len(plan.configs), len(indices)), rows.dtype))
                column[members, start:start + len(piece)] = rows
            bar.update(len(piece))
    bar.close()
    if resumed:
        print(f"orbital-survey: resumed: {resumed} of {chunks} chunks read back from the interrupted run"
              f"{f' (process {checkpoint.rank})' if checkpoint.rank else ''}", file=sys.stderr)
    return table


def _check_resume(plan: Plan, args, cores) -> None:
    """--resume: the interrupted run in --out must be this configuration's (as run by `cores` local
    processes, when --processes starts them)."""
    from orbital_jax.checkpoint import Checkpoint

    run = fingerprint(plan, args, np.float64 if args.x64 else np.float32)
    if cores:
        run["processes"] = len(cores)
    Checkpoint(args.out, run).check()


def fingerprint(plan: Plan, args, dtype) -> dict:
    """What makes a run's results what they are (`checkpoint`): a resume must match it."""
    import hashlib

    import jax

    from orbital_jax.worldfile import params_to_json

    text = None
    if args.worlds_file:
        with open(args.worlds_file, "rb") as handle:
            text = hashlib.sha256(handle.read()).hexdigest()
    return {"seed": args.seed, "worlds": plan.num_worlds, "worlds_file": text,
            "families": [repr(f) for f in plan.families], "configs": [c.name for c in plan.configs],
            "params": [params_to_json(c.params) for c in plan.configs], "horizon_steps": plan.num_steps,
            "dtype": np.dtype(dtype).name, "chunk": args.chunk, "processes": jax.process_count(),
            "jax_version": jax.__version__, "backend": jax.default_backend(),
            "oracle": args.oracle,
            "world_ids": hashlib.sha256(np.asarray(plan.world_ids, np.int64).tobytes()).hexdigest()}


def _oracle(plan: Plan, indices: np.ndarray, g: int, chunk: int, progress: bool, rows: int) -> dict:
    """Whether each world of group g has a collision-free path for its robot, and its length (orbital_jax.
    oracle, exact), as `rows` equal rows (one per configuration of the group)."""
    from tqdm.auto import tqdm

    from orbital_jax.oracle import shortest_paths

    robot = float(plan.group_params(g).robot_radius)
    passable, length = [], []
    for first in tqdm(range(0, len(indices), chunk), desc="shortest paths", disable=not progress):
        ok, ell = shortest_paths(plan.world_chunk(indices[first:first + chunk], g), robot)
        passable.append(ok)
        length.append(ell)
    return {"passable": np.tile(np.concatenate(passable), (rows, 1)),
            "shortest_path": np.tile(np.concatenate(length), (rows, 1))}


def _run_share(plan: Plan, args, dtype):
    """This process's share of the worlds (a contiguous block of global indices), gathered from every
    process into the full (configs, worlds) table, and the slot statistics summed over processes; and the
    run's `checkpoint` (its finished chunks on disk)."""
    import jax
    from jax.experimental import multihost_utils

    from orbital_jax.survey import empty_results

    from orbital_jax.checkpoint import Checkpoint
    from orbital_jax.parallel import world_share

    count, rank = jax.process_count(), jax.process_index()
    mine = world_share(plan.num_worlds, count, rank)
    load = {}
    checkpoint = Checkpoint(args.out, fingerprint(plan, args, dtype), rank)
    if rank == 0:
        checkpoint.start(args.resume)
    if count > 1:  # process 0 has cleared or checked the partial results before the others read them
        multihost_utils.sync_global_devices("orbital-survey checkpoint")
    if rank != 0:
        checkpoint.start(args.resume)
    if len(mine):
        results = _run_groups(plan, mine, args, dtype, not args.no_progress and rank == 0, load, checkpoint)
    else:  # fewer worlds than processes: this one gathers empty columns of the same types
        results = empty_results(plan.world_chunk(np.arange(1), 0), plan.configs, dtype)
        if args.oracle:
            results |= {"passable": np.zeros((len(plan.configs), 0), bool),
                        "shortest_path": np.zeros((len(plan.configs), 0), np.float64)}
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
                    "compile_s": load.get("compile_s", 0.0)}, checkpoint


def _check_process_flags(args) -> None:
    """Flags that cannot go with --processes (checked before anything else)."""
    if args.processes < 1:
        raise UsageError(f"--processes must be at least 1, got {args.processes}")
    if args.processes > 1 and args.coordinator is not None:
        raise UsageError("--processes starts its own processes: give it or --coordinator, not both")
    if args.processes > 1 and args.devices > 1:
        raise UsageError("--processes runs one device per process: leave --devices out")


def _params_line(plan: Plan) -> str:
    """The effective base params for the terminal: every field (those the modes set left out), `*` on
    those that differ from the defaults; swept fields named."""
    from orbital_jax import Params
    from orbital_jax.survey import MODES
    from orbital_jax.worldfile import params_to_json

    mode_set = {k for c in plan.configs for k in MODES[c.mode]}
    swept = [k for k, _ in plan.configs[0].sweep]
    default = params_to_json(Params())
    shown = lambda v: str(v).lower() if isinstance(v, bool) else "inf" if v is None else f"{v:g}"  # noqa: E731
    cells = [f"{k}={shown(v)}{'*' if v != default[k] else ''}"
             for k, v in params_to_json(plan.base).items() if k not in mode_set and k not in swept]
    return ("params (* not the default): " + " ".join(cells)
            + (f"; swept: {', '.join(swept)}" if swept else ""))


def _strict_json(value):
    """`value` with its infinite or NaN numbers as the strings "inf", "-inf", "nan" (strict JSON has no
    such numbers, and the default family's overlap bound is infinite)."""
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _remove_stale(out: str, written: list[str]) -> None:
    """Remove the survey outputs of an earlier run in `out` that this run did not write (the plots of a
    run with --plots, rerun without it), so that the folder describes one run."""
    from orbital_jax.plotting import SURVEY_FILES

    kept = {os.path.abspath(p) for p in written}
    for name in OUTPUTS + SURVEY_FILES:
        path = os.path.abspath(os.path.join(out, name))
        if path not in kept and os.path.isfile(path):
            os.unlink(path)


def _survey(args, plan: Plan) -> int:
    """Run the checked survey, write its outputs and print its table; the exit status."""
    import jax

    from orbital_jax import report
    from orbital_jax.worldfile import iter_dumps

    dtype = np.float64 if args.x64 else np.float32
    started = time.perf_counter()
    results, load, checkpoint = _run_share(plan, args, dtype)
    wall = time.perf_counter() - started
    if jax.process_index() != 0:
        return 0  # process 0 writes the merged outputs
    fig11 = None if args.worlds_file else _fig11_gain(plan, args, dtype)
    summary = _summary(plan, results, fig11, args, wall)
    summary["run"]["live_fraction"] = load["live_steps"] / max(load["slot_steps"], 1)
    summary["run"]["compile_s"] = load.get("compile_s", 0.0)  # this process's (process 0's)
    summary["run"]["processes"] = jax.process_count()
    written = [os.path.join(args.out, name) for name in OUTPUTS]
    report.write_atomic(written[0], report.runs_rows(plan.configs, results, plan.world_ids))
    report.write_atomic(written[1], json.dumps(_strict_json(summary), indent=1, allow_nan=False))
    report.write_atomic(written[2], iter_dumps(plan.base, _failures(plan, results)))
    if args.plots:
        from orbital_jax import plotting

        written += plotting.survey_plots(args.out)
    _remove_stale(args.out, written)
    checkpoint.finish()  # the outputs are whole: the finished chunks are no longer needed
    print(report.summary_table(summary))
    print(_params_line(plan))
    print(f"{plan.num_worlds} worlds × {len(plan.configs)} configs in {wall:.1f} s (compiling "
          f"{summary['run']['compile_s']:.1f} s of it); outputs in {args.out}/")
    if args.compare:
        new = report.read_csv(written[0])
        diffs = report.differences(new, report.read_csv(args.compare), time_tol=args.tolerance)
        print(f"compared with {args.compare} (times within max({args.tolerance:g} s, 1 %) count as equal):")
        print(report.compare_summary(diffs, len(new)))
        if diffs:
            return 1
    return 0


def main(argv=None) -> int:
    from orbital_jax import parallel  # imports jax, which starts only once use_all_cpu_cores has run

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
        if args.pin_core is not None:  # a --processes child: its parent reports an interrupt once
            import signal

            signal.signal(signal.SIGINT, signal.SIG_IGN)
            parallel.pin_to_core(args.pin_core)
            parallel.exit_with_parent()
        parallel.use_all_cpu_cores()
        _check_process_flags(args)
        parallel.start_distributed(args.coordinator, args.num_processes, args.process_id)
        if args.x64:
            import jax

            jax.config.update("jax_enable_x64", True)
        from orbital_jax import compile_cache
        from orbital_jax.worldfile import WorldFileError

        compile_cache.enable(args.no_compile_cache)

        try:
            plan = _configure(args)
            if args.compare and not os.path.isfile(args.compare):
                raise UsageError(f"--compare {args.compare}: no such file")
            if not args.tolerance >= 0:  # NaN too
                raise UsageError(f"--tolerance {args.tolerance}: must be at least 0")
            check_out_dir(args.out, "--out")
            cores = parallel.local_cores(args.processes) if args.processes > 1 else None
            if args.resume:  # a resume of another configuration: refused before any work
                _check_resume(plan, args, cores)
        except (WorldFileError, ValueError) as error:
            raise UsageError(str(error)) from None
    except (UsageError, ValueError) as error:
        print(f"orbital-survey: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("orbital-survey: interrupted; nothing written", file=sys.stderr)
        return 130
    try:
        if cores:  # every input checked here once: the children will not fail on it
            return parallel.run_local_processes("experiments.survey", argv, cores)
        if args.pin_core is None and args.process_id == 0:
            _warn_about_ends(plan, args)
        return _survey(args, plan)
    except KeyboardInterrupt:  # the outputs are written whole or not at all (report.write_atomic)
        print("orbital-survey: interrupted; the outputs in --out are those of the last finished run; rerun "
              "with --resume to continue from the chunks this one finished", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
