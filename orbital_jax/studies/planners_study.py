"""The planners study's table (orbital-planners-study): the limit cycles beside the potential field and the
dynamic windows on every family, their time-outs split into runs that end at rest and the others."""

from __future__ import annotations

import csv
import os

import jax
import numpy as np

from orbital_jax.core.types import Params
from orbital_jax.outputs.survey_folder import SurveyDataError
from orbital_jax.studies.cells import ci, pct, spl
from orbital_jax.survey.modes import MODES as ALL_MODES
from orbital_jax.survey.modes import planner_of
from orbital_jax.worlds import families as worlds

MODES = "orbital,reactive,orbital-plus,apf,dwa"


FAMILIES = ("paper", "sparse", "dense", "u-trap")


AT_REST = 1e-3  # m/s: a time-out whose speed stays below this over its last REST_WINDOW seconds is at rest


REST_WINDOW = 10.0  # s


def _rows(folder: str) -> list[dict]:
    try:
        with open(os.path.join(folder, "runs.csv"), encoding="utf-8") as handle:
            return list(csv.DictReader(handle))
    except OSError as error:
        raise SurveyDataError(f"{folder}: no runs.csv ({error.strerror})") from None


def at_rest(folder: str, family: str, mode: str = "apf") -> tuple[int, int]:
    """(time-outs of `mode` in the survey in `folder`, those that end at rest: `ends_at_rest` of each
    replayed on its world)."""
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
    from orbital_jax.viz import plotting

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
                raise SurveyDataError(f"{family}: the survey in --out has no mode {mode!r}")
            timeouts = pct(c["timeout_rate"])
            count, resting = rest.get((family, mode), (0, 0))
            if count:
                timeouts += f" ({resting} of {count})"
            pair = s["paired"].get(f"{mode}:orbital", {})
            mean_time = "—" if c["time_to_target_mean"] is None else f"{c['time_to_target_mean']:.1f}"
            lines.append(f"| {family} | {mode} | {c['worlds']} | {pct(c['success_rate'])} "
                         f"({pct(c.get('success_rate_passable'))}) "
                         f"| {pct(c['collision_rate'])} | {timeouts} | {mean_time} | {spl(c)} | "
                         f"{ci(pair, 'mean_gain', 'ci95')} |")
    return "\n".join(lines)
