"""orbital-survey: the paper's Monte-Carlo survey (§VI) and larger ones, from the command line.

With no flags: 1000 worlds of the `paper` family, orbital vs reactive, results in out/survey/.
Bad input gets one error line and exit status 2, before anything is written; `--compare` exits 1 when
the run differs from the baseline table.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import signal
import sys
import time

import jax
import numpy as np

from experiments._cli import Parser, UsageError, check_out_dir, key_value, param_value
from orbital_jax import Params, planners
from orbital_jax.campaign import compile_cache, parallel
from orbital_jax.campaign import runner as campaign
from orbital_jax.campaign.checkpoint import FOLDER, Checkpoint
from orbital_jax.campaign.runner import (
    Options,
    end_warnings,
    fingerprint,
    load_parsed,
    make_plan,
    run_share,
)
from orbital_jax.core import tree
from orbital_jax.core.types import PARAM_NAMES
from orbital_jax.outputs import (
    comparison,
    runs_table,
    summaries,
    survey_folder,
    terminal,
)
from orbital_jax.sim import simulate
from orbital_jax.survey import modes as catalogue
from orbital_jax.survey.engine import default_min_slots
from orbital_jax.survey.modes import MODES
from orbital_jax.timeline import mark, since_start
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds.families import FAMILIES
from orbital_jax.worlds.worldfile import (
    WorldFileError,
    check_params,
    parse,
    read,
)

# Random-world flags: None when not given, so that a world file given with them is an error, not ignored.
RANDOM_WORLD_DEFAULTS = {"worlds": 1000, "family": "paper", "obstacles": 25}
# Family parameters (worlds.FAMILY_PARAMS) and the robot's radius, which a family point sets for its runs.
FAMILY_KEYS = ("obstacles", "r_min", "r_max", "max_overlap", "obstacle_speed", "size", "robot_radius")


def build_parser() -> argparse.ArgumentParser:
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
    p.add_argument("--planner", action="append", default=[], metavar="[NAME=]MODULE:ATTRIBUTE",
                   help="make NAME a mode run by a planner of your own (docs/planners.md): MODULE:ATTRIBUTE (an "
                        "importable module) or path/to/file.py:ATTRIBUTE, ATTRIBUTE a planner object or a callable "
                        "that builds one from the params; NAME defaults to ATTRIBUTE; add NAME to --modes. Planners "
                        "that installed packages publish (entry points orbital_jax.planners) are modes by their name")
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
    p.add_argument("--min-slots", type=int, default=0,
                   help="halve the slots down to this many as a chunk's queue runs dry (default 0: half the "
                        "slots when a process runs at least 20 000 jobs, else no halving: each width is a copy of "
                        "the loop to compile)")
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
    p.add_argument("--resume-or-start", action="store_true",
                   help="--resume when --out holds an interrupted run of this command, else start afresh (a "
                        "cluster job that may be requeued); plain --resume refuses when there is nothing to resume")
    p.add_argument("--no-oracle", dest="oracle", action="store_false",
                   help="skip the shortest collision-free path of each world (runs.csv's passable and "
                        "shortest_path, SPL and success on passable worlds)")
    p.add_argument("--lists", default="auto", metavar="auto|off|K",
                   help="candidate lists: each step reads only the obstacles that can matter until the next "
                        "rebuild, with the same results (docs/reference.md); auto (default): tiers and "
                        "capacities measured on the family, used where they hold at most half its obstacle "
                        "slots; off: every slot every period; K: one list of K, rebuilt every 32 periods")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", metavar="HOST:PORT", help="multi-process run: address of process 0")
    p.add_argument("--num-processes", type=int, default=1, help="multi-process run: number of processes")
    p.add_argument("--process-id", type=int, default=0, help="multi-process run: this process's rank")
    p.add_argument("--processes", type=int, default=0,
                   help="run as this many local processes, each pinned to a CPU core (default 0: one per "
                        "core when the survey is large enough to gain from it, else 1; see README)")
    p.add_argument("--pin-core", type=int, help=argparse.SUPPRESS)  # set by --processes for each child
    p.add_argument("--local-share", action="store_true", help=argparse.SUPPRESS)  # a --processes child
    return p


def _assignments(texts, flag: str) -> dict[str, str]:
    """KEY=VALUE texts as a dict; a key given twice is an error (the last one would silently win)."""
    out = {}
    for text in texts:
        key, value = key_value(text, flag)
        if key in out:
            raise UsageError(f"{flag} {key} is given twice")
        out[key] = value
    return out


def _configure(args):
    """Validate every flag and input; returns the campaign.Plan the run needs. Nothing is written here."""

    given = [f"--{k}" for k in RANDOM_WORLD_DEFAULTS if getattr(args, k) is not None]
    given += [flag for flag in ("--family-param", "--family-sweep") if getattr(args, flag[2:].replace("-", "_"))]
    if args.worlds_file and given:
        raise UsageError(f"--worlds-file gives the worlds: leave out {' and '.join(given)}")
    if args.obstacles is not None and any(key_value(t, "--family-param")[0] == "obstacles" for t in args.family_param):
        raise UsageError("--obstacles and --family-param obstacles: give one")
    for key, default in RANDOM_WORLD_DEFAULTS.items():
        setattr(args, key, default if getattr(args, key) is None else getattr(args, key))
    if args.worlds < 1:
        raise UsageError(f"--worlds must be at least 1, got {args.worlds}")
    if args.obstacles < 1:
        raise UsageError(f"--obstacles must be at least 1, got {args.obstacles}")
    if args.chunk < 1:
        raise UsageError(f"--chunk must be at least 1, got {args.chunk}")
    if args.slots < 1 or args.min_slots < 0:
        raise UsageError(f"--slots must be at least 1 and --min-slots at least 0, got {args.slots} and "
                         f"{args.min_slots}")
    if args.lists not in ("auto", "off") and not (args.lists.isdigit() and int(args.lists) >= 1):
        raise UsageError(f"--lists {args.lists}: expected auto, off or a capacity of at least 1")

    available = len(jax.local_devices())
    if not 0 <= args.devices <= available:
        raise UsageError(f"--devices {args.devices}: {available} device(s) available")
    args.devices = args.devices or available
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed must be in [0, 2**32), got {args.seed}")
    if args.family not in worlds.FAMILIES:
        raise UsageError(f"--family {args.family!r}: choose one of {', '.join(worlds.FAMILIES)}")

    for text in args.planner:  # before the modes are read: they may name these planners
        catalogue.add_planner(*catalogue.parse_planner(text))
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    for mode in modes:
        catalogue.installed_planner(mode)  # a planner an installed package publishes under that name
    args.pairs = [_pair(text, modes) for text in args.pair]
    if len(set(args.pairs)) < len(args.pairs):
        raise UsageError("--pair: a pair is given twice")
    base = Params()
    raw_worlds = parsed = None
    if args.worlds_file:
        if args.local_share:  # a --processes child: the worlds its parent checked and built
            parsed = load_parsed(args.out)
            file_params = parsed.overrides
        else:
            file_params, raw_worlds = parse(read(args.worlds_file), source=args.worlds_file)
        base = check_params(base.replace(**file_params), where=args.worlds_file)
    overrides = _assignments(args.param, "--param")
    for key in overrides:
        setters = [m for m in modes if key in MODES.get(m, {})]
        if setters:
            raise UsageError(f"--param {key}: the mode {setters[0]!r} sets it; choose the modes instead")
    base = check_params(base.replace(**{k: param_value(k, v, "--param") for k, v in overrides.items()}),
                        where="--param")
    sweep = {key: [param_value(key, v, "--sweep") for v in values.split(",")]
             for key, values in _assignments(args.sweep, "--sweep").items()}
    points = _family_points(args, set(overrides) | set(sweep))
    if "robot_radius" in args.family_fixed:  # the run's robot: every output that records the run sees it
        base = check_params(base.replace(robot_radius=args.family_fixed["robot_radius"]), where="--family-param")
    if args.worlds_file:
        plan = make_plan(base, modes, sweep, [({}, None, None)], args.seed, worlds_file=args.worlds_file,
                         raw_worlds=raw_worlds, file_params=file_params, parsed=parsed)
    else:
        plan = make_plan(base, modes, sweep, [(p, robot, _make_family(args, p)) for p, robot in points], args.seed,
                         num_worlds=args.worlds)
    for config in plan.configs:  # a planner of the user's: one line if it fails, before any work
        if config.planner in catalogue.PLUGINS:
            _check_planner(config, plan.world_chunk(np.arange(1), 0))
    if plan.moving and args.oracle and not args.local_share:  # the oracle's paths avoid standing obstacles
        print("orbital-survey: note: obstacles move: the shortest-path oracle (passable, shortest_path, SPL) "
              "assumes standing obstacles and is skipped", file=sys.stderr)
        args.oracle = False
    return plan


def _check_planner(config, batch) -> None:
    """One period of a user's planner traced (nothing runs) on the first world: a planner that fails there
    is one error line naming it, not a traceback from inside the compiled survey."""
    world = tree.take_numpy(batch, 0)
    try:
        simulate.check_planner(planners.resolve(config.planner, config.params), world, config.params)
    except Exception as error:  # the user's code: whatever it raises is reported, in one line
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise UsageError(f"--planner {config.mode}: one period fails ({type(error).__name__}: {first})") from None


def _options(args):
    """The campaign.Options of the flags."""

    return Options(chunk=args.chunk, slots=args.slots, min_slots=args.min_slots, devices=args.devices,
                   dtype=np.float64 if args.x64 else np.float32, oracle=args.oracle,
                   progress=not args.no_progress, lists=args.lists if args.lists in ("auto", "off") else int(args.lists))


def _worlds_block(args, plan) -> dict:
    """summary.json's description of the worlds: the family and its parameters, or the world file."""
    random_worlds = not args.worlds_file
    return {"family": args.family if random_worlds else None, "worlds_file": args.worlds_file,
            "worlds": plan.num_worlds, "obstacles": int(args.family_fixed.get("obstacles", args.obstacles))
            if random_worlds and "obstacles" not in args.family_grid else None,
            "family_params": args.family_fixed if random_worlds else None,
            "family_sweep": args.family_grid if random_worlds else None}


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


