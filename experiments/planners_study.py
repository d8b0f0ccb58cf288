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
import os
import sys

from experiments._cli import Parser, UsageError
from experiments._study import run_study, study_survey
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.studies import planners_study as planners
from orbital_jax.survey.modes import MODES as ALL_MODES
from orbital_jax.worlds.families import FAMILIES as ALL_FAMILIES


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-planners-study", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="worlds per family (default 1000)")
    p.add_argument("--families", default=",".join(planners.FAMILIES),
                   help=f"comma-separated world families (default {','.join(planners.FAMILIES)})")
    p.add_argument("--modes", default=planners.MODES,
                   help=f"comma-separated modes (default {planners.MODES})")
    p.add_argument("--pythonrobotics-worlds", type=int, default=50,
                   help="worlds per family of dwa-pythonrobotics (beside orbital; 0: none; default 50)")
    p.add_argument("--out", default=os.path.join("out", "planners"),
                   help="folder of the surveys' outputs and tables.md (default out/planners)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--plots-only", action="store_true",
                   help="redo the tables from the surveys already in --out, running none")
    return p


def _check(args) -> None:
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
    modes = args.modes.split(",")
    families = args.families.split(",")
    summaries = {f: [study_survey(args, f, ["--family", f, "--modes", args.modes])] for f in families}
    if args.pythonrobotics_worlds:
        modes.append("dwa-pythonrobotics")
        for f in families:
            summaries[f].append(study_survey(args, f"{f}-pythonrobotics",
                                             ["--family", f, "--modes", "orbital,dwa-pythonrobotics"],
                                             worlds=args.pythonrobotics_worlds))
    # the time-outs of the planners with no orbit to stay on, replayed: at rest (a local minimum) or not
    folders = {"apf": "", "dwa": "", "dwa-pythonrobotics": "-pythonrobotics"}
    rest = {(f, m): planners.at_rest(os.path.join(args.out, f + folders[m]), f, m)
            for f in families for m in folders if m in modes}
    text = "## Planners on every family\n\n" + planners.comparison_table(summaries, modes, rest) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
