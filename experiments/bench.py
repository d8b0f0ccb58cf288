"""orbital-bench: time the plain reference, the NumPy baseline and the compiled JAX survey.

The plain reference, the vectorised NumPy baseline and the JAX survey run on the same generated
worlds (paper family, 25 obstacles, default Params) in one process; on a multi-core CPU the survey is
also timed as 1 and as N processes pinned one per core (what `orbital-survey --processes` runs).
`--scaling` times the streamed survey up to 10^6 worlds, each size in a fresh process so that its
peak memory is its own. `--mode-table` times the JAX survey (all devices, one process) for each mode
alone on the same worlds: what a mode's mechanisms cost per live world-step. `--obstacle-table` times
the paper survey at several obstacle counts at the paper's density, with and without candidate lists.

    orbital-bench --out docs/bench.json
    orbital-bench --worlds 256 --obstacle-table 25,100,400,1000
    orbital-bench --scaling 1000,10000,100000,1000000 --scaling-modes orbital
    orbital-bench --mode-table orbital,orbital-plus,reactive,reactive-plus

Rates are live world-steps per second: periods of worlds not yet finished, whatever the engine
computed besides. Each engine is timed `--repeat` times and the best run is reported (all are in the
JSON): on a shared machine the slower runs also measure the neighbours. Compile time is the first
call's time less the first timed call's.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from experiments._cli import Parser, UsageError, key_value, param_value
from orbital_jax.campaign.parallel import pin_to_core, use_all_cpu_cores
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.planners.orbital import Orbital
from orbital_jax.sim.simulate import planner_for
from orbital_jax.studies import speed as bench
from orbital_jax.survey import engine as survey


def _mode_params(texts: list[str]) -> dict:
    """The --mode-param assignments, checked as orbital-survey checks --param."""

    pairs = (key_value(text, "--mode-param") for text in texts)
    return {key: param_value(key, value, "--mode-param") for key, value in pairs}


def _counts(flag: str, text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{flag} {text}: expected comma-separated integers") from None
    if any(n < 1 for n in counts):
        raise UsageError(f"{flag} {text}: counts must be at least 1")
    return counts


def build_parser() -> argparse.ArgumentParser:
    """The flags. --help shows the docstring's first line, the flags, then the rest of the docstring
    as written (not reflowed)."""
    description, _, epilog = __doc__.partition("\n\n")
    p = Parser(prog="orbital-bench", description=description, epilog=epilog,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--worlds", type=int, default=1000, help="worlds for NumPy and JAX (default 1000)")
    p.add_argument("--reference-worlds", type=int, default=10,
                   help="worlds for the plain reference, at most --worlds (default 10)")
    p.add_argument("--modes", default="orbital,reactive",
                   help="comma-separated configurations to time (default orbital,reactive)")
    p.add_argument("--obstacles", type=int, default=25,
                   help="obstacles per world for the engines and the slot sweep (default 25; scaling keeps 25)")
    p.add_argument("--slots", type=int, default=256,
                   help="jobs (world × config) run side by side on each device (default 256)")
    p.add_argument("--min-slots", type=int, default=128,
                   help="halve the slots down to this many as a chunk's queue runs dry (default 128)")
    p.add_argument("--chunk", type=int, default=1024, help="worlds per compiled chunk (default 1024)")
    p.add_argument("--repeat", type=int, default=3,
                   help="timed runs per engine; the best is reported (default 3)")
    p.add_argument("--scaling", default="",
                   help="comma-separated world counts for the scaling table (default none)")
    p.add_argument("--slot-sweep", default="",
                   help="comma-separated slot counts: time per slot-step of the 1-device survey at each "
                        "(default none)")
    p.add_argument("--mode-table", default="",
                   help="comma-separated modes: the JAX survey timed for each alone (default none)")
    p.add_argument("--mode-param", action="append", default=[], metavar="KEY=VALUE",
                   help="set a Params field for the --mode-table runs, e.g. obstacle_noise=0.1 for the noisy "
                        "program's cost (default none; docs/benchmarks.md)")
    p.add_argument("--scaling-modes", default="orbital,reactive",
                   help="comma-separated configurations of the scaling table (default orbital,reactive)")
    p.add_argument("--processes", type=int, default=0,
                   help="also time the survey as this many processes pinned one per core (default 0: one per "
                        "core when there are several; 1: not)")
    p.add_argument("--command-rate", default="", metavar="N1,N2",
                   help="also time the whole survey command at N1 and N2 worlds (a fresh process each), in "
                        "its default layout, in one process and in one per core, with and without the "
                        "shortest path oracle, and print its marginal rate beside the best loop's and beside "
                        "that loop timed again just before each row, and its CPU rate (live steps per CPU "
                        "second of its processes) beside the best loop's (default none)")
    p.add_argument("--obstacle-table", default="", metavar="N1,N2,...",
                   help="also time the paper survey at each obstacle count at the paper's density (side 16 √(N/25) "
                        "m, the first 200 s of each run), without and with candidate lists, each in a fresh "
                        "process, on --worlds worlds (default none; docs/benchmarks.md)")
    p.add_argument("--scaling-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--obstacle-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--obstacle-lists", default="auto", help=argparse.SUPPRESS)
    p.add_argument("--process-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--pin-core", type=int, help=argparse.SUPPRESS)
    p.add_argument("--out", metavar="FILE", help="write the measurements as JSON here (default none: no file)")
    return p


def main(argv=None) -> int:
    p = build_parser()
    try:
        args = p.parse_args(argv)
        if min(args.worlds, args.reference_worlds, args.slots, args.min_slots, args.chunk, args.repeat,
               args.obstacles) < 1:
            raise UsageError("--worlds, --reference-worlds, --slots, --min-slots, --chunk, --repeat and "
                             "--obstacles must be at least 1")
        sizes, sweep = _counts("--scaling", args.scaling), _counts("--slot-sweep", args.slot_sweep)
        obstacle_counts = _counts("--obstacle-table", args.obstacle_table)
        command_sizes = sorted(set(_counts("--command-rate", args.command_rate)))
        if args.command_rate and len(command_sizes) != 2:
            raise UsageError(f"--command-rate {args.command_rate}: expected two different world counts")
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
        if not 0 <= args.processes <= cores:
            raise UsageError(f"--processes {args.processes}: must be in [0, {cores}] (the cores available)")
        if args.pin_core is not None:  # a process of bench_processes
            pin_to_core(args.pin_core)
    except (UsageError, ValueError) as error:
        print(f"orbital-bench: error: {error}", file=sys.stderr)
        return 2
    use_all_cpu_cores()
    if args.process_child is not None:
        bench.process_child(args)
        return 0
    if args.obstacle_child:
        print(json.dumps(bench.obstacle_child(args.obstacle_child, args.obstacle_lists, args.worlds, args.slots,
                                              args.min_slots, args.chunk)))
        return 0
    if args.scaling_child:
        print(json.dumps(bench.scaling_child(args.scaling_child, args.scaling_modes.split(","), args.slots,
                                             args.min_slots, args.chunk)))
        return 0

    try:
        jax, base, num_steps, configs, worlds = bench.setup(args.modes.split(","))
        table_modes = [m for m in args.mode_table.split(",") if m]

        table_base = base.replace(**_mode_params(args.mode_param))
        survey.make_configs(table_base, table_modes) if table_modes else None
        others = [c.mode for c in configs if planner_for(c.params, c.planner) != Orbital()]
        if others:
            raise UsageError(f"--modes {others[0]}: the NumPy baseline runs the paper's modes only; time "
                             f"it with --mode-table")
    except (UsageError, ValueError) as error:
        print(f"orbital-bench: error: {error}", file=sys.stderr)
        return 2
    batch = jax.tree.map(np.asarray, worlds.generate(0, np.arange(args.worlds), "paper", args.obstacles, base))
    make = lambda idx: jax.tree.map(lambda a: a[idx], batch)  # noqa: E731
    devices = len(jax.local_devices())
    rows = [bench.bench_reference(batch, configs, min(args.reference_worlds, args.worlds), args.repeat)]
    rows[-1]["peak_rss_mb"] = bench.peak_rss_mb()
    rows.append(bench.bench_numpy(batch, configs, num_steps, args.repeat))
    rows[-1]["peak_rss_mb"] = bench.peak_rss_mb()
    for d in sorted({1, devices}):
        rows.append(bench.bench_jax(make, args.worlds, configs, num_steps, d, args.slots, args.min_slots,
                                    args.chunk, args.repeat))
        rows[-1]["peak_rss_mb"] = bench.peak_rss_mb()
    processes = args.processes or cores
    one_core = None
    if processes > 1 and jax.default_backend() == "cpu":  # one process on one core, then one per core
        one_core, many = (bench.bench_processes(args, count) for count in (1, processes))
        rows += [one_core, many]
    best_row = max(rows[2:], key=lambda r: r["rate"])
    best = best_row["rate"]
    report = {
        "device_kind": jax.devices()[0].device_kind, "backend": jax.default_backend(),
        "jax_version": jax.__version__, "cpu_count": os.cpu_count(), "modes": args.modes,
        "obstacles": args.obstacles,
        "num_steps": num_steps, "rows": rows,
        "ratio_jax_numpy": best / rows[1]["rate"], "ratio_jax_reference": best / rows[0]["rate"],
        # NumPy runs on one core: the same comparison core for core
        "ratio_jax_numpy_one_core": one_core["rate"] / rows[1]["rate"] if one_core else None,
    }
    print(bench.table(rows, ["engine", "worlds", "compile_s", "wall_s", "rate", "cpu_rate", "live_fraction",
                             "peak_rss_mb"]))
    if one_core:
        print(f"JAX / NumPy on one core each: {report['ratio_jax_numpy_one_core']:.1f}x")
    print(f"JAX / NumPy: {report['ratio_jax_numpy']:.1f}x   JAX / reference: {report['ratio_jax_reference']:.0f}x"
          f"   ({report['device_kind']}, {devices} device(s), {args.slots} slots per device, "
          f"halved down to {args.min_slots})")
    if table_modes:
        report["mode_table"] = bench.mode_table(make, args.worlds, table_modes, num_steps, devices, args.slots,
                                                args.min_slots, args.chunk, args.repeat, table_base)
        report["mode_params"] = args.mode_param
        print(bench.table(report["mode_table"], ["mode", "worlds", "compile_s", "wall_s", "rate", "live_fraction"]))
    if sweep:
        report["slot_sweep"] = bench.slot_sweep(make, args.worlds, configs, num_steps, sweep, args.chunk,
                                                args.repeat)
    if obstacle_counts:
        report["obstacle_table"] = bench.obstacle_table(obstacle_counts, args.worlds, args.slots, args.min_slots,
                                                        args.chunk)
    if sizes:
        report["scaling"] = bench.scaling_table(sizes, args.scaling_modes, args.slots, args.min_slots, args.chunk)
    if command_sizes:
        if "processes" in best_row:  # the best loop layout, timed again beside each command row
            loop = lambda: bench.bench_processes(args, best_row["processes"])["rate"]  # noqa: E731
        else:
            loop = lambda: bench.bench_jax(make, args.worlds, configs, num_steps, best_row["devices"],  # noqa: E731
                                           args.slots, args.min_slots, args.chunk, args.repeat)["rate"]
        print(f"the whole command, marginal rate between {command_sizes[0]} and {command_sizes[1]} worlds, "
              f"beside the best loop ({best_row['engine']}, {best:.3g} live world-steps/s) and that loop timed "
              f"again just before each row (loop_beside); the CPU seconds beside the best loop's "
              f"({best_row['cpu_rate']:.3g} live world-steps per CPU second):")
        report["command"] = bench.command_table(command_sizes, cores, args.repeat, best_row, loop)
    if args.out:
        write_atomic(args.out, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
