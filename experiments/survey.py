"""orbital-survey: the paper's Monte-Carlo survey (§VI) and larger ones, from the command line.

With no flags: 1000 worlds of the `paper` family, orbital vs reactive, results in out/survey/.
Bad input gets one error line and exit status 2, before anything is written; `--compare` exits 1 when
the run differs from the baseline table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import sys
import time

import numpy as np

from experiments._cli import Parser, UsageError


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-survey", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="number of random worlds (default 1000)")
    p.add_argument("--obstacles", type=int, default=25, help="obstacles per world (default 25)")
    p.add_argument("--family", default="paper", help="paper, sparse, dense or u-trap (default paper)")
    p.add_argument("--seed", type=int, default=0, help="world i is drawn from fold_in(key(seed), i)")
    p.add_argument("--modes", default="orbital,reactive", help="comma-separated configurations")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="override a Params field")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a Params field; several --sweep flags make a grid")
    p.add_argument("--chunk", type=int, default=1024, help="worlds per compiled chunk (default 1024)")
    p.add_argument("--slots", type=int, default=256,
                   help="jobs (world × config) run side by side on each device (default 256)")
    p.add_argument("--min-slots", type=int, default=128,
                   help="halve the slots down to this many as a chunk's queue runs dry (default 128)")
    p.add_argument("--devices", type=int, default=0,
                   help="devices to shard the worlds over (default 0: all; on a CPU, one per core)")
    p.add_argument("--x64", action="store_true", help="run in float64 (default float32)")
    p.add_argument("--worlds-file", help="JSON world file (SPEC §10) instead of random worlds")
    p.add_argument("--out", default=os.path.join("out", "survey"), help="output folder (default out/survey)")
    p.add_argument("--compare", metavar="BASELINE.csv", help="exit 1 if outcomes or times differ from it")
    p.add_argument("--plots", action="store_true", help="also write the survey plots into --out")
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


def _configure(args):
    """Validate every flag and input; returns what the run needs. Nothing is written here."""
    from orbital_jax import Params, num_steps_for, worlds
    from orbital_jax.survey import make_configs, slicer
    from orbital_jax.worldfile import check_params, load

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
    base = Params()
    if args.worlds_file:
        base, batch = load(args.worlds_file, base)
        num_worlds, world_chunk = batch.start.shape[0], slicer(batch)
    overrides = dict(_key_value(t, "--param") for t in args.param)
    base = check_params(base.replace(**{k: _param_value(k, v, "--param") for k, v in overrides.items()}),
                        where="--param")
    sweep = {}
    for text in args.sweep:
        key, values = _key_value(text, "--sweep")
        sweep[key] = [_param_value(key, v, "--sweep") for v in values.split(",")]
    configs = make_configs(base, modes, sweep)
    if not args.worlds_file:
        num_worlds = args.worlds

        def world_chunk(indices):
            return worlds.generate(args.seed, indices, args.family, args.obstacles, base)

    return base, configs, num_worlds, world_chunk, num_steps_for(base)


def _config_name(config) -> str:
    return config.mode + "".join(f" {k}={v:g}" for k, v in config.sweep)


def _summary(configs, results, fig11_gain, args, base, wall, num_worlds) -> dict:
    import jax

    from orbital_jax.stats import paired_gain, summarise
    from orbital_jax.worldfile import params_to_json

    summary = {"configs": {}, "paired": {}}
    for c, config in enumerate(configs):
        summary["configs"][_config_name(config)] = {"mode": config.mode, "sweep": dict(config.sweep),
                                                    **summarise(results, c)}
    by_point = {}
    for c, config in enumerate(configs):
        by_point.setdefault(config.sweep, {})[config.mode] = c
    for point, modes in by_point.items():
        if "orbital" in modes and "reactive" in modes:
            o, r = modes["orbital"], modes["reactive"]
            both = results["reached"][o] & results["reached"][r]
            label = "".join(f"{k}={v:g} " for k, v in point).strip() or "all worlds"
            summary["paired"][label] = paired_gain(results["time_to_target"][o],
                                                   results["time_to_target"][r], both, seed=args.seed)
    summary.update(
        fig11_gain=fig11_gain,
        run={
            "family": None if args.worlds_file else args.family,
            "worlds_file": args.worlds_file,
            "worlds": num_worlds,
            "obstacles": None if args.worlds_file else args.obstacles,
            "seed": args.seed,
            "dtype": "float64" if args.x64 else "float32",
            "chunk": args.chunk,
            "slots": args.slots,
            "min_slots": args.min_slots,
            "devices": args.devices,
            "params": params_to_json(base),
            "jax_version": jax.__version__,
            "device": str(jax.devices()[0].device_kind),
            "backend": jax.default_backend(),
            "python": platform.python_version(),
            "wall_time_s": wall,
        },
    )
    return summary


def _failures(configs, results, world_chunk):
    """The failed worlds as world-file entries, built 1024 at a time as they are written (at 10^6 worlds
    about 300 000 fail: the file is streamed, not held in memory)."""
    import jax

    from orbital_jax.stats import failure_type
    from orbital_jax.worldfile import world_to_json

    bad = results["collided"] | ~results["reached"]
    ids = np.flatnonzero(bad.any(axis=0))
    for start in range(0, ids.size, 1024):
        part = ids[start:start + 1024]
        batch = world_chunk(part)
        for j, i in enumerate(part):
            world = jax.tree.map(lambda a: np.asarray(a)[j], batch)
            meta = {"world": int(i), "failures": {
                _config_name(cfg): failure_type(results["reached"][c, i], results["collided"][c, i],
                                                results["switches"][c, i])
                for c, cfg in enumerate(configs) if bad[c, i]}}
            yield world_to_json(world, meta)


def _fig11_gain(configs, base, num_steps, args, dtype):
    """Orbital vs reactive on the fig. 11 world. With the same chunk, slots and devices as the survey
    (the padding of a chunk is not run), the default run reuses the survey's compiled program."""
    from orbital_jax import scenarios, stack_worlds
    from orbital_jax.survey import make_configs, run, slicer

    modes = [c.mode for c in configs if not c.sweep]
    if not {"orbital", "reactive"} <= set(modes):
        return None
    pair = make_configs(base, ["orbital", "reactive"])
    world = stack_worlds([scenarios.fig11(base)])
    r = run(slicer(world), 1, pair, num_steps, chunk=args.chunk, dtype=dtype, progress=False,
            slots=args.slots, min_slots=args.min_slots, devices=args.devices)
    if not r["reached"].all():
        return None
    return float(1 - r["time_to_target"][0, 0] / r["time_to_target"][1, 0])


