"""The survey's modes and configurations: each mode a named configuration (`Params` overrides on top of
a run's base params) and the planner family that runs it (`planners`); the modes of planners registered
by their users (`add_planner`, `orbital-survey --planner`, the entry-point group `orbital_jax.planners`:
docs/planners.md); and a survey's configurations, every mode at every sweep point (`make_configs`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Mapping, Sequence

import numpy as np

from orbital_jax import planners
from orbital_jax.core.types import (
    FLAG_NAMES,
    PARAM_NAMES,
    PLUS_MECHANISMS,
    ROBUST_MECHANISMS,
    Params,
    num_steps_for,
)

# The plus modes turn every mechanism of orbital-plus on; the robust modes those of the robust planner too.
PLUS = {name: True for name in PLUS_MECHANISMS}
ROBUST = {**PLUS, **{name: True for name in ROBUST_MECHANISMS}}

# The parameters of PythonRobotics' dynamic_window_approach.py (its `Config`): max speed 1.0 m/s, min
# −0.5 m/s, max yaw rate 40°/s, max acceleration 0.2 m/s², max yaw acceleration 40°/s², resolutions
# 0.01 m/s and 0.1°/s, period and prediction step 0.1 s, horizon 3.0 s, cost gains 0.15 / 1.0 / 1.0, the
# stuck-escape threshold 0.001 m/s. Its robot radius (1.0 m) is not taken: the robot is the world's.
PYTHONROBOTICS: dict[str, float] = {
    "v_max": 1.0, "dwa_v_min": -0.5, "w_max": math.radians(40.0), "dwa_accel": 0.2,
    "dwa_yaw_accel": math.radians(40.0), "dwa_v_resolution": 0.01, "dwa_w_resolution": math.radians(0.1),
    "dt": 0.1, "dwa_step": 0.1, "dwa_horizon": 3.0, "dwa_heading_gain": 0.15, "dwa_speed_gain": 1.0,
    "dwa_clearance_gain": 1.0, "dwa_stuck_speed": 0.001,
}

MODES: dict[str, dict] = {
    "orbital": {"orbital": True},
    "reactive": {"orbital": False},
    "orbital-no-rule2": {"orbital": True, "rule2": False},
    "orbital-no-rule3": {"orbital": True, "rule3": False},
    "reactive-no-rule2": {"orbital": False, "rule2": False},
    "reactive-no-rule3": {"orbital": False, "rule3": False},
    "orbital-rule1-centre": {"orbital": True, "rule1_edge": False},
    "orbital-rule2-overlap": {"orbital": True, "rule2": True, "rule2_overlap": True},
    "reactive-rule2-overlap": {"orbital": False, "rule2": True, "rule2_overlap": True},
    "orbital-free-attraction": {"orbital": True, "attraction_saturated": False},
    "reactive-free-attraction": {"orbital": False, "attraction_saturated": False},
    "orbital-constant-avoidance": {"orbital": True, "avoidance_constant_speed": True},
    "reactive-constant-avoidance": {"orbital": False, "avoidance_constant_speed": True},
    "orbital-plus": {"orbital": True, **PLUS},
    "reactive-plus": {"orbital": False, **PLUS},
    # The ablations of orbital-plus: one mechanism off in turn (paired with the same reactive-plus one).
    **{f"{activation}-plus-no-{name.replace('_', '-')}": {"orbital": activation == "orbital", **PLUS, name: False}
       for name in PLUS_MECHANISMS for activation in ("orbital", "reactive")},
    # The robust planner (`planners.robust`) and its ablations: one of its mechanisms off in turn.
    "orbital-robust": {"orbital": True, **ROBUST},
    "reactive-robust": {"orbital": False, **ROBUST},
    **{f"{activation}-robust-no-{name.replace('_', '-')}": {"orbital": activation == "orbital", **ROBUST, name: False}
       for name in ROBUST_MECHANISMS for activation in ("orbital", "reactive")},
    # The classic planners beside the limit cycles (`planners.apf`, `planners.dwa`).
    "apf": {},
    "dwa": {},
    "dwa-pythonrobotics": PYTHONROBOTICS,
}

# The planner family of each mode (`planners.FAMILIES`, or a registered one); the modes not listed are the
# orbital planner's.
PLANNER_OF: dict[str, str] = {"apf": "apf", "dwa": "dwa", "dwa-pythonrobotics": "dwa",
                              **{mode: "robust" for mode in MODES if "-robust" in mode}}

# name -> where its planner came from (`module:attribute`), for each mode `add_planner` made.
PLUGINS: dict[str, str] = {}


def planner_of(mode: str) -> str:
    """The planner family that runs `mode` (`PLANNER_OF`, else the orbital planner)."""
    return PLANNER_OF.get(mode, "orbital")


def add_planner(name: str, spec: str) -> None:
    """Make `name` a mode (and a planner family) run by the planner `spec` names (`planners.load`:
    `module:attribute` or `path/to/file.py:attribute`); ValueError (one line) if the name is taken or the
    planner cannot be loaded. The same name and spec again is a no-op."""

    if PLUGINS.get(name) == spec:
        return
    if not name or "," in name or name in MODES:
        raise ValueError(f"--planner {name}={spec}: {name!r} is {'a mode already' if name in MODES else 'not a mode name'}")
    planners.register(name, planners.load(spec))
    MODES[name] = {}
    PLANNER_OF[name] = name
    PLUGINS[name] = spec


def parse_planner(text: str) -> tuple[str, str]:
    """(mode name, source) of `[NAME=]SOURCE` (orbital-survey --planner): NAME defaults to the source's attribute
    (its last dotted part)."""
    name, equals, spec = text.partition("=")
    if not equals:
        name, spec = text.rpartition(":")[2].rpartition(".")[2], text
    return name.strip(), spec.strip()


def installed_planner(mode: str) -> bool:
    """Make `mode` a mode from the planners installed packages publish (`planners.entry_points`), if one
    of them has that name; whether it is a mode now."""

    if mode in MODES:
        return True
    spec = planners.entry_points().get(mode)
    if spec is None:
        return False
    add_planner(mode, spec)
    return True


# Params fields read when a world is built rather than while it runs: the default target radius of a world
# that gives none, and the robot radius and margin with which the families keep the start and the target
# outside every circle of influence (and world files check that no obstacle holds them). Configurations that
# differ in them run on worlds built with their own values (`world_groups`).
WORLD_PARAMS: tuple[str, ...] = ("robot_radius", "margin", "target_radius")


@dataclasses.dataclass(frozen=True)
class Config:
    """One evaluated configuration: a mode name, the sweep values of its grid point, its Params and its
    planner family (`PLANNER_OF`)."""

    mode: str
    sweep: tuple[tuple[str, float], ...]
    params: Params
    planner: str = "orbital"

    @property
    def name(self) -> str:
        """The mode and its sweep values, as the survey's tables label it: `orbital dt=0.05`."""
        return self.mode + "".join(f" {k}={v:.10g}" for k, v in self.sweep)


