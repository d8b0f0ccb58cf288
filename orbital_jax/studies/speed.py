"""The timings of orbital-bench: the plain reference, the NumPy baseline and the compiled JAX survey on the
same worlds, the survey as pinned processes, its scaling with the world count (a fresh process per size),
and the whole `orbital-survey` command's marginal rate.

Rates are live world-steps per second: periods of worlds not yet finished, whatever the engine computed
besides. Each timing is repeated and the best run is reported (all are kept): on a shared machine the
slower runs also measure the neighbours. Compile time is the first call's time less the first timed call's.
"""

from __future__ import annotations

import csv
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np

from orbital_jax.campaign.parallel import world_share
from orbital_jax.core import tree
from orbital_jax.core.types import Params, num_steps_for
from orbital_jax.reference import engine as reference
from orbital_jax.reference import numpy_baseline
from orbital_jax.survey import engine as survey
from orbital_jax.survey import neighbours
from orbital_jax.worlds import families as worlds

BENCH_MODULE = "experiments.bench"  # the command whose hidden flags run a benchmark's child processes


def peak_rss_mb() -> float:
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


def setup(modes):
    base = Params()
    return jax, base, num_steps_for(base), survey.make_configs(base, modes), worlds


def timed(run, repeat):
    """(result of the last call, best and all wall times, and all CPU times (every thread of this
    process) of `repeat` calls of `run`). The best time is the one reported: on a shared machine the
    others measure the neighbours as well."""
    walls, cpus = [], []
    for _ in range(repeat):
        started, cpu = time.perf_counter(), time.process_time()
        result = run()
        walls.append(time.perf_counter() - started)
        cpus.append(time.process_time() - cpu)
    return result, min(walls), walls, cpus


def bench_reference(batch, configs, count, repeat=1):
    def run():
        live = 0
        for config in configs:
            for i in range(count):
                live += reference.rollout(tree.take_numpy(batch, i), config.params).steps
        return live

    live, wall, walls, _ = timed(run, repeat)
    return {"engine": "reference", "worlds": count, "wall_s": wall, "wall_runs": walls, "live_steps": live,
            "rate": live / wall}


def bench_numpy(batch, configs, num_steps, repeat=1):
    def run():
        live, computed = 0, 0
        for config in configs:
            _, stats = numpy_baseline.rollout(batch, config.params, num_steps, return_stats=True)
            live += stats["live_world_steps"]
            computed += stats["steps"] * batch.start.shape[0]
        return live, computed

    (live, computed), wall, walls, _ = timed(run, repeat)
    return {"engine": "numpy", "worlds": int(batch.start.shape[0]), "wall_s": wall, "wall_runs": walls,
            "live_steps": live, "live_fraction": live / computed, "rate": live / wall}


def bench_jax(make, num_worlds, configs, num_steps, devices, slots, min_slots, chunk, repeat=1):
    kw = dict(chunk=chunk, progress=False, slots=slots, min_slots=min_slots, devices=devices)
    started = time.perf_counter()
    survey.run(make, num_worlds, configs, num_steps, **kw)
    first = time.perf_counter() - started

    def run():
        stats = {}
        survey.run(make, num_worlds, configs, num_steps, stats=stats, **kw)
        return stats

    stats, wall, walls, cpus = timed(run, repeat)
    return {"engine": f"jax x{devices} device(s)", "worlds": num_worlds, "devices": devices, "slots": slots,
            "min_slots": min_slots,
            "compile_s": first - walls[0], "wall_s": wall, "wall_runs": walls, "live_steps": stats["live_steps"],
            "live_fraction": stats["live_steps"] / stats["slot_steps"], "rate": stats["live_steps"] / wall,
            "cpu_runs": cpus, "cpu_rate": stats["live_steps"] / min(cpus)}