def _check_process_flags(args) -> None:
    """Flags that cannot go with --processes (checked before anything else)."""
    if args.processes < 0:
        raise UsageError(f"--processes must be at least 0 (0: the fastest layout), got {args.processes}")
    if args.processes > 1 and args.coordinator is not None:
        raise UsageError("--processes starts its own processes: give it or --coordinator, not both")
    if args.processes > 1 and args.devices > 1:
        raise UsageError("--processes runs one device per process: leave --devices out")


def _survey(args, plan, local=None) -> int:
    """Run the checked survey (as the `local` processes of campaign.run_plan, when --processes starts
    them), write its outputs and print its table; the exit status."""
    options = _options(args)
    started = time.perf_counter()
    try:
        results, load, checkpoint = campaign.run_plan(plan, options, args.out, args.resume, local)
    except campaign.ProcessesFailed as failed:  # the process has said why
        return failed.status
    wall = time.perf_counter() - started
    mark("results in")
    if jax.process_index() != 0:
        return 0  # process 0 writes the merged outputs
    # local process 0 ran fig. 11's world beside its share, in its compiled program
    gain = checkpoint.recorded("fig11")["gain"] if local else campaign.fig11_gain(plan, options)
    mark("fig. 11 gain")
    summary = summaries.survey_summary(plan, options, results, args.pairs, _worlds_block(args, plan), gain, wall,
                                    load)
    parts = campaign.SharedOutputs(checkpoint.folder, local[0]) if local else None  # the local processes' texts
    written = survey_folder.write_survey(args.out, plan, results, summary, args.chunk, parts)
    if args.plots:
        from orbital_jax.viz.survey_plots import (
            survey_plots,  # deferred: matplotlib, only when asked
        )

        written += survey_plots(args.out)
    mark("outputs written")
    checkpoint.finish()  # the outputs are whole: the finished chunks are no longer needed
    print(terminal.summary_table(summary))
    print(terminal.params_line(plan))
    print(f"{plan.num_worlds} worlds × {len(plan.configs)} configs in {since_start():.1f} s, the whole command "
          f"(compiling {summary['run']['compile_s']:.1f} s of it); outputs in {args.out}/")
    if args.compare:
        new = runs_table.read_csv(written[0])
        found = comparison.differences(new, runs_table.read_csv(args.compare), time_tol=args.tolerance)
        print(f"compared with {args.compare} (times within max({args.tolerance:g} s, 1 %) count as equal):")
        print(comparison.compare_summary(found))
        if found:
            return 1
    return 0


