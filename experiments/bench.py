"""orbital-bench: time the plain reference, the NumPy baseline and the compiled JAX survey.

The plain reference, the vectorised NumPy baseline and the JAX survey run on the same generated
worlds (paper family, 25 obstacles, default Params) in one process; on a multi-core CPU the survey is
also timed as 1 and as N processes pinned one per core (what `orbital-survey --processes` runs).
`--scaling` times the streamed survey up to 10^6 worlds, each size in a fresh process so that its
peak memory is its own. `--mode-table` times the JAX survey (all devices, one process) for each mode
alone on the same worlds: what a mode's mechanisms cost per live world-step.

    orbital-bench --out docs/bench.json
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
import resource
import subprocess
import sys
import time

import numpy as np

from experiments._cli import Parser, UsageError


def _peak_rss_mb() -> float:
    """Peak resident memory of this process. Linux's VmHWM belongs to the address space, so a child
    started by `exec` gets its own; ru_maxrss (the fallback) would carry the parent's peak over."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _setup(modes):
    import jax

    from orbital_jax import Params, num_steps_for, survey, worlds

    base = Params()
    return jax, base, num_steps_for(base), survey.make_configs(base, modes), worlds


def _mode_params(texts: list[str]) -> dict:
    """The --mode-param assignments, checked as orbital-survey checks --param."""
    from experiments.survey import _key_value, _param_value

    pairs = (_key_value(text, "--mode-param") for text in texts)
    return {key: _param_value(key, value, "--mode-param") for key, value in pairs}


def _timed(run, repeat):
    """(result of the last call, best and all wall times of `repeat` calls of `run`). The best time is
    the one reported: on a shared machine the others measure the neighbours as well."""
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        result = run()
        walls.append(time.perf_counter() - started)
    return result, min(walls), walls


def bench_reference(batch, configs, count, repeat=1):
    from orbital_jax import reference
    from orbital_jax.campaign import world_of

    def run():
        live = 0
        for config in configs:
            for i in range(count):
                live += reference.rollout(world_of(batch, i), config.params).steps
        return live

    live, wall, walls = _timed(run, repeat)
    return {"engine": "reference", "worlds": count, "wall_s": wall, "wall_runs": walls, "live_steps": live,
            "rate": live / wall}


def bench_numpy(batch, configs, num_steps, repeat=1):
    from orbital_jax import numpy_baseline

    def run():
        live, computed = 0, 0
        for config in configs:
            _, stats = numpy_baseline.rollout(batch, config.params, num_steps, return_stats=True)
            live += stats["live_world_steps"]
            computed += stats["steps"] * batch.start.shape[0]
        return live, computed

    (live, computed), wall, walls = _timed(run, repeat)
    return {"engine": "numpy", "worlds": int(batch.start.shape[0]), "wall_s": wall, "wall_runs": walls,
            "live_steps": live, "live_fraction": live / computed, "rate": live / wall}


def bench_jax(make, num_worlds, configs, num_steps, devices, slots, min_slots, chunk, repeat=1):
    from orbital_jax import survey

    kw = dict(chunk=chunk, progress=False, slots=slots, min_slots=min_slots, devices=devices)
    started = time.perf_counter()
    survey.run(make, num_worlds, configs, num_steps, **kw)
    first = time.perf_counter() - started

    def run():
        stats = {}
        survey.run(make, num_worlds, configs, num_steps, stats=stats, **kw)
        return stats

    stats, wall, walls = _timed(run, repeat)
    return {"engine": f"jax x{devices} device(s)", "worlds": num_worlds, "devices": devices, "slots": slots,
            "min_slots": min_slots,
            "compile_s": first - walls[0], "wall_s": wall, "wall_runs": walls, "live_steps": stats["live_steps"],
            "live_fraction": stats["live_steps"] / stats["slot_steps"], "rate": stats["live_steps"] / wall}


