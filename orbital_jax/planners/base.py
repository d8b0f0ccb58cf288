"""What every planner shares: what the simulator senses for it (`Sense`), what it returns each period
(`Decision`), and the protocol a planner follows (`Planner`; docs/planners.md).

A planner is a small frozen dataclass (hashable: it is a static argument of the compiled programs) with
pure functions (cf. Waymax's actors over one environment step):
- `init(world, params)`: its own carried state (its *memory*, any pytree) at t = 0;
- `act(memory, sense, state, world, params)`: this period's `Decision` and its new memory. `sense` holds
  what the simulator perceives for every planner; `state` is the shared `State` (pose, t, the previous
  period's controller); `world` is the world as perceived this period (under noise, the noisy one);
- `remap(memory, world, params)`: its memory after the perceived world has changed (noise, moving
  obstacles), for what it derived from the map at `init`; most planners return `memory`.
A planner that runs on candidate lists (`survey.neighbours`; the paper's orbital planner only) is a
`ListedPlanner`: it also has `reindex(memory, mapping)`, its memory with every obstacle slot it holds
mapped by `mapping`, and `exact_on_lists`.

Every array holds one world's axes first (x/y, obstacles) and any batch axes after them: p is (2, ...),
an obstacle table (N, 3, ...), D_RO (N, ...). Write `act` with `jnp` and `jnp.where` (no Python `if` on
an array), and it runs for one world, under `vmap`, and on the survey's slots alike.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Protocol, runtime_checkable

import jax.numpy as jnp

from orbital_jax.core.types import Params, State, World
from orbital_jax.method.selection import first_index

Array = Any


class Sense(NamedTuple):
    """What the simulator perceives for every planner this period: the position p = (x, y) [m], the heading
    vector h = (cos θ, sin θ), D_RO (the distance from p to every obstacle centre [m], (N, ...)) and the
    heading θ itself [rad]; under noise (`noise`), the robot's estimates and the perceived obstacles'."""

    p: Array
    heading: Array
    d_ro: Array
    theta: Array


class Decision(NamedTuple):
    """A planner's output for one period: the command (v [m/s], w [rad/s]), whether its obstacle
    avoidance is active (`avoid`: the metrics' switches and time avoiding), and what the `Trajectory`
    records: the obstacle acted on (−1 if none), the limit-cycle direction and radius [m] (0 if none) and
    the Lyapunov function V2 (0 if none)."""

    v: Array
    w: Array
    avoid: Array
    obstacle: Array
    direction: Array
    rc: Array
    v2: Array

    @classmethod
    def command(cls, v, w, avoid=False, obstacle=-1) -> "Decision":
        """The decision of a planner without limit cycles: the command (v, w), whether it is avoiding an
        obstacle and which (−1: none); direction, R_c and V2 recorded as 0."""
        v, w = jnp.asarray(v), jnp.asarray(w)
        zero = jnp.zeros(jnp.broadcast_shapes(v.shape, w.shape), v.dtype)
        return cls(v=v + zero, w=w + zero, avoid=jnp.asarray(avoid) | jnp.zeros(zero.shape, bool),
                   obstacle=jnp.asarray(obstacle, jnp.int32) + jnp.zeros(zero.shape, jnp.int32),
                   direction=zero, rc=zero, v2=zero)


@runtime_checkable
class Planner(Protocol):
    """The protocol of the module docstring (a frozen, hashable dataclass in practice)."""

    def init(self, world: World, params: Params) -> Any: ...

    def act(self, memory: Any, sense: Sense, state: State, world: World, params: Params) -> tuple[Decision, Any]: ...

    def remap(self, memory: Any, world: World, params: Params) -> Any: ...


@runtime_checkable
class ListedPlanner(Planner, Protocol):
    """A planner the survey may run on candidate lists (`survey.neighbours`): `reindex` maps the obstacle
    slots its memory holds onto a list's view of the world and back, and `exact_on_lists` says whether its
    decisions read only the obstacles the lists keep (within a circle of influence), so that the lists
    give the full pass's results bit for bit."""

    exact_on_lists: bool

    def reindex(self, memory: Any, mapping: Callable) -> Any: ...


# How a planner family builds its planner for the configurations it runs (concrete or traced params).
Factory = Callable[[Params], Planner]


def nearest(mask, gap):
    """The obstacle slot with the smallest `gap` among those where `mask` holds (the lowest on a tie; 0
    where it holds nowhere), for each world of the batch."""
    masked = jnp.where(mask, gap, jnp.inf)
    return first_index(mask & (masked == jnp.min(masked, axis=0)))
