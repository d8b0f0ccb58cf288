"""The paper's planner (docs/method.md, steps 1–9): Algorithm 1, Rule 1, Algorithm 2 with eq. 12 and
Rules 2–3, the attraction and avoidance laws, saturation; and, compiled in with the static `extended`,
the orbital-plus mechanisms (`orbital_jax.method.plus_mechanisms`, docs/method.md "Beyond the paper").

Orbital and reactive activation, the rule ablations and the plus mechanisms are traced flags of
`Params`: one program serves them all. Without `extended` the plus switches are not traced in at all,
so the paper's modes pay nothing for them (about a quarter of an extended period, docs/benchmarks.md).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax.core.safe import safe_divide
from orbital_jax.core.types import PLUS_MECHANISMS, Geometry, Params, State, World
from orbital_jax.method import control, perception, selection
from orbital_jax.method import orbit as orbital
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.planners.base import Decision, Sense


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Memory:
    """What the orbital planner carries between periods (beyond the shared `State.avoiding`)."""

    obstacle: jax.Array  # int32, obstacle avoided in the previous period, −1 if none
    direction: jax.Array  # +1 clockwise, −1 counter-clockwise, 0 if none
    rc: jax.Array  # limit-cycle radius of the previous period [m], 0 if none
    # The world's groups and tangent-orbit margins (`method.plus_mechanisms.geometry`), None if not extended: an (N, ...)
    # placeholder would be selected and carried every period for nothing.
    geometry: Geometry | None


@dataclasses.dataclass(frozen=True)
class Orbital:
    """The orbital planner; `extended` (static) compiles the orbital-plus mechanisms in."""

    extended: bool = False

    def init(self, world: World, params: Params) -> Memory:
        zero = jnp.zeros(jnp.shape(world.heading), jnp.result_type(world.start))
        return Memory(obstacle=jnp.zeros(jnp.shape(zero), jnp.int32) - 1, direction=zero, rc=zero,
                      geometry=plus.geometry(world, params) if self.extended else None)

    def remap(self, memory: Memory, world: World, params: Params) -> Memory:
        """The groups and tangent-orbit margins of the world as perceived now (extended only)."""
        if not self.extended or memory.geometry is None:  # a paper memory: no mechanism reads its geometry
            return memory
        return dataclasses.replace(memory, geometry=plus.geometry(world, params))

    @property
    def exact_on_lists(self) -> bool:
        """The paper's planner reads only the obstacles whose circle of influence holds the robot; the
        orbital-plus mechanisms read the groups of the whole map (`survey.neighbours`)."""
        return not self.extended

    def reindex(self, memory: Memory, mapping) -> Memory:
        """The memory with its obstacle slot mapped by `mapping` (onto a candidate list's view of the
        world and back, `neighbours`; −1, none, stays −1)."""
        return dataclasses.replace(memory, obstacle=mapping(memory.obstacle))

    def act(self, memory: Memory, sense: Sense, state: State, world: World, params: Params):
        """docs/method.md steps 2–9: the obstacle to avoid, its limit cycle and the command."""
        extended, geometry, p, heading = self.extended, memory.geometry, sense.p, sense.heading
        if extended and geometry is None:  # a paper planner's memory (its params, concrete at t = 0,
            geometry = plus.no_geometry(world, params)  # switched every mechanism off: none reads it)

        def switch(flag, plus_value, paper_value):
            """`plus_value()` where the mechanism `flag` is on, `paper_value` elsewhere (and when not extended)."""
            return jnp.where(flag, plus_value(), paper_value) if extended else paper_value

        margin = switch(params.tangent_orbits, lambda: geometry.margin, params.margin)
        d_ro, d_to, d_pro, d_seg, r_infl = perception.perceive(p, world, params, margin)
        candidates = selection.constrained(d_ro, d_seg, r_infl, world.valid, params.orbital)
        # Tangent orbits scale Rule 3's offset ξ with each obstacle's margin, so that a narrowed orbit
        # R_c = R_I − ξ stays outside R_R + R_O, and Rule 1 ranks by the distance to that orbit.
        xi = switch(params.tangent_orbits, lambda: params.xi * safe_divide(margin, params.margin), params.xi)
        edge = switch(params.tangent_orbits, lambda: r_infl - xi, r_infl)
        k, avoid = selection.rule1(candidates, d_ro - jnp.where(params.rule1_edge, edge, 0.0), d_pro, d_to)
        centre, r_infl_k = selection.pick(world.obstacles[:, :2], k), selection.pick(r_infl, k)

        x_o, y_o = orbital.obstacle_frame(p, centre, world.target)
        same_obstacle = state.avoiding & (memory.obstacle == k)
        previous = jnp.maximum(memory.obstacle, 0)  # −1 (none) reads slot 0: only used while avoiding
        # An obstacle the robot no longer perceives (out of its sensing range) overlaps nothing it sees.
        overlap = orbital.influences_overlap(centre, r_infl_k, selection.pick(world.obstacles[:, :2], previous),
                                             selection.pick(r_infl, previous)) & selection.pick(world.valid, previous)
        carried = switch(params.group_rule2,
                         lambda: selection.pick(geometry.group, k) == selection.pick(geometry.group, previous),
                         orbital.direction_carries_over(same_obstacle, overlap, params.rule2_overlap))
        side = orbital.side_of(y_o)
        fresh = switch(params.lookahead, lambda: plus.lookahead_direction(p, world, geometry, k, params, side), side)
        direction = orbital.limit_cycle_direction(fresh, state.avoiding, memory.direction, params.rule2, carried)
        xi_k = selection.pick(xi, k) if extended else params.xi
        if extended:
            # The group's phase: past k (x_O > 0), the cycle opens only once no other member of its group
            # that the robot has not passed yet constrains the way to the target; until then the robot
            # stays on the orbit (attractive phase).
            blocked = jnp.any(plus.members(world, geometry, k, exclude_k=True) & (d_seg <= r_infl)
                              & plus.not_passed(p, world), axis=0)
            x_o = switch(params.group_phase & blocked, lambda: jnp.minimum(x_o, 0.0), x_o)
        rc = orbital.limit_cycle_radius(x_o, r_infl_k, same_obstacle, memory.rc, xi_k, params)

        # Safe tracking: a dead-beat heading loop (K_p dt ≤ 1 cannot overshoot the limit cycle's heading).
        k_p = switch(params.safe_tracking, lambda: jnp.minimum(params.k_p, 1.0 / params.dt), params.k_p)
        v_av, w_av, theta_e = control.avoidance_law(p - centre, heading, rc, direction, params, k_p)
        if extended:
            w_tangent, theta_e_tangent = control.tangent_approach(p - centre, heading, rc, direction, params, k_p)
            approach = params.tangent_approach & (selection.pick(d_ro, k) > rc)
            w_av, theta_e = jnp.where(approach, w_tangent, w_av), jnp.where(approach, theta_e_tangent, theta_e)
        v_at, w_at, _ = control.attraction_law(p, heading, world.target, params)
        # Step 9: the free attraction has no v bound; the constant-speed avoidance (and safe tracking, whose
        # speed bound keeps the obstacles out) clips v and w separately.
        v_max = jnp.where(avoid | params.attraction_saturated, params.v_max, jnp.inf)
        separately = switch(params.safe_tracking, lambda: True, params.avoidance_constant_speed)
        keep_ratio = jnp.logical_not(avoid & separately)
        v, w = control.saturate(jnp.where(avoid, v_av, v_at), jnp.where(avoid, w_av, w_at), v_max, params.w_max,
                                keep_ratio)
        if extended:
            v_safe, w_safe = plus.safe_speed(v, w, p, heading, jnp.where(avoid, direction, 0.0), world, params)
            v, w = jnp.where(params.safe_tracking, v_safe, v), jnp.where(params.safe_tracking, w_safe, w)

        zero = jnp.zeros_like(rc)
        new = Memory(obstacle=jnp.where(avoid, k, -1), direction=jnp.where(avoid, direction, zero),
                     rc=jnp.where(avoid, rc, zero), geometry=memory.geometry)
        decision = Decision(v=v, w=w, avoid=avoid, obstacle=new.obstacle, direction=new.direction, rc=new.rc,
                            v2=jnp.where(avoid, 0.5 * theta_e * theta_e, zero))
        return decision, new


def uses_plus(params: Params) -> bool:
    """Whether `params` may switch an orbital-plus mechanism on: True if one of those switches is on in
    some configuration, or is a tracer (not known before the run)."""
    leaves = [getattr(params, name) for name in PLUS_MECHANISMS]
    return any(isinstance(x, jax.core.Tracer) or bool(np.any(np.asarray(x))) for x in leaves)


def resolve(params: Params, extended: bool | None = None) -> Orbital:
    """The orbital planner for `params`: `extended` (default `uses_plus(params)`); False for params known
    to switch a mechanism on is refused (the mechanism would silently be left out)."""
    if extended is None:
        return Orbital(uses_plus(params))
    traced = any(isinstance(getattr(params, name), jax.core.Tracer) for name in PLUS_MECHANISMS)
    if not extended and uses_plus(params) and not traced:
        raise ValueError("extended=False would leave out the orbital-plus mechanisms these params switch on")
    return Orbital(extended)