def process_child(args) -> None:
    """One of `bench_processes`' processes (pinned to its core by `main`): compile on its share, say
    "ready", wait for the parent's go, then time its runs and print them as JSON."""
    jax, base, num_steps, configs, worlds = _setup(args.modes.split(","))
    from orbital_jax import survey
    from orbital_jax.parallel import world_share

    mine = world_share(args.worlds, args.processes, args.process_child)
    batch = jax.tree.map(np.asarray, worlds.generate(0, mine, "paper", args.obstacles, base))
    row = {}
    if len(mine):
        row = bench_jax(survey.slicer(batch), len(mine), configs, num_steps, 1, args.slots, args.min_slots,
                        args.chunk, 1)  # the compile
    print("ready", flush=True)
    if not sys.stdin.readline():  # the parent is gone
        return
    if len(mine):
        row = bench_jax(survey.slicer(batch), len(mine), configs, num_steps, 1, args.slots, args.min_slots,
                        args.chunk, args.repeat) | {"compile_s": row["compile_s"]}
    print(json.dumps(row | {"peak_rss_mb": _peak_rss_mb()}), flush=True)


def bench_processes(args, count: int) -> dict:
    """The JAX survey as `--processes` processes pinned one per core, each on its share of the worlds
    (what `orbital-survey --processes` runs). All compile first; then they time their runs at the same
    time, and each repeat's wall time is that of the slowest process."""
    cores = sorted(os.sched_getaffinity(0))[:count]
    flags = ["--worlds", str(args.worlds), "--modes", args.modes, "--obstacles", str(args.obstacles),
             "--slots", str(args.slots), "--min-slots", str(args.min_slots), "--chunk", str(args.chunk),
             "--repeat", str(args.repeat), "--processes", str(len(cores))]
    children = [subprocess.Popen([sys.executable, "-m", "experiments.bench", *flags, "--process-child", str(rank),
                                  "--pin-core", str(core)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                for rank, core in enumerate(cores)]
    try:
        for c in children:
            if c.stdout.readline().strip() != "ready":
                raise RuntimeError("a benchmark process failed before it was ready")
        for c in children:
            c.stdin.write("go\n")
            c.stdin.flush()
        rows = [json.loads(c.stdout.readline()) for c in children]
    finally:
        for c in children:
            if c.poll() is None:
                c.kill()
            c.wait()
    rows = [r for r in rows if "wall_runs" in r]
    walls = [max(r["wall_runs"][i] for r in rows) for i in range(args.repeat)]
    live, slot_steps = sum(r["live_steps"] for r in rows), sum(r["live_steps"] / r["live_fraction"] for r in rows)
    return {"engine": f"jax x{len(cores)} pinned process(es)", "worlds": args.worlds, "processes": len(cores),
            "slots": args.slots, "min_slots": args.min_slots, "compile_s": max(r["compile_s"] for r in rows),
            "wall_s": min(walls), "wall_runs": walls, "live_steps": live, "live_fraction": live / slot_steps,
            "rate": live / min(walls), "peak_rss_mb": max(r["peak_rss_mb"] for r in rows)}


def scaling_child(num_worlds: int, modes, slots, min_slots, chunk) -> dict:
    """One size of the scaling table (run in its own process)."""
    jax, base, num_steps, configs, worlds = _setup(modes)
    from orbital_jax import survey

    devices = len(jax.local_devices())
    stats = {}
    started = time.perf_counter()
    results = survey.run(lambda idx: worlds.generate(0, idx, "paper", 25, base), num_worlds, configs,
                         num_steps, chunk=chunk, progress=False, slots=slots, min_slots=min_slots, devices=devices,
                         stats=stats)
    wall = time.perf_counter() - started
    return {"worlds": num_worlds, "configs": len(configs), "devices": devices, "wall_s": wall,
            "live_steps": stats["live_steps"], "live_fraction": stats["live_steps"] / stats["slot_steps"],
            "rate": stats["live_steps"] / wall, "peak_rss_mb": _peak_rss_mb(),
            "reach_rate": float(results["reached"].mean())}


def bench_command(sizes: list[int], flags: list[str], repeat: int = 1) -> dict:
    """The whole `orbital-survey` command (both default modes, paper worlds), at each of `sizes` worlds
    in a fresh process, timed from start to exit; and its marginal rate between the smallest and largest
    size: (live world-steps at the largest − at the smallest) / (wall at the largest − at the smallest),
    what each further world costs, start-up and compilation cancelling out. The programs are loaded from
    a private persistent cache, warmed by a first untimed run, as a user's second run loads them."""
    import csv
    import shutil
    import tempfile

    cache = tempfile.mkdtemp(prefix="orbital-bench-cache-")
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["ORBITAL_JAX_COMPILE_CACHE"] = cache

    def once(worlds: int) -> tuple[float, int]:
        out = tempfile.mkdtemp(prefix="orbital-bench-survey-")
        try:
            started = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "experiments.survey", "--worlds", str(worlds), "--out", out,
                                   "--no-progress", *flags], env=env, capture_output=True, text=True)
            wall = time.perf_counter() - started
            if done.returncode:
                raise RuntimeError(f"orbital-survey {' '.join(flags)} failed: {done.stderr.strip()[-300:]}")
            with open(os.path.join(out, "runs.csv"), newline="") as handle:
                return wall, sum(int(row["steps"]) for row in csv.DictReader(handle))
        finally:
            shutil.rmtree(out, ignore_errors=True)

    try:
        once(sizes[0])  # compiles into the cache
        rows = []
        for n in sizes:
            runs = [once(n) for _ in range(repeat)]
            rows.append({"worlds": n, "wall_s": min(w for w, _ in runs), "wall_runs": [w for w, _ in runs],
                         "live_steps": runs[0][1]})
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    small, large = rows[0], rows[-1]
    rate = (large["live_steps"] - small["live_steps"]) / max(large["wall_s"] - small["wall_s"], 1e-9)
    return {"engine": " ".join(["orbital-survey", *flags]), "flags": flags, "sizes": rows,
            "marginal_rate": rate}


