"""What the study commands share (orbital-reproduction, orbital-plus-study, orbital-planners-study,
orbital-robustness-study, and orbital-figures' survey pages): their common flags, running `orbital-survey`
in this process, and their main's error handling."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys

from experiments import survey
from experiments._cli import UsageError, check_out_dir
from orbital_jax.outputs.survey_folder import SurveyDataError


def add_study_flags(p: argparse.ArgumentParser, name: str) -> None:
    """The flags every study command shares: --out (default out/<name>), --figures, --no-progress and
    --plots-only."""
    p.add_argument("--out", default=f"out/{name}",
                   help=f"folder of the surveys' outputs and tables.md (default out/{name})")
    p.add_argument("--figures", default="figures",
                   help="folder of the plots (default figures; the committed ones are docs/figures)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--plots-only", action="store_true",
                   help="redraw the plots and tables from the surveys already in --out, running none")


def run_survey_quietly(argv: list[str]) -> None:
    """`orbital-survey argv` in this process, its table discarded; RuntimeError if it fails (it has said
    why on stderr)."""
    with contextlib.redirect_stdout(io.StringIO()):
        status = survey.main(argv)
    if status != 0:
        raise RuntimeError(f"orbital-survey failed with status {status}")


def study_survey(args, study: str, flags: list[str], random_worlds: bool = True,
                 worlds: int | None = None) -> dict:
    """Run `orbital-survey` with `flags` (and `worlds`, default --worlds, unless a world file gives them)
    into --out/<study>/, its table discarded; returns its summary."""
    out = os.path.join(args.out, study)
    count = args.worlds if worlds is None else worlds
    argv = ["--worlds", str(count)] * random_worlds + [*flags, "--out", out] + ["--no-progress"] * args.no_progress
    print("$ orbital-survey " + " ".join(argv), flush=True)
    if not args.plots_only:
        run_survey_quietly(argv)
    try:
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as handle:
            return json.load(handle)
    except OSError as error:
        raise UsageError(f"{out}: no survey to plot ({error.strerror}); run without --plots-only") from None
    except ValueError as error:  # not JSON
        raise UsageError(f"{out}/summary.json: not a survey summary ({error}); run without --plots-only") from None


def run_study(prog: str, parser: argparse.ArgumentParser, argv, check, studies) -> int:
    """The main of a study command (orbital-reproduction, orbital-plus-study): parse `argv`, `check(args)`
    (raises UsageError), check --out and --figures, run `studies(args)` and print the tables it returns.
    Bad input is one line on stderr and exit status 2, a failed survey 1, an interrupt 130."""

    try:
        args = parser.parse_args(argv)
        check(args)
        check_out_dir(args.out, "--out")
        check_out_dir(args.figures, "--figures")
        text = studies(args)
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    except SurveyDataError as error:  # --plots-only over surveys that are not the study's
        print(f"{prog}: error: {error}; run without --plots-only", file=sys.stderr)
        return 2
    except RuntimeError as error:  # a survey failed: it said why on stderr
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; finished surveys are kept in --out", file=sys.stderr)
        return 130
    print(text)
    return 0
