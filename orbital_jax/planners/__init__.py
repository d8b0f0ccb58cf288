"""Planners: the controllers that the shared simulator step (`simulate`) runs.

A planner is a small frozen dataclass (hashable: it is a static argument of the compiled programs) with
two pure functions (cf. Waymax's actors over one environment step):
- `init(world, params)`: its own carried state (its *memory*) at t = 0;
- `act(memory, sense, state, world, params)`: this period's `Decision` (v, w before integration, and what
  the trajectory records) and its new memory. `sense` holds what the simulator perceives for every
  planner (`Sense`); `state` is the shared `State` (pose, t, the previous period's controller).

The perception of the obstacles' distances, the clearance and collision check, the unicycle, the
running metrics and the finish logic are the simulator's, shared by every planner. A planner *family*
is static (one compiled program per family and static shape); its variants are traced `Params` fields
(orbital and reactive, the rule ablations and the plus mechanisms inside `orbital`; the gains and
windows of `apf` and `dwa`). `resolve(family, params)` builds the planner a family's configurations
run with: its static part (whether the orbital-plus mechanisms are compiled in, the dynamic window's
grid capacity) follows from the params.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from ..selection import first_index
from ..types import Params

Array = Any


class Sense(NamedTuple):
    """What the simulator perceives for every planner this period: the position p = (x, y), the heading
    vector h = (cos θ, sin θ), D_RO (the distance from p to every obstacle centre, (N, ...)) and the
    heading θ itself; under noise (`noise`), the robot's estimates and the perceived obstacles'."""

    p: Array
    heading: Array
    d_ro: Array
    theta: Array


class Decision(NamedTuple):
    """A planner's output for one period: the command (v [m/s], w [rad/s]), whether its obstacle
    avoidance is active (`avoid`: the metrics' switches and time avoiding), and what the `Trajectory`
    records: the obstacle acted on (−1 if none), the limit-cycle direction and radius (0 if none) and the
    Lyapunov function V2 (0 if none)."""

    v: Array
    w: Array
    avoid: Array
    obstacle: Array
    direction: Array
    rc: Array
    v2: Array


def nearest(mask, gap):
    """The obstacle slot with the smallest `gap` among those where `mask` holds (the lowest on a tie; 0
    where it holds nowhere), for each world of the batch."""
    masked = jnp.where(mask, gap, jnp.inf)
    return first_index(mask & (masked == jnp.min(masked, axis=0)))


FAMILIES: tuple[str, ...] = ("orbital", "apf", "dwa")


def resolve(family: str, params: Params):
    """The planner of `family` that configurations `params` (scalars or stacked, concrete or traced where
    the family allows) run with."""
    from . import apf, dwa, orbital

    builders = {"orbital": orbital.resolve, "apf": apf.resolve, "dwa": dwa.resolve}
    if family not in builders:
        raise ValueError(f"unknown planner family {family!r}; choose from {', '.join(FAMILIES)}")
    return builders[family](params)