def _table(rows, keys) -> str:
    cells = [[f"{r.get(k, ''):.4g}" if isinstance(r.get(k), float) else str(r.get(k, "")) for k in keys]
             for r in rows]
    widths = [max(14, len(k), *(len(row[i]) for row in cells)) for i, k in enumerate(keys)]
    return "\n".join("  ".join(f"{c:>{w}}" for c, w in zip(line, widths)) for line in [list(keys), *cells])


def _counts(flag: str, text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{flag} {text}: expected comma-separated integers") from None
    if any(n < 1 for n in counts):
        raise UsageError(f"{flag} {text}: counts must be at least 1")
    return counts


def mode_table(make, num_worlds, modes, num_steps, devices, slots, min_slots, chunk, repeat,
               base=None) -> list[dict]:
    """The JAX survey timed for each mode alone (`bench_jax` rows, with the mode), on the params `base`
    (default the defaults; `--mode-param`)."""
    from orbital_jax import Params, survey

    rows = []
    for mode in modes:
        row = bench_jax(make, num_worlds, survey.make_configs(base or Params(), [mode]), num_steps, devices, slots,
                        min_slots, chunk, repeat)
        rows.append({"mode": mode, **row})
    return rows


def slot_sweep(make, num_worlds, configs, num_steps, slot_counts, chunk, repeat) -> list[dict]:
    """Time per computed slot-step of the 1-device survey at each slot count, kept fixed (no halving). On
    a CPU the time of a step is a fixed kernel-launch cost plus a cost per slot; the sweep shows both
    (docs/benchmarks.md)."""
    rows = []
    for slots in slot_counts:
        row = bench_jax(make, num_worlds, configs, num_steps, 1, slots, None, chunk, repeat)
        row.pop("compile_s")  # the sweep is about the cost of a step; compile times are the main rows'
        slot_steps = row["live_steps"] / row["live_fraction"]
        row.update(us_per_slot_step=1e6 * row["wall_s"] / slot_steps,
                   us_per_step=1e6 * row["wall_s"] / (slot_steps / slots),
                   us_per_live_step=1e6 * row["wall_s"] / row["live_steps"])
        rows.append(row)
        print(_table(rows[-1:], ["slots", "wall_s", "us_per_step", "us_per_slot_step", "us_per_live_step",
                                 "live_fraction"]))
    return rows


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
                        "shortest path oracle, and print its marginal rate beside the best loop's (default "
                        "none)")
    p.add_argument("--scaling-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--process-child", type=int, help=argparse.SUPPRESS)
    p.add_argument("--pin-core", type=int, help=argparse.SUPPRESS)
    p.add_argument("--out", metavar="FILE", help="write the measurements as JSON here (default none: no file)")
    return p


