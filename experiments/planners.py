"""orbital-planners-study: the limit cycles beside the potential field and the dynamic window, on the
same worlds of every family.

Each survey is one `orbital-survey` command (printed before it runs, so that it can be rerun alone) of
every planner's modes on one family, into --out/<family>/; `dwa-pythonrobotics`, whose period costs about
a thousand of the limit cycles' (docs/benchmarks.md), runs beside orbital on the first
--pythonrobotics-worlds worlds of the same family (the same worlds: world i is drawn from the seed and
i) into --out/<family>-pythonrobotics/. The tables, in Markdown, go to --out/tables.md and the terminal
(the README's comparison table comes from here). The time-outs of the
potential field and of the dynamic windows are replayed (`rollout(record=True)`) and split into runs that
end at rest (speed below 1 mm/s over their last 10 s: for the field, a local minimum of the potential)
and the others. Bad input gets one error line
on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys

import numpy as np

from experiments._cli import Parser, UsageError, run_study
from experiments.reproduction import _ci, _pct, _spl, survey

MODES = "orbital,reactive,orbital-plus,apf,dwa"
FAMILIES = ("paper", "sparse", "dense", "u-trap")
AT_REST = 1e-3  # m/s: a time-out whose speed stays below this over its last REST_WINDOW seconds is at rest
REST_WINDOW = 10.0  # s


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-planners-study", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="worlds per family (default 1000)")
    p.add_argument("--families", default=",".join(FAMILIES),
                   help=f"comma-separated world families (default {','.join(FAMILIES)})")
    p.add_argument("--modes", default=MODES, help=f"comma-separated modes (default {MODES})")
    p.add_argument("--pythonrobotics-worlds", type=int, default=50,
                   help="worlds per family of dwa-pythonrobotics (beside orbital; 0: none; default 50)")
    p.add_argument("--out", default=os.path.join("out", "planners"),
                   help="folder of the surveys' outputs and tables.md (default out/planners)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--plots-only", action="store_true",
                   help="redo the tables from the surveys already in --out, running none")
    return p


def _rows(folder: str) -> list[dict]:
    try:
        with open(os.path.join(folder, "runs.csv"), encoding="utf-8") as handle:
            return list(csv.DictReader(handle))
    except OSError as error:
        raise UsageError(f"{folder}: no runs.csv ({error.strerror}); run without --plots-only") from None


def at_rest(folder: str, family: str, mode: str = "apf") -> tuple[int, int]:
    """(time-outs of `mode` in the survey in `folder`, those that end at rest: `ends_at_rest` of each
    replayed on its world)."""
    import jax

    from orbital_jax import Params, worlds
    from orbital_jax.survey import MODES as ALL_MODES

    timed_out = [int(r["world"]) for r in _rows(folder) if r["mode"] == mode and r["timed_out"] == "1"]
    if not timed_out:
        return 0, 0
    params = Params().replace(**ALL_MODES[mode])
    batch = jax.tree.map(np.asarray, worlds.generate(0, np.array(timed_out), family, params=params))
    return len(timed_out), sum(ends_at_rest([jax.tree.map(lambda a, i=i: a[i], batch) for i in range(len(timed_out))],
                                            params, mode))


def ends_at_rest(scenes, params, mode: str) -> list[bool]:
    """Whether each world's run of `mode` (replayed with `rollout(record=True)`) ends at rest: |v| < AT_REST
    over its last REST_WINDOW seconds."""
    from orbital_jax import plotting
    from orbital_jax.survey import planner_of

    runs = plotting.simulate([(world, params, planner_of(mode)) for world in scenes])
    window = int(round(REST_WINDOW / float(params.dt)))
    return [bool(np.all(np.abs(r.trajectory.v[max(r.steps - window, 0):r.steps]) < AT_REST)) for r in runs]


def comparison_table(summaries: dict, modes: list[str], rest: dict) -> str:
    """Family × mode: worlds, success (passable), collision, time-out (at rest), mean time, SPL, and the
    paired gain against orbital. `summaries` maps a family to its surveys, each holding some of `modes`."""
    lines = ["| family | mode | worlds | success (passable) | collision | time-out (at rest) | mean time [s] | SPL | "
             "gain over orbital: mean of gains |", "|" + " --- |" * 9]
    for family, surveys in summaries.items():
        for mode in modes:
            s = next((s for s in surveys if mode in s["configs"]), {"configs": {}})
            c = s["configs"].get(mode)
            if c is None:
                raise UsageError(f"{family}: the survey in --out has no mode {mode!r}; run without --plots-only")
            timeouts = _pct(c["timeout_rate"])
            count, resting = rest.get((family, mode), (0, 0))
            if count:
                timeouts += f" ({resting} of {count})"
            pair = s["paired"].get(f"{mode}:orbital", {})
            mean_time = "—" if c["time_to_target_mean"] is None else f"{c['time_to_target_mean']:.1f}"
            lines.append(f"| {family} | {mode} | {c['worlds']} | {_pct(c['success_rate'])} "
                         f"({_pct(c.get('success_rate_passable'))}) "
                         f"| {_pct(c['collision_rate'])} | {timeouts} | {mean_time} | {_spl(c)} | "
                         f"{_ci(pair, 'mean_gain', 'ci95')} |")
    return "\n".join(lines)


def _check(args) -> None:
    from orbital_jax.survey import MODES as ALL_MODES
    from orbital_jax.worlds import FAMILIES as ALL_FAMILIES

    if args.worlds < 1 or args.pythonrobotics_worlds < 0:
        raise UsageError("--worlds must be at least 1 and --pythonrobotics-worlds at least 0")
    bad = [f for f in args.families.split(",") if f not in ALL_FAMILIES]
    if bad:
        raise UsageError(f"--families: unknown family {bad[0]!r}; choose from {', '.join(ALL_FAMILIES)}")
    bad = [m for m in args.modes.split(",") if m not in ALL_MODES]
    if bad or "orbital" not in args.modes.split(","):
        raise UsageError(f"--modes: unknown mode {bad[0]!r}" if bad else "--modes: needs orbital (the pairs' reference)")
    args.figures = args.out  # run_study checks it; this study draws none


def main(argv=None) -> int:
    return run_study("orbital-planners-study", build_parser(), argv, _check, _studies)


def _studies(args) -> str:
    from orbital_jax.report import write_atomic

    modes = args.modes.split(",")
    families = args.families.split(",")
    summaries = {f: [survey(args, f, ["--family", f, "--modes", args.modes])] for f in families}
    if args.pythonrobotics_worlds:
        modes.append("dwa-pythonrobotics")
        for f in families:
            summaries[f].append(survey(args, f"{f}-pythonrobotics", ["--family", f, "--modes", "orbital,dwa-pythonrobotics"],
                                       worlds=args.pythonrobotics_worlds))
    # the time-outs of the planners with no orbit to stay on, replayed: at rest (a local minimum) or not
    folders = {"apf": "", "dwa": "", "dwa-pythonrobotics": "-pythonrobotics"}
    rest = {(f, m): at_rest(os.path.join(args.out, f + folders[m]), f, m) for f in families for m in folders
            if m in modes}
    text = "## Planners on every family\n\n" + comparison_table(summaries, modes, rest) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
