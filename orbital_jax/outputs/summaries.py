"""summary.json: each configuration's statistics, the paired gains, and the run's settings and times."""

from __future__ import annotations

import dataclasses
import math
import platform
from typing import Sequence

import jax
import numpy as np

from orbital_jax.survey.modes import PLANNER_OF, PLUGINS, Config
from orbital_jax.survey.stats import paired_gain, summarise
from orbital_jax.worlds.worldfile import (
    params_to_json,
)

# Paper figures (§VI): every run reaches the target; orbital is 6 % faster on average, 8 % on fig. 11.
PAPER = {"success_rate": 1.0, "mean_gain": 0.06, "fig11_gain": 0.08}


def config_summaries(configs: Sequence[Config], results: dict, groups: Sequence[Sequence[int]],
                     families: Sequence) -> dict:
    """summary.json's `configs`: each configuration's mode, planner, sweep point, params and statistics
    (`stats.summarise`), and the world family (`worlds.Family`, None for a world file) of its group."""

    out = {config.name: {"mode": config.mode, "planner": config.planner, "sweep": dict(config.sweep),
                         **({"planner_source": PLUGINS[config.planner]} if config.planner in PLUGINS else {}),
                         "params": params_to_json(config.params), **summarise(results, c)}
           for c, config in enumerate(configs)}
    for group, family in zip(groups, families):
        for c in group:
            out[configs[c].name]["family"] = family and dataclasses.asdict(family)
    return out


def default_pairs(modes: dict, pairs) -> list[tuple[str, int, int]]:
    """(label, index of A, index of B) of the paired comparisons at one point (`modes`: mode -> config
    index): the `pairs` (A, B) given, labelled "A:B", or by default each orbital<suffix> mode against
    reactive<suffix>, labelled by the suffix, and each other planner's mode (not a limit-cycle one: the
    robust modes pair as orbital-robust against reactive-robust) against orbital, labelled "mode:orbital"."""
    if pairs:
        return [(f"{a}:{b}", modes[a], modes[b]) for a, b in pairs]
    found = []
    for mode, o in modes.items():
        variant = mode[len("orbital"):]
        if mode.startswith("orbital") and "reactive" + variant in modes:
            found.append((variant.strip("-"), o, modes["reactive" + variant]))
    if "orbital" in modes:
        found += [(f"{mode}:orbital", i, modes["orbital"]) for mode, i in modes.items()
                  if mode in PLANNER_OF and PLANNER_OF[mode] != "robust"]
    return found


def paired_summaries(configs: Sequence[Config], results: dict, pairs, seed: int) -> dict:
    """summary.json's `paired`: the paired time gain (`stats.paired_gain`, bootstrap seeded by `seed`) of
    every pair of `default_pairs` at every sweep point, labelled by the pair and the point."""
    by_point: dict = {}
    for c, config in enumerate(configs):
        by_point.setdefault(config.sweep, {})[config.mode] = c
    out = {}
    for point, modes in by_point.items():
        for name, a, b in default_pairs(modes, pairs):
            both = results["reached"][a] & results["reached"][b]
            label = " ".join([name] * bool(name) + [f"{k}={v:.10g}" for k, v in point]) or "all worlds"
            out[label] = {"modes": [configs[a].mode, configs[b].mode], "sweep": dict(point),
                          **paired_gain(results["time_to_target"][a], results["time_to_target"][b], both, seed=seed)}
    return out


def survey_summary(plan, options, results: dict, pairs, worlds: dict, fig11_gain, wall: float,
                   load: dict) -> dict:
    """summary.json of a survey run (`campaign`): every configuration's statistics, the paired gains
    (`pairs` given, or `default_pairs`), the fig. 11 gain, and the run: `worlds` (family or world file,
    counts, family parameters), seed, precision, layout, base params, platform, wall time, the live
    fraction of the computed slot-steps and the seconds spent compiling (`load`)."""



    return {"configs": config_summaries(plan.configs, results, plan.groups, plan.families),
            "paired": paired_summaries(plan.configs, results, pairs, plan.seed),
            "fig11_gain": fig11_gain,
            "run": {
                **worlds,
                "seed": plan.seed,
                "dtype": np.dtype(options.dtype).name,
                "chunk": options.chunk,
                "slots": options.slots,
                "min_slots": options.min_slots,
                "devices": options.devices,
                "params": params_to_json(plan.base),
                "horizon_steps": plan.num_steps,
                "jax_version": jax.__version__,
                "device": str(jax.devices()[0].device_kind),
                "backend": jax.default_backend(),
                "python": platform.python_version(),
                "wall_time_s": wall,
                "live_fraction": load["live_steps"] / max(load["slot_steps"], 1),
                "compile_s": load.get("compile_s", 0.0),  # this process's (process 0's)
                "processes": load.get("processes", jax.process_count()),
            }}


def strict_json(value):
    """`value` with its infinite or NaN numbers as the strings "inf", "-inf", "nan" (strict JSON has no
    such numbers, and the default family's overlap bound is infinite)."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value
