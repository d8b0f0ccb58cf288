"""orbital-reproduction: the reproduction study of docs/reproduction.md, as orbital-survey runs and plots.

Each study is one `orbital-survey` command (printed before it runs, so that it can be rerun alone); its
outputs go to --out/<study>/, the curves to --figures, and the tables, in Markdown, to --out/tables.md and
the terminal. Bad input gets one error line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from experiments._cli import Parser, UsageError
from experiments._study import add_study_flags, run_study, study_survey
from orbital_jax import Params
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.studies import reproduction
from orbital_jax.worlds.worldfile import dumps


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-reproduction", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="worlds per survey (default 1000)")
    add_study_flags(p, "reproduction")
    return p


def _check(args) -> None:
    if args.worlds < 1:
        raise UsageError(f"--worlds must be at least 1, got {args.worlds}")


def main(argv=None) -> int:
    return run_study("orbital-reproduction", build_parser(), argv, _check, _studies)


def _studies(args) -> str:
    """Every study: its surveys, plots and tables; returns the tables (also written to tables.md)."""

    fig = lambda name: os.path.join(args.figures, name)  # noqa: E731
    tables = []
    for study, flag, key, name, label in (
            ("overlap", f"max_overlap={reproduction.OVERLAPS}", "max_overlap", "overlap",
             "max overlap of two circles of influence [m]"),
            ("robot", f"robot_radius={reproduction.ROBOT_RADII}", "robot_radius", "robot", "robot radius R_R [m]")):
        extra = ["--modes", "orbital,reactive,orbital-rule2-overlap,reactive-rule2-overlap"] * (study == "overlap")
        summary = study_survey(args, study, ["--family-sweep", flag, *extra])
        reproduction.rate_curves(summary, key, fig(f"repro_rates_{name}.png"), label)
        reproduction.gain_curves(summary, key, fig(f"repro_gain_{name}.png"), label)
        heading = "the overlap bound" if study == "overlap" else "the robot radius"
        tables.append(f"## Against {heading}\n\n" + reproduction.curve_table(summary, key))
    modes = ",".join(m + v for v in reproduction.VARIANTS for m in ("orbital", "reactive"))
    readings = {family: study_survey(args, f"readings-{i}", ["--modes", modes, *flags])
                for i, (family, flags) in enumerate(reproduction.READING_FAMILIES.items())}
    tables.append("## Readings × families\n\n" + reproduction.readings_table(readings))
    single = reproduction.single_obstacle_worlds()
    path = os.path.join(args.out, "single_obstacle.json")
    if not args.plots_only:
        write_atomic(path, dumps(Params(), single))
    study_survey(args, "single", ["--worlds-file", path], random_worlds=False)
    tables.append("## Single obstacle\n\n" + reproduction.single_obstacle_table(os.path.join(args.out, "single"),
                                                                                   single))
    tables.append("## Fig. 3 time labels\n\n" + reproduction.fig3_fit())
    text = "\n\n".join(tables) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
