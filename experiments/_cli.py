"""What the command-line front ends share: bad input is one error line and exit status 2; the study
commands' surveys."""

from __future__ import annotations

import argparse
import json
import os
import sys


class UsageError(Exception):
    """A bad flag or input: reported as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of argparse's usage block
        raise UsageError(message)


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


def check_out_dir(out: str, flag: str = "--out") -> None:
    """Check, before any work and without leaving anything behind, that `out` is (or can be made) a
    folder this process can write into: every existing part of the path is a folder, and a probe file can
    be created in the deepest existing one (a permission check alone would pass for root)."""
    import tempfile

    path = os.path.abspath(out)
    existing = path
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        what = "exists and is not a folder" if existing == path else f"{existing} is not a folder"
        raise UsageError(f"{flag} {out}: {what}")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise UsageError(f"{flag} {out}: cannot write into {existing} ({error.strerror})") from None


def run_survey_quietly(argv: list[str]) -> None:
    """`orbital-survey argv` in this process, its table discarded; RuntimeError if it fails (it has said
    why on stderr)."""
    import contextlib
    import io

    from experiments import survey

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
    from orbital_jax.outputs.report import SurveyDataError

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