def make_configs(base: Params, modes: Sequence[str], sweep: Mapping[str, Sequence[float]] = {}) -> list[Config]:
    """Every mode at every point of the sweep grid (the product of the sweep values). A sweep key that a
    mode sets (e.g. `orbital`), a repeated mode or a repeated sweep value is an error: it would give
    configurations that are not what their names say, or two of the same name."""
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise ValueError(f"unknown mode {unknown[0]!r}; choose from {', '.join(MODES)}")
    if not modes:
        raise ValueError("no mode given")
    repeated = [m for m in set(modes) if list(modes).count(m) > 1]
    if repeated:
        raise ValueError(f"mode {repeated[0]!r} is given twice")
    bad = [k for k in sweep if k not in PARAM_NAMES]
    if bad:
        raise ValueError(f"unknown parameter {bad[0]!r} in --sweep")
    for key, values in sweep.items():
        setters = [m for m in modes if key in MODES[m]]
        if setters:
            raise ValueError(f"--sweep {key}: the mode {setters[0]!r} sets it; sweep other fields, or pick modes")
        if len(set(values)) < len(values) or not len(values):
            raise ValueError(f"--sweep {key}: needs distinct values, got {', '.join(map(str, values))}")
    keys = list(sweep)
    configs = []
    for values in itertools.product(*(sweep[k] for k in keys)):
        point = tuple(zip(keys, values))
        for mode in modes:
            configs.append(Config(mode, point, base.replace(**dict(point), **MODES[mode]),
                                  planner_of(mode)))
    return configs


def world_groups(configs: Sequence[Config]) -> list[list[int]]:
    """The configurations' indices grouped by their `WORLD_PARAMS` values (groups in order of first
    appearance): each group runs on worlds built with its own values, as a run with those values as its
    base params would. Without a sweep over one of them there is a single group."""
    groups: dict[tuple, list[int]] = {}
    for c, config in enumerate(configs):
        groups.setdefault(tuple(float(getattr(config.params, k)) for k in WORLD_PARAMS), []).append(c)
    return list(groups.values())


def horizon(configs: Sequence[Config]) -> int:
    """The static number of periods that lets every configuration run to its own t_max at its own dt."""
    return num_steps_for(stack_params(configs, np.float64))


def stack_params(configs: Sequence[Config], dtype) -> Params:
    """The configurations as one Params pytree with a leading axis (flags bool, the rest `dtype`)."""
    columns = {}
    for name in PARAM_NAMES:
        values = [getattr(c.params, name) for c in configs]
        columns[name] = np.asarray(values, dtype=bool if name in FLAG_NAMES else dtype)
    return Params(**columns)
