"""orbital-figures: the paper's figures (3, 5–11) and the survey plots, as PNG files.

Every trajectory is a `rollout(..., record=True)`; all scenario runs go through one compiled batch
(orbital_jax.plotting.simulate). Without --survey a small survey (300 paper worlds, 32 with --quick) is
run into a temporary folder with experiments.survey and plotted. Writes into figures/ under the current
working directory unless --out is given (regenerate the committed gallery explicitly, from the repository
root: `orbital-figures --out docs/figures`). With --animate NAME (a scenario) or --worlds-file F --world I
it writes instead an animated GIF of that run under each of --modes, side by side
(orbital_jax.animation). Prints each written path. Bad input gets one error line on stderr and exit
status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

from experiments._cli import Parser, UsageError
from experiments._study import run_survey_quietly
from orbital_jax import Params
from orbital_jax.campaign import compile_cache
from orbital_jax.outputs import survey_folder
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import scenarios, worldfile


def build_parser() -> argparse.ArgumentParser:
    named = ", ".join([*scenarios.SCENARIOS, *scenarios.TRAPS])
    p = Parser(prog="orbital-figures", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="figures",
                   help="output folder (default figures, under the current working directory; "
                        "the committed gallery is docs/figures)")
    p.add_argument("--survey", metavar="DIR",
                   help="plot this survey folder (summary.json, runs.csv, failures.json) instead of running one")
    p.add_argument("--quick", action="store_true", help="reduced sizes (32 survey worlds, coarser fields)")
    p.add_argument("--survey-worlds", type=int, default=None,
                   help="worlds of the survey run when --survey is not given (default 300, 32 with --quick)")
    p.add_argument("--animate", metavar="NAME",
                   help=f"instead of the figures, an animated GIF of the run in scenario NAME ({named}) into "
                        "--out/animation_NAME.gif (default none)")
    p.add_argument("--worlds-file", metavar="FILE",
                   help="with --world: animate world I of this world file instead of a scenario (default none)")
    p.add_argument("--world", type=int, metavar="I", help="the index of the world in --worlds-file (default none)")
    p.add_argument("--modes", default="orbital",
                   help="comma-separated modes of the animation, side by side (default orbital)")
    p.add_argument("--frames", type=int, default=200, metavar="N",  # animation.MAX_FRAMES
                   help="at most N frames in the animation: a longer run is drawn every k-th period, and its "
                        "last (default 200)")
    return p


def _check_out(out: str) -> None:
    if os.path.exists(out) and not os.path.isdir(out):
        raise UsageError(f"--out {out}: exists and is not a folder")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as error:
        raise UsageError(f"--out {out}: cannot create ({error.strerror})") from None
    if not os.access(out, os.W_OK):
        raise UsageError(f"--out {out}: not writable")


def _animated_scene(args):
    """(name, world, base params) of --animate or --worlds-file/--world, None for the figures; the modes
    are checked too. Bad input is a UsageError (or a WorldFileError, a ValueError)."""

    if args.world is not None and not args.worlds_file or args.worlds_file and args.world is None:
        raise UsageError("--worlds-file and --world go together")
    if args.animate and args.worlds_file:
        raise UsageError("--animate NAME or --worlds-file F --world I, not both")
    if args.frames < 2:
        raise UsageError(f"--frames must be at least 2, got {args.frames}")
    bad = [m for m in args.modes.split(",") if m not in MODES]
    if bad:
        raise UsageError(f"--modes: unknown mode {bad[0]!r}")
    if args.worlds_file:
        base, worlds = worldfile.loads(worldfile.read(args.worlds_file), source=args.worlds_file)
        if not 0 <= args.world < len(worlds):
            raise UsageError(f"--world {args.world}: {args.worlds_file} has worlds 0 to {len(worlds) - 1}")
        return f"world{args.world}", worlds[args.world], base
    if args.animate is None:
        return None
    named = {**scenarios.SCENARIOS, **scenarios.TRAPS}
    if args.animate not in named:
        raise UsageError(f"--animate {args.animate}: no such scenario; choose from {', '.join(named)}")
    return args.animate, named[args.animate](Params()), Params()


def _run_survey(folder: str, worlds: int) -> None:
    """A small paper-family survey (orbital vs reactive) into `folder`, its table discarded."""
    run_survey_quietly(["--worlds", str(worlds), "--chunk", str(worlds), "--out", folder, "--no-progress"])


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if args.survey_worlds is not None and args.survey_worlds < 1:
            raise UsageError(f"--survey-worlds must be at least 1, got {args.survey_worlds}")
        from orbital_jax.viz import paper_figures, plotting, survey_plots

        compile_cache.enable()
        data = survey_folder.load_survey(args.survey) if args.survey else None
        scene = _animated_scene(args)
        _check_out(args.out)
    except (UsageError, ValueError) as error:  # SurveyDataError is a ValueError
        print(f"orbital-figures: error: {error}", file=sys.stderr)
        return 2
    if scene is not None:
        from orbital_jax.viz.animation import animate_modes

        name, world, base = scene
        print(animate_modes(world, base, args.modes.split(","), os.path.join(args.out, f"animation_{name}.gif"),
                            args.frames), flush=True)
        return 0

    dpi = plotting.DPI
    if args.quick:
        plotting.DPI = 80  # smaller files, still several hundred pixels a side
    try:
        for path in paper_figures.save_all(args.out, args.quick):
            print(path, flush=True)
        if data is not None:
            paths = survey_plots.survey_plots(args.survey, dest=args.out)
        else:
            worlds = args.survey_worlds or (32 if args.quick else 300)
            with tempfile.TemporaryDirectory(prefix="orbital-figures-") as folder:
                _run_survey(folder, worlds)
                paths = survey_plots.survey_plots(folder, dest=args.out)
    finally:
        plotting.DPI = dpi
    for path in paths:
        print(path, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