def process_child(args) -> None:
    """One of `bench_processes`' processes (pinned to its core by `main`): compile on its share, say
    "ready", wait for the parent's go, then time its runs and print them as JSON."""
    jax, base, num_steps, configs, worlds = setup(args.modes.split(","))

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
    print(json.dumps(row | {"peak_rss_mb": peak_rss_mb()}), flush=True)


def bench_processes(args, count: int) -> dict:
    """The JAX survey as `--processes` processes pinned one per core, each on its share of the worlds
    (what `orbital-survey --processes` runs). All compile first; then they time their runs at the same
    time, and each repeat's wall time is that of the slowest process."""
    cores = sorted(os.sched_getaffinity(0))[:count]
    flags = ["--worlds", str(args.worlds), "--modes", args.modes, "--obstacles", str(args.obstacles),
             "--slots", str(args.slots), "--min-slots", str(args.min_slots), "--chunk", str(args.chunk),
             "--repeat", str(args.repeat), "--processes", str(len(cores))]
    children = [subprocess.Popen([sys.executable, "-m", BENCH_MODULE, *flags, "--process-child", str(rank),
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
    cpus = [sum(r["cpu_runs"][i] for r in rows) for i in range(args.repeat)]
    live, slot_steps = sum(r["live_steps"] for r in rows), sum(r["live_steps"] / r["live_fraction"] for r in rows)
    return {"engine": f"jax x{len(cores)} pinned process(es)", "worlds": args.worlds, "processes": len(cores),
            "slots": args.slots, "min_slots": args.min_slots, "compile_s": max(r["compile_s"] for r in rows),
            "wall_s": min(walls), "wall_runs": walls, "live_steps": live, "live_fraction": live / slot_steps,
            "rate": live / min(walls), "cpu_runs": cpus, "cpu_rate": live / min(cpus),
            "peak_rss_mb": max(r["peak_rss_mb"] for r in rows)}


def scaling_child(num_worlds: int, modes, slots, min_slots, chunk) -> dict:
    """One size of the scaling table (run in its own process)."""
    jax, base, num_steps, configs, worlds = setup(modes)

    devices = len(jax.local_devices())
    stats = {}
    started = time.perf_counter()
    results = survey.run(lambda idx: worlds.generate(0, idx, "paper", 25, base), num_worlds, configs,
                         num_steps, chunk=chunk, progress=False, slots=slots, min_slots=min_slots, devices=devices,
                         stats=stats)
    wall = time.perf_counter() - started
    return {"worlds": num_worlds, "configs": len(configs), "devices": devices, "wall_s": wall,
            "live_steps": stats["live_steps"], "live_fraction": stats["live_steps"] / stats["slot_steps"],
            "rate": stats["live_steps"] / wall, "peak_rss_mb": peak_rss_mb(),
            "reach_rate": float(results["reached"].mean())}


def bench_command(sizes: list[int], flags: list[str], repeat: int = 1) -> dict:
    """The whole `orbital-survey` command (both default modes, paper worlds), at each of `sizes` worlds
    in a fresh process, timed from start to exit (the best of `repeat` runs, the sizes taking turns); and
    its marginal rate between the smallest and largest size: (live world-steps at the largest − at the
    smallest) / (wall at the largest − at the smallest), what each further world costs, start-up and
    compilation cancelling out; and the same with the CPU seconds of the command and its processes
    (`marginal_cpu_rate`), which a neighbour on a shared machine disturbs less than the wall. The
    programs are loaded from a private persistent cache, warmed by an untimed run of each size, as a
    user's second run loads them."""

    cache = tempfile.mkdtemp(prefix="orbital-bench-cache-")
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["ORBITAL_JAX_COMPILE_CACHE"] = cache

    def cpu_of_children() -> float:  # user + system seconds of the ended children and their own children
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    def once(worlds: int) -> tuple[float, float, int]:
        out = tempfile.mkdtemp(prefix="orbital-bench-survey-")
        try:
            started, cpu = time.perf_counter(), cpu_of_children()
            done = subprocess.run([sys.executable, "-m", "experiments.survey", "--worlds", str(worlds), "--out", out,
                                   "--no-progress", *flags], env=env, capture_output=True, text=True)
            wall, cpu = time.perf_counter() - started, cpu_of_children() - cpu
            if done.returncode:
                raise RuntimeError(f"orbital-survey {' '.join(flags)} failed: {done.stderr.strip()[-300:]}")
            with open(os.path.join(out, "runs.csv"), newline="") as handle:
                return wall, cpu, sum(int(row["steps"]) for row in csv.DictReader(handle))
        finally:
            shutil.rmtree(out, ignore_errors=True)

    try:
        for n in sizes:  # compiles into the cache what each size's layout runs (the default's differ)
            once(n)
        runs = [[] for _ in sizes]
        for _ in range(repeat):  # the sizes in turn: a drift of the machine's speed falls on each alike
            for done, n in zip(runs, sizes):
                done.append(once(n))
        rows = [{"worlds": n, "wall_s": min(w for w, _, _ in done), "wall_runs": [w for w, _, _ in done],
                 "cpu_s": min(c for _, c, _ in done), "cpu_runs": [c for _, c, _ in done], "live_steps": done[0][2]}
                for n, done in zip(sizes, runs)]
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    small, large = rows[0], rows[-1]
    steps = large["live_steps"] - small["live_steps"]
    return {"engine": " ".join(["orbital-survey", *flags]), "flags": flags, "sizes": rows,
            "marginal_rate": steps / max(large["wall_s"] - small["wall_s"], 1e-9),
            "marginal_cpu_rate": steps / max(large["cpu_s"] - small["cpu_s"], 1e-9)}


def table(rows, keys, width: int = 14) -> str:
    """Rows as right-aligned columns, each at least `width` characters (a table printed a row at a time
    keeps its columns with a width that fits every row)."""
    cells = [[f"{r.get(k, ''):.4g}" if isinstance(r.get(k), float) else str(r.get(k, "")) for k in keys]
             for r in rows]
    widths = [max(width, len(k), *(len(row[i]) for row in cells)) for i, k in enumerate(keys)]
    return "\n".join("  ".join(f"{c:>{w}}" for c, w in zip(line, widths)) for line in [list(keys), *cells])


def mode_table(make, num_worlds, modes, num_steps, devices, slots, min_slots, chunk, repeat,
               base=None) -> list[dict]:
    """The JAX survey timed for each mode alone (`bench_jax` rows, with the mode), on the params `base`
    (default the defaults; `--mode-param`)."""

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
        print(table(rows[-1:], ["slots", "wall_s", "us_per_step", "us_per_slot_step", "us_per_live_step",
                                 "live_fraction"]))
    return rows


def scaling_table(sizes: list[int], modes: str, slots: int, min_slots: int, chunk: int) -> list[dict]:
    """`scaling_child` at each of `sizes` worlds, each in a fresh process (its peak memory its own),
    printed as it comes."""
    rows = []
    for n in sizes:
        cmd = [sys.executable, "-m", BENCH_MODULE, "--scaling-child", str(n), "--scaling-modes", modes,
               "--slots", str(slots), "--min-slots", str(min_slots), "--chunk", str(chunk)]
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(table(rows[-1:], ["worlds", "configs", "wall_s", "rate", "live_fraction", "peak_rss_mb"]))
    return rows


def command_table(sizes: list[int], cores: int, repeat: int, best_loop: dict, loop) -> list[dict]:
    """`bench_command` in the command's default layout, in one process and in one per core, each with
    and without the shortest-path oracle, with its share of the `best_loop` row's rate (live
    world-steps/s) and of the best loop layout timed again just before it (`loop()`, its rate): this
    machine's speed drifts by tens of percent within minutes, so each row is also compared with a loop of
    its own minute; and its CPU rate's share of the best loop's (live world-steps per CPU second)."""
    layouts = [[], ["--processes", "1"]] + ([["--processes", str(cores)]] if cores > 1 else [])
    rows = []
    for oracle in ([], ["--no-oracle"]):
        for layout in layouts:
            beside = loop()
            row = bench_command(sizes, layout + oracle, repeat)
            row.update(share_of_best_loop=row["marginal_rate"] / best_loop["rate"], loop_beside=beside,
                       share_of_loop_beside=row["marginal_rate"] / beside,
                       cpu_share_of_best_loop=row["marginal_cpu_rate"] / best_loop["cpu_rate"])
            rows.append(row)
            lines = table(rows[-1:], COMMAND_COLUMNS, width=42).splitlines()
            print("\n".join(lines if len(rows) == 1 else lines[1:]), flush=True)  # the header once
    return rows


COMMAND_COLUMNS = ["engine", "marginal_rate", "share_of_best_loop", "loop_beside", "share_of_loop_beside",
                   "cpu_share_of_best_loop"]


def obstacle_child(obstacles: int, lists: str, num_worlds: int, slots: int, min_slots: int, chunk: int) -> dict:
    """One row of the obstacle table (run in its own process): the paper survey (orbital and reactive,
    default params: the first 200 s of each run) on `num_worlds` paper worlds of `obstacles` obstacles
    at the paper's density (the square's side 16 √(obstacles / 25) m), with candidate lists ("auto") or
    without ("off"); the second of two runs is timed."""
    side = 16.0 * math.sqrt(obstacles / 25.0)
    family = worlds.make_family("paper", obstacles=obstacles, size=side)
    base = Params()
    configs = survey.make_configs(base, ["orbital", "reactive"])
    batch = jax.tree.map(np.asarray, worlds.generate(0, np.arange(num_worlds), family, params=base))
    capacities = neighbours.auto_capacities(family, [base], survey.REFILL_EVERY) if lists == "auto" else None
    devices = len(jax.local_devices())
    kw = dict(chunk=chunk, progress=False, slots=slots, min_slots=min_slots, devices=devices, lists=capacities)
    survey.run(survey.slicer(batch), num_worlds, configs, **kw)  # compiles
    stats = {}
    started = time.perf_counter()
    results = survey.run(survey.slicer(batch), num_worlds, configs, stats=stats, **kw)
    wall = time.perf_counter() - started
    return {"obstacles": obstacles, "size_m": side, "lists": lists,
            **{f"lists_{name}": str(capacities[orbital]) if orbital in (capacities or {}) else None
               for orbital, name in ((True, "orbital"), (False, "reactive"))},
            "worlds": num_worlds, "devices": devices, "wall_s": wall, "live_steps": stats["live_steps"],
            "rate": stats["live_steps"] / wall, "ns_per_step_per_core": 1e9 * wall * devices / stats["live_steps"],
            "list_overflow": int(results.get("list_overflow", np.zeros(1)).sum())}


OBSTACLE_COLUMNS = ["obstacles", "size_m", "lists", "lists_orbital", "lists_reactive", "rate",
                    "ns_per_step_per_core", "cost_vs_first", "list_overflow"]


def obstacle_table(counts: list[int], num_worlds: int, slots: int, min_slots: int, chunk: int) -> list[dict]:
    """`obstacle_child` at each obstacle count, without and with candidate lists, each in a fresh process
    (printed as it comes), with each row's cost per live world-step against the first row (the smallest
    count, without lists)."""
    rows = []
    for n in counts:
        for lists in ("off", "auto"):
            cmd = [sys.executable, "-m", BENCH_MODULE, "--obstacle-child", str(n), "--obstacle-lists", lists,
                   "--worlds", str(num_worlds), "--slots", str(slots), "--min-slots", str(min_slots),
                   "--chunk", str(chunk)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
            rows[-1]["cost_vs_first"] = rows[-1]["ns_per_step_per_core"] / rows[0]["ns_per_step_per_core"]
            lines = table(rows[-1:], OBSTACLE_COLUMNS).splitlines()
            print("\n".join(lines if len(rows) == 1 else lines[1:]), flush=True)  # the header once
    return rows

