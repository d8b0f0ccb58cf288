"""orbital-robustness-study: success and collision of every planner against each kind of uncertainty.

One `orbital-survey` command per uncertainty (printed before it runs, so that it can be rerun alone), into
--out/<parameter>/: a `--sweep` of the noise parameter (or a `--family-sweep` of the obstacles' speed) over
the levels of `robustness.LEVELS`, every mode of --modes at every level, on the same --worlds worlds of --family (world
i and its noise drawn from the seed and i, so every level and mode sees the same worlds: common random
numbers). The robustness.curves, with 95 % Wilson bands, go to --figures/robustness_<parameter>.png, and the tables,
in Markdown, to --out/tables.md and the terminal (docs/robustness.md is made of them). Bad input gets one
error line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from experiments._cli import Parser, UsageError
from experiments._study import add_study_flags, run_study, study_survey
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.studies import robustness
from orbital_jax.survey.modes import MODES as ALL_MODES
from orbital_jax.worlds.families import FAMILIES

MODES = "orbital,reactive,orbital-plus,reactive-plus,orbital-robust,reactive-robust,apf,dwa"


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-robustness-study", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=1000, help="worlds per survey (default 1000)")
    p.add_argument("--family", default="paper", help="world family (default paper)")
    p.add_argument("--modes", default=MODES, help=f"comma-separated modes (default {MODES})")
    p.add_argument("--parameters", default=",".join(robustness.LEVELS),
                   help=f"comma-separated uncertainties to sweep, of: {', '.join(robustness.LEVELS)} "
                        "(default all)")
    p.add_argument("--no-ablation", action="store_true",
                   help="skip the ablations of orbital-plus's and orbital-robust's mechanisms under uncertainty")
    add_study_flags(p, "robustness")
    return p


def ablation(args) -> str:
    """orbital-plus and each single-mechanism ablation of it, beside orbital, at each of
    `robustness.ABLATION_LEVELS` and without uncertainty: which mechanism costs the collisions; then the
    robust planner's at each of `robustness.ROBUST_ABLATION_LEVELS`."""
    modes = robustness.ablation_modes()
    rows = {}
    for key, level in {"none": 0.0, **robustness.ABLATION_LEVELS}.items():
        if key == "none":
            flags = []
        else:
            flags = ["--family-param" if key in robustness.FAMILY_SWEPT else "--param", f"{key}={level:g}"]
        summary = study_survey(args, f"ablation-{key}", ["--family", args.family, "--modes", ",".join(modes),
                                                         *flags, "--no-oracle"])
        rows[key if key == "none" else f"{key}={level:g}"] = summary
    robust_rows = {label: study_survey(args, "ablation-robust-" + label.replace(" ", "-").replace("=", "-"),
                                       ["--family", args.family, "--modes", ",".join(robustness.ablation_modes("robust")),
                                        *flags, "--no-oracle"])
                   for label, flags in robustness.ROBUST_ABLATION_LEVELS.items()}
    return (robustness.ablation_table(rows, args.worlds, args.family) + "\n\n"
            + robustness.ablation_table(robust_rows, args.worlds, args.family, "robust"))


def _check(args) -> None:
    if args.worlds < 1:
        raise UsageError(f"--worlds must be at least 1, got {args.worlds}")
    if args.family not in FAMILIES:
        raise UsageError(f"--family {args.family!r}: choose one of {', '.join(FAMILIES)}")
    bad = [m for m in args.modes.split(",") if m not in ALL_MODES]
    if bad:
        raise UsageError(f"--modes: unknown mode {bad[0]!r}")
    bad = [k for k in args.parameters.split(",") if k not in robustness.LEVELS]
    if bad:
        raise UsageError(f"--parameters: unknown uncertainty {bad[0]!r}; "
                         f"choose from {', '.join(robustness.LEVELS)}")


def main(argv=None) -> int:
    return run_study("orbital-robustness-study", build_parser(), argv, _check, _studies)


def _studies(args) -> str:
    modes = args.modes.split(",")
    sections = []
    for key in args.parameters.split(","):
        flag = "--family-sweep" if key in robustness.FAMILY_SWEPT else "--sweep"
        # every mode is compared with orbital on the same worlds: no paired gains needed for these curves
        summary = study_survey(args, key, ["--family", args.family, "--modes", args.modes, flag,
                                           f"{key}={robustness.LEVELS[key][0]}", "--no-oracle"])
        table = robustness.curves(summary, key, modes)
        robustness.plot(table, key, os.path.join(args.figures, f"robustness_{key}.png"))
        sections.append(f"## {key}: {robustness.LEVELS[key][1]}\n\nsuccess / collision [95 % Wilson interval], "
                        f"{args.worlds} `{args.family}` worlds per cell\n\n" + robustness.table_text(table, key)
                        + "\n\n" + robustness.clearance_line(summary, key, modes)
                        + ("\n\nThe paired gain of orbital-robust over reactive-robust (time to target, both ways of "
                           "averaging):\n\n" + robustness.gain_table(summary, key)
                           if {"orbital-robust", "reactive-robust"} <= set(modes) else ""))
    if not args.no_ablation:
        sections.append(ablation(args))
    text = "\n\n".join(sections) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
