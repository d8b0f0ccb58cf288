"""orbital-plus-study: orbital-plus beside the paper's modes: targets, ablation, group shapes, figures.

Each survey is one `orbital-survey` command (printed before it runs, so that it can be rerun alone); its
outputs go to --out/<study>/, the figures to --figures and the tables, in Markdown, to --out/tables.md and
the terminal (the README's orbital-plus tables come from here). Bad input gets one error line on stderr
and exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from experiments._cli import Parser, UsageError
from experiments._study import add_study_flags, run_study, study_survey
from orbital_jax.outputs.runs_table import write_atomic
from orbital_jax.studies import plus_study as plus


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="orbital-plus-study", description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=10000, help="worlds of the target surveys (default 10000)")
    p.add_argument("--ablation-worlds", type=int, default=2000,
                   help="worlds of the ablation surveys, paper and sparse (default 2000)")
    add_study_flags(p, "plus")
    return p


def _check(args) -> None:
    if min(args.worlds, args.ablation_worlds) < 1:
        raise UsageError("--worlds and --ablation-worlds must be at least 1")


def main(argv=None) -> int:
    return run_study("orbital-plus-study", build_parser(), argv, _check, _studies)


def _studies(args) -> str:
    targets = {f: study_survey(args, f"targets-{f}", ["--modes", plus.TARGET_MODES, *flags])
               for f, flags in plus.FAMILIES.items()}
    modes = ",".join(a + "-plus" + x for x in plus.ABLATIONS for a in ("orbital", "reactive"))
    ablation = {f: study_survey(args, f"ablation-{f}", ["--modes", modes, "--no-oracle", *flags],
                          worlds=args.ablation_worlds) for f, flags in plus.FAMILIES.items()}
    tables = ["## Targets\n\n" + plus.targets_table(targets),
              "## Ablation\n\n" + plus.ablation_table(ablation)]
    plus.figures(os.path.join(args.out, "targets-paper"), args.figures)
    text = "\n\n".join(tables + ["## One enclosing shape per group\n\n" + plus.group_shapes()]) + "\n"
    write_atomic(os.path.join(args.out, "tables.md"), text)
    return text


if __name__ == "__main__":
    sys.exit(main())