def use_all_cpu_cores() -> None:
    """On a CPU, one XLA device does not use every core: ask for one host device per core, unless the
    user chose a count. Must run before JAX starts (it has no effect once JAX is initialised)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        count = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()


def pin_to_core(core: int) -> None:
    """Pin this process to one core with one XLA host device (a `--processes` child), whatever XLA_FLAGS
    it inherited: a second host device on the same core slows the first by 1.8× (docs/benchmarks.md).
    Must run before JAX starts."""
    try:
        os.sched_setaffinity(0, {core})
    except (OSError, ValueError) as error:
        raise UsageError(f"--pin-core {core}: {error}") from None
    flags = re.sub(r"--xla_force_host_platform_device_count=\S*", "", os.environ.get("XLA_FLAGS", ""))
    os.environ["XLA_FLAGS"] = f"{flags.strip()} --xla_force_host_platform_device_count=1".strip()


def _start_distributed(args) -> None:
    """Join a multi-process run (jax.distributed) when --coordinator is given."""
    if args.coordinator is None:
        return
    if args.num_processes < 1 or not 0 <= args.process_id < args.num_processes:
        raise UsageError(f"--process-id {args.process_id} must be in [0, --num-processes {args.num_processes})")
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU processes exchange over Gloo
    jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)


def world_share(num_worlds: int, count: int, rank: int) -> np.ndarray:
    """Process `rank`'s contiguous block of the global world indices, of `count` processes."""
    share = -(-num_worlds // count)
    return np.arange(min(rank * share, num_worlds), min((rank + 1) * share, num_worlds))


def _run_share(args, world_chunk, num_worlds, configs, num_steps, dtype):
    """This process's share of the worlds (a contiguous block of global indices), gathered from every
    process into the full (configs, worlds) table, and the slot statistics summed over processes."""
    import jax
    from jax.experimental import multihost_utils

    from orbital_jax.survey import empty_results, run

    count, rank = jax.process_count(), jax.process_index()
    mine = world_share(num_worlds, count, rank)
    load = {}
    if len(mine):
        results = run(lambda idx: world_chunk(mine[idx]), len(mine), configs, num_steps, chunk=args.chunk,
                      dtype=dtype, progress=not args.no_progress and rank == 0, slots=args.slots,
                      min_slots=args.min_slots, devices=args.devices, stats=load)
    else:  # fewer worlds than processes: this one gathers empty columns of the same types
        results = empty_results(world_chunk(np.arange(1)), configs, dtype)
    if count == 1:
        return results, load
    share = -(-num_worlds // count)
    padded = {k: np.zeros((len(configs), share), v.dtype) for k, v in results.items()}
    for k in padded:
        padded[k][:, : len(mine)] = results[k]
    gathered = multihost_utils.process_allgather(padded)
    merged = {k: np.concatenate(list(v), axis=1)[:, :num_worlds] for k, v in gathered.items()}
    totals = multihost_utils.process_allgather(np.array([load.get("live_steps", 0), load.get("slot_steps", 0)]))
    return merged, {"live_steps": int(totals[:, 0].sum()), "slot_steps": int(totals[:, 1].sum())}


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _check_process_flags(args) -> None:
    """Flags that cannot go with --processes (checked before anything else)."""
    if args.processes < 1:
        raise UsageError(f"--processes must be at least 1, got {args.processes}")
    if args.processes > 1 and args.coordinator is not None:
        raise UsageError("--processes starts its own processes: give it or --coordinator, not both")
    if args.processes > 1 and args.devices > 1:
        raise UsageError("--processes runs one device per process: leave --devices out")


def _local_cores(count: int) -> list[int]:
    """The cores the --processes children are pinned to, one each."""
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if not cores:
        raise UsageError("--processes needs a Linux host (CPU affinity)")
    if count > len(cores):
        raise UsageError(f"--processes {count}: this machine has {len(cores)} core(s) for this process")
    return cores[:count]


def _exit_with_parent() -> None:
    """A --processes child ends when its parent does, however the parent ended (a killed parent runs no
    cleanup, and jax.distributed makes the child ignore SIGTERM)."""
    import threading

    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _run_local_processes(argv, cores) -> int:
    """Rerun this command as one jax.distributed process per core, each pinned to its core and using one
    device; process 0 writes the outputs. On a CPU this is faster than one host device per core in one
    process, whose devices share XLA's thread pool across the cores (docs/benchmarks.md). The first
    process to fail stops the others; so does a SIGTERM or SIGHUP to this one."""
    import signal
    import subprocess

    def stop(signum, _frame):
        raise SystemExit(128 + signum)

    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, stop)
    address = f"127.0.0.1:{_free_port()}"
    children = [subprocess.Popen([sys.executable, "-m", "experiments.survey", *argv, "--processes", "1",
                                  "--devices", "1", "--pin-core", str(core), "--coordinator", address,
                                  "--num-processes", str(len(cores)), "--process-id", str(rank)])
                for rank, core in enumerate(cores)]
    try:
        while True:
            codes = [c.poll() for c in children]
            failed = [code for code in codes if code]
            if failed or all(code == 0 for code in codes):
                # a child killed by a signal has a negative code: report it as a shell does
                return (failed[0] if failed[0] > 0 else 128 - failed[0]) if failed else 0
            time.sleep(0.05)
    finally:
        for c in children:
            if c.poll() is None:
                c.kill()
            c.wait()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
        if args.pin_core is not None:  # a --processes child
            pin_to_core(args.pin_core)
            _exit_with_parent()
        use_all_cpu_cores()
        _check_process_flags(args)
        _start_distributed(args)
        if args.x64:
            import jax

            jax.config.update("jax_enable_x64", True)
        from orbital_jax.worldfile import WorldFileError

        try:
            base, configs, num_worlds, world_chunk, num_steps = _configure(args)
            if args.compare and not os.path.isfile(args.compare):
                raise UsageError(f"--compare {args.compare}: no such file")
            cores = _local_cores(args.processes) if args.processes > 1 else None
        except (WorldFileError, ValueError) as error:
            raise UsageError(str(error)) from None
    except UsageError as error:
        print(f"orbital-survey: error: {error}", file=sys.stderr)
        return 2
    if cores:  # every input checked here once: the children will not fail on it
        return _run_local_processes(argv, cores)

    import jax

    from orbital_jax import report
    from orbital_jax.worldfile import iter_dumps

    dtype = np.float64 if args.x64 else np.float32
    started = time.perf_counter()
    results, load = _run_share(args, world_chunk, num_worlds, configs, num_steps, dtype)
    wall = time.perf_counter() - started
    if jax.process_index() != 0:
        return 0  # process 0 writes the merged outputs
    fig11 = None if args.worlds_file else _fig11_gain(configs, base, num_steps, args, dtype)
    summary = _summary(configs, results, fig11, args, base, wall, num_worlds)
    summary["run"]["live_fraction"] = load["live_steps"] / max(load["slot_steps"], 1)
    summary["run"]["processes"] = jax.process_count()
    report.write_atomic(os.path.join(args.out, "runs.csv"),
                        report.runs_rows(configs, results, np.arange(num_worlds)))
    report.write_atomic(os.path.join(args.out, "summary.json"), json.dumps(summary, indent=1))
    report.write_atomic(os.path.join(args.out, "failures.json"),
                        iter_dumps(base, _failures(configs, results, world_chunk)))
    if args.plots:
        from orbital_jax import plotting

        plotting.survey_plots(args.out)
    print(report.summary_table(summary))
    print(f"{num_worlds} worlds × {len(configs)} configs in {wall:.1f} s; outputs in {args.out}/")
    if args.compare:
        new = report.read_csv(os.path.join(args.out, "runs.csv"))
        diffs = report.compare(new, report.read_csv(args.compare))
        if diffs:
            print(f"{len(diffs)} difference(s) from {args.compare}:")
            print("\n".join("  " + d for d in diffs))
            return 1
        print(f"no difference from {args.compare}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
