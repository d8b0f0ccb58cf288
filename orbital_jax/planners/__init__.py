"""Planners: the controllers that the shared simulator step (`simulate`) runs (the protocol: `base`).

A planner *family* is static (one compiled program per family and static shape); its variants are
traced `Params` fields (orbital and reactive, the rule ablations and the plus mechanisms inside
`orbital`; the estimation, margins and prediction of `robust`; the gains and windows of `apf` and
`dwa`). `resolve(family, params)` builds the planner a
family's configurations run with: its static part (whether the orbital-plus mechanisms are compiled in,
the dynamic window's grid capacity) follows from the params.

Families beyond the built-in three are registered (`register`): a planner of your own, loaded from
`module:attribute` or `path/to/file.py:attribute` (`load`), or published by an installed package under
the entry-point group `orbital_jax.planners` (`entry_points`); docs/planners.md.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from importlib import metadata

from orbital_jax.core.types import Params
from orbital_jax.planners import apf, dwa, orbital, robust
from orbital_jax.planners.base import Decision, Factory, Planner, Sense, nearest

__all__ = ["Decision", "Factory", "Planner", "Sense", "nearest", "FAMILIES", "ENTRY_POINTS", "register",
           "registered", "resolve", "load", "entry_points"]

FAMILIES: tuple[str, ...] = ("orbital", "robust", "apf", "dwa")  # the built-in families
_BUILTIN: dict[str, Factory] = {"orbital": orbital.resolve, "robust": robust.resolve, "apf": apf.resolve,
                                "dwa": dwa.resolve}
_REGISTERED: dict[str, Factory] = {}
ENTRY_POINTS = "orbital_jax.planners"  # the group under which an installed package names its planners


def _factory(target, name: str) -> Factory:
    """A family's factory from what a user gives: a planner class (built with no arguments), a planner
    object (every configuration runs it), or a function that builds one from the params."""
    if isinstance(target, type):
        try:
            target = target()
        except Exception as error:  # a class that needs arguments, or fails: one line, naming it
            raise ValueError(f"planner {name!r}: {target.__name__}() failed ({type(error).__name__}: {error}); "
                             "give a class that builds with no arguments, a planner object or a function "
                             "of the params") from None
    if isinstance(target, Planner):
        return lambda params: target
    if not callable(target):
        raise ValueError(f"planner {name!r}: {target!r} is not a planner (it lacks init, act or remap)")

    def build(params: Params) -> Planner:
        planner = target(params)
        if not isinstance(planner, Planner):
            raise ValueError(f"planner {name!r}: {target!r} built {planner!r}, which lacks init, act or remap")
        return planner

    return build


def register(name: str, target) -> None:
    """Make `name` a planner family run by `target` (a planner object, or a callable params -> planner);
    registering a built-in family is refused, registering a name again replaces it."""
    if name in _BUILTIN:
        raise ValueError(f"planner {name!r} is built in; choose another name")
    _REGISTERED[name] = _factory(target, name)


def registered() -> tuple[str, ...]:
    """The families registered in this process, in order of registration."""
    return tuple(_REGISTERED)


def resolve(family: str, params: Params) -> Planner:
    """The planner of `family` that configurations `params` (scalars or stacked, concrete or traced where
    the family allows) run with."""
    factory = _BUILTIN.get(family) or _REGISTERED.get(family)
    if factory is None:
        raise ValueError(f"unknown planner family {family!r}; choose from {', '.join(FAMILIES + registered())}")
    return factory(params)


def load(spec: str):
    """The object `spec` names: `module:attribute` (an importable module, e.g. on PYTHONPATH) or
    `path/to/file.py:attribute` (a file, loaded as a module of its own); `attribute` may be dotted.
    ValueError (one line) when it cannot be found."""
    where, colon, attribute = spec.rpartition(":")
    if not colon or not where or not attribute:
        raise ValueError(f"planner {spec!r}: expected module:attribute or path/to/file.py:attribute")
    if where.endswith(".py") and not os.path.isfile(where):
        raise ValueError(f"planner {spec!r}: no such file {where}")
    try:
        if where.endswith(".py"):
            name = "orbital_jax_planner_" + os.path.splitext(os.path.basename(where))[0]
            module_spec = importlib.util.spec_from_file_location(name, os.path.abspath(where))
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module  # dataclasses look their module up while the file runs
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except Exception as error:  # the user's module failed to import: say where and why, in one line
        raise ValueError(f"planner {spec!r}: cannot import {where} ({type(error).__name__}: {error})") from None
    target = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ValueError(f"planner {spec!r}: {where} has no attribute {attribute!r}")
        target = getattr(target, part)
    return target


def entry_points() -> dict[str, str]:
    """name -> `module:attribute` of the planners installed packages publish (group ENTRY_POINTS)."""
    return {point.name: point.value for point in metadata.entry_points(group=ENTRY_POINTS)}