def main(argv=None) -> int:
    from orbital_jax.parallel import pin_to_core, use_all_cpu_cores

    p = build_parser()
    try:
        args = p.parse_args(argv)
        if min(args.worlds, args.reference_worlds, args.slots, args.min_slots, args.chunk, args.repeat,
               args.obstacles) < 1:
            raise UsageError("--worlds, --reference-worlds, --slots, --min-slots, --chunk, --repeat and "
                             "--obstacles must be at least 1")
        sizes, sweep = _counts("--scaling", args.scaling), _counts("--slot-sweep", args.slot_sweep)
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
        process_child(args)
        return 0
    if args.scaling_child:
        print(json.dumps(scaling_child(args.scaling_child, args.scaling_modes.split(","), args.slots,
                                       args.min_slots, args.chunk)))
        return 0

    try:
        jax, base, num_steps, configs, worlds = _setup(args.modes.split(","))
        table_modes = [m for m in args.mode_table.split(",") if m]
        from orbital_jax import survey
        from orbital_jax.planners.orbital import Orbital
        from orbital_jax.simulate import planner_for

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
    rows = [bench_reference(batch, configs, min(args.reference_worlds, args.worlds), args.repeat)]
    rows[-1]["peak_rss_mb"] = _peak_rss_mb()
    rows.append(bench_numpy(batch, configs, num_steps, args.repeat))
    rows[-1]["peak_rss_mb"] = _peak_rss_mb()
    for d in sorted({1, devices}):
        rows.append(bench_jax(make, args.worlds, configs, num_steps, d, args.slots, args.min_slots, args.chunk,
                              args.repeat))
        rows[-1]["peak_rss_mb"] = _peak_rss_mb()
    processes = args.processes or cores
    one_core = None
    if processes > 1 and jax.default_backend() == "cpu":  # one process on one core, then one per core
        one_core, many = (bench_processes(args, count) for count in (1, processes))
        rows += [one_core, many]
    best = max(r["rate"] for r in rows[2:])
    report = {
        "device_kind": jax.devices()[0].device_kind, "backend": jax.default_backend(),
        "jax_version": jax.__version__, "cpu_count": os.cpu_count(), "modes": args.modes,
        "obstacles": args.obstacles,
        "num_steps": num_steps, "rows": rows,
        "ratio_jax_numpy": best / rows[1]["rate"], "ratio_jax_reference": best / rows[0]["rate"],
        # NumPy runs on one core: the same comparison core for core
        "ratio_jax_numpy_one_core": one_core["rate"] / rows[1]["rate"] if one_core else None,
    }
    print(_table(rows, ["engine", "worlds", "compile_s", "wall_s", "rate", "live_fraction", "peak_rss_mb"]))
    if one_core:
        print(f"JAX / NumPy on one core each: {report['ratio_jax_numpy_one_core']:.1f}x")
    print(f"JAX / NumPy: {report['ratio_jax_numpy']:.1f}x   JAX / reference: {report['ratio_jax_reference']:.0f}x"
          f"   ({report['device_kind']}, {devices} device(s), {args.slots} slots per device, "
          f"halved down to {args.min_slots})")
    if table_modes:
        report["mode_table"] = mode_table(make, args.worlds, table_modes, num_steps, devices, args.slots,
                                          args.min_slots, args.chunk, args.repeat, table_base)
        report["mode_params"] = args.mode_param
        print(_table(report["mode_table"], ["mode", "worlds", "compile_s", "wall_s", "rate", "live_fraction"]))
    if sweep:
        report["slot_sweep"] = slot_sweep(make, args.worlds, configs, num_steps, sweep, args.chunk, args.repeat)
    if sizes:
        scaling = []
        for n in sizes:
            cmd = [sys.executable, "-m", "experiments.bench", "--scaling-child", str(n), "--scaling-modes",
                   args.scaling_modes, "--slots", str(args.slots), "--min-slots", str(args.min_slots), "--chunk", str(args.chunk)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            scaling.append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(_table(scaling[-1:], ["worlds", "configs", "wall_s", "rate", "live_fraction", "peak_rss_mb"]))
        report["scaling"] = scaling
    if command_sizes:
        layouts = [[], ["--processes", "1"]] + ([["--processes", str(cores)]] if cores > 1 else [])
        report["command"] = [bench_command(command_sizes, layout + oracle, args.repeat)
                             for oracle in ([], ["--no-oracle"]) for layout in layouts]
        for row in report["command"]:
            row["share_of_best_loop"] = row["marginal_rate"] / best
        print(f"the whole command, marginal rate between {command_sizes[0]} and {command_sizes[1]} worlds, "
              f"beside the best loop ({best:.3g} live world-steps/s):")
        print(_table(report["command"], ["engine", "marginal_rate", "share_of_best_loop"]))
    if args.out:
        from orbital_jax.report import write_atomic

        write_atomic(args.out, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