def main(argv=None) -> int:
    """orbital-survey. `--x64` switches JAX to float64 for this command only: a caller in the same process
    (a notebook, a test) gets its own setting back."""
    x64 = jax.config.jax_enable_x64
    try:
        return _main(argv)
    finally:
        jax.config.update("jax_enable_x64", x64)


def _main(argv) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
        mark("imports (Python, NumPy, JAX)", fresh=not args.local_share)
        if args.pin_core is not None:  # a --processes child: its parent reports an interrupt once
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            parallel.pin_to_core(args.pin_core)
            parallel.exit_with_parent()
        parallel.use_all_cpu_cores()
        _check_process_flags(args)
        args.resume = args.resume or args.resume_or_start
        chosen_devices = args.devices  # 0: not chosen (_configure sets it to every device)
        parallel.start_distributed(args.coordinator, args.num_processes, args.process_id)
        if args.x64:
            jax.config.update("jax_enable_x64", True)

        compile_cache.enable(args.no_compile_cache)

        try:
            plan = _configure(args)
            if args.compare and not os.path.isfile(args.compare):
                raise UsageError(f"--compare {args.compare}: no such file")
            if not args.tolerance >= 0:  # NaN too
                raise UsageError(f"--tolerance {args.tolerance}: must be at least 0")
            check_out_dir(args.out, "--out")
            if args.processes == 0:  # one process with every device, or one per core: the faster
                given = args.coordinator or args.pin_core is not None or chosen_devices
                args.processes = 1 if given else parallel.default_processes(
                    plan.num_worlds * len(plan.configs), plan.num_worlds * len(plan.groups) * args.oracle)
            cores = parallel.local_cores(args.processes) if args.processes > 1 else None
            if not args.min_slots:  # each process's share of the jobs decides
                share = -(-plan.num_worlds // max(args.processes, args.num_processes))
                args.min_slots = default_min_slots(share * len(plan.configs), args.slots)
            mark("input checked")
            if args.resume and not args.local_share:  # another configuration: refused before any work
                found = Checkpoint(args.out, fingerprint(plan, _options(args), cores and len(cores))).check()
                if not found and not args.resume_or_start:  # a mistyped --out would silently start afresh
                    raise UsageError(f"--resume: no interrupted run in {args.out} (no {FOLDER}/ there); run "
                                     "without --resume to start one, or with --resume-or-start")
        except (WorldFileError, ValueError) as error:
            raise UsageError(str(error)) from None
    except (UsageError, ValueError) as error:
        print(f"orbital-survey: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("orbital-survey: interrupted; nothing written", file=sys.stderr)
        return 130
    try:
        if args.local_share:  # a --processes child: its share of the worlds, kept on disk for the parent
            run_share(plan, _options(args), args.out, args.process_id, args.num_processes)
            # Its results are written and closed (its chunks fsync'd). The interpreter's teardown (XLA's
            # and Numba's runtimes, 0.3-0.4 s) would only delay the parent, which waits for it to end.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        if args.pin_core is None and args.process_id == 0:
            for line in end_warnings(plan, oracle=args.oracle):
                print(f"orbital-survey: warning: {line}", file=sys.stderr)
        # every input is checked here once: the local processes will not fail on it
        local = (len(cores), lambda: parallel.run_local_processes("experiments.survey", argv, cores)) if cores else None
        return _survey(args, plan, local)
    except OSError as error:  # disk full, a lost permission: the outputs are whole or not written
        print(f"orbital-survey: error: {error}; rerun with --resume to continue from the chunks kept on disk",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the outputs are written whole or not at all (runs_table.write_atomic)
        print("orbital-survey: interrupted; the outputs in --out are those of the last finished run; rerun "
              "with --resume to continue from the chunks this one finished", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
