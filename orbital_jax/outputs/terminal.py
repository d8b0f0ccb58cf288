"""What the terminal shows after a survey: the table (what ran, each configuration's rates and times,
the paper's §VI numbers beside its own configurations only) and the parameters line."""

from __future__ import annotations

import dataclasses

from orbital_jax.core.types import Params
from orbital_jax.outputs.summaries import PAPER, strict_json
from orbital_jax.sim.noise import NOISE_PARAMS
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds.families import FAMILY_PARAMS, make_family
from orbital_jax.worlds.worldfile import (
    params_to_json,
)


def params_line(plan) -> str:
    """The effective base params of a plan for the terminal: every field (those the modes set left out),
    `*` on those that differ from the defaults; swept fields named."""

    mode_set = {k for c in plan.configs for k in MODES[c.mode]}
    swept = [k for k, _ in plan.configs[0].sweep]
    default = params_to_json(Params())
    cells = [f"{k}={_shown(v)}{'*' if v != default[k] else ''}"
             for k, v in params_to_json(plan.base).items() if k not in mode_set and k not in swept]
    return ("params (* not the default): " + " ".join(cells)
            + (f"; swept: {', '.join(swept)}" if swept else ""))


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _sec(x) -> str:
    return "—" if x is None else f"{x:.1f}"


def _shown(value) -> str:
    """A parameter's value as the terminal prints it."""
    if isinstance(value, (bool, str)):
        return str(value).lower()
    return "inf" if value is None else f"{value:g}"


def worlds_line(summary: dict) -> str:
    """What a survey ran on, as the terminal's first line: the world count and seed, and the family with
    every parameter (`*` on those that differ from the family's defaults, swept ones named), or the
    world file."""

    run = summary["run"]
    head = f"{run['worlds']} worlds"
    if run.get("worlds_file"):
        return f"{head} from {run['worlds_file']}, noise seed {run['seed']}"
    family = strict_json(next(iter(summary["configs"].values()))["family"])  # as summary.json holds it
    default = strict_json(dataclasses.asdict(make_family(family["name"])))
    swept = run.get("family_sweep") or {}
    cells = [f"{k}={_shown(family[k])}{'*' if family[k] != default[k] else ''}"
             for k in FAMILY_PARAMS if k not in swept]
    line = f"{head} of the {family['name']} family, seed {run['seed']}: " + " ".join(cells)
    return line + "".join(f"; swept: {k}={','.join(_shown(v) for v in values)}" for k, values in swept.items())


def paper_setting(s: dict) -> bool:
    """Whether a configuration's summary (summary.json's `configs` entry) is one the paper's §VI numbers
    speak of: the paper's orbital or reactive mode on the default `paper` family, with exact perception
    and motion (every uncertainty parameter off)."""

    family, params = s.get("family"), s.get("params", {})
    exact = all(params.get(k, 0) in (0, None) for k in NOISE_PARAMS)  # sensing_range: null is unlimited
    return (s.get("mode") in ("orbital", "reactive") and exact
            and family is not None and strict_json(family) == strict_json(dataclasses.asdict(make_family("paper"))))


def summary_table(summary: dict) -> str:
    """The terminal table: what ran on which worlds (`worlds_line`, when the summary says: summary.json's
    `run`), one line per configuration, then the paired comparisons; the paper's numbers beside the
    paper's configurations only (`paper_setting`)."""
    configs = summary["configs"]
    lines = ([worlds_line(summary)] if "run" in summary else []) + [
             f"{'config':<28} {'worlds':>6} {'success':>8} {'reach':>8} {'collide':>8} {'at fault':>8} {'timeout':>8} "
             f"{'T mean':>7} {'T med':>7} {'T p95':>7} {'path':>6} {'min clr':>7} {'pass.':>7} {'on pass.':>8} "
             f"{'SPL':>5}"]
    for name, s in configs.items():
        spl = "—" if s.get("spl") is None else f"{s['spl']:.3f}"
        lines.append(
            f"{name:<28} {s['worlds']:>6} {_pct(s['success_rate']):>8} {_pct(s['reach_rate']):>8} "
            f"{_pct(s['collision_rate']):>8} {_pct(s.get('collision_at_fault_rate')):>8} "
            f"{_pct(s['timeout_rate']):>8} {_sec(s['time_to_target_mean']):>7} "
            f"{_sec(s['time_to_target_median']):>7} {_sec(s['time_to_target_p95']):>7} "
            f"{s['path_length_mean']:>6.1f} {s['min_clearance']:>7.2f} {_pct(s.get('passable_rate')):>7} "
            f"{_pct(s.get('success_rate_passable')):>8} {spl:>5}"
        )
        f = s["failures"]
        if sum(f.values()):
            lines.append(f"{'':<28} failures: {f['collision']} collision, {f['oscillation']} oscillation, "
                         f"{f['trapped']} trapped")
    paper_configs = [name for name, s in configs.items() if paper_setting(s)]
    if paper_configs:
        lines.append(f"paper (§VI), beside {' and '.join(paper_configs)}: success {_pct(PAPER['success_rate'])} "
                     "in every run")
    by_mode = {(s.get("mode"), tuple(sorted(s.get("sweep", {}).items()))): s for s in configs.values()}
    for name, p in summary.get("paired", {}).items():
        first, second = p.get("modes", ("orbital", "reactive"))
        point = tuple(sorted(p.get("sweep", {}).items()))
        # The paper's 6 % compares its orbital and reactive activations on its worlds: beside that pair only.
        paper_pair = (first, second) == ("orbital", "reactive") and all(
            paper_setting(by_mode.get((m, point), {})) for m in (first, second))
        if first.startswith("orbital") and second == "reactive" + first[len("orbital"):]:
            first, second = "orbital", "reactive"  # the activation rules, as the paper names them
        ci, cm = p["ci95"], p.get("gain_of_means_ci95")
        ours = "—" if p["mean_gain"] is None else (
            f"mean of gains {_pct(p['mean_gain'])} [95 % CI {_pct(ci[0])}, {_pct(ci[1])}], gain of mean times "
            f"{_pct(p.get('gain_of_means'))} [{_pct(cm and cm[0])}, {_pct(cm and cm[1])}] on "
            f"{p['worlds_both_reached']} worlds, {first} faster in {_pct(p['orbital_faster'])}")
        paper = f"; paper {_pct(PAPER['mean_gain'])}" if paper_pair else ""
        lines.append(f"time gain {first} vs {second} ({name}): ours {ours}{paper}")
    if summary.get("fig11_gain") is not None:
        paper = f"; paper {_pct(PAPER['fig11_gain'])}" if "orbital" in paper_configs else ""
        lines.append(f"time gain on the fig. 11 world: ours {_pct(summary['fig11_gain'])}{paper}")
    return "\n".join(lines)
