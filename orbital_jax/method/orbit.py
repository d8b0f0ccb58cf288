"""The orbital algorithm (Algorithm 2, fig. 6): the obstacle frame of eq. 12, the attractive and
repulsive phases that set R_c (Rule 3), and the direction of the limit cycle with its memory (Rule 2)."""

from __future__ import annotations

import jax.numpy as jnp

from orbital_jax.core.safe import safe_divide, safe_hypot
from orbital_jax.method.control import CLOCKWISE, COUNTER_CLOCKWISE


def obstacle_frame(p, centre, target):
    """Eq. 12: robot coordinates (x_O, y_O) in the frame with origin at the obstacle centre, X_O toward the
    target and Y_O by the trigonometric convention. x_O ≤ 0: attractive phase; y_O ≥ 0: clockwise."""
    # cos α, sin α of α = atan2(axis) as axis / |axis| (no trigonometric call); α = 0 when T is the centre.
    axis = target - centre
    length = safe_hypot(axis[0], axis[1])
    ca = jnp.where(length > 0, safe_divide(axis[0], length), 1.0)
    sa = safe_divide(axis[1], length)
    rel = p - centre
    return ca * rel[0] + sa * rel[1], -sa * rel[0] + ca * rel[1]


def influences_overlap(centre, r_infl, previous_centre, previous_r_infl):
    """Fig. 7's conflicting situation: the circles of influence of two obstacles overlap,
    |c_k − c_prev| < R_I,k + R_I,prev."""
    gap = centre - previous_centre
    return safe_hypot(gap[0], gap[1]) < r_infl + previous_r_infl


def direction_carries_over(same_obstacle, overlap, rule2_overlap):
    """Whether Rule 2's memory survives this period's choice of obstacle: always (Algorithm 2 lines 8–13
    read literally, the default), or with `rule2_overlap` only for the same obstacle or one whose circle of
    influence overlaps the previous one's (`influences_overlap`, the paper's rationale for Rule 2, fig. 7)."""
    return jnp.where(rule2_overlap, same_obstacle | overlap, True)


def side_of(y_o):
    """Algorithm 2 lines 8–13's fresh choice: clockwise when y_O ≥ 0, counter-clockwise when y_O < 0."""
    return jnp.where(y_o >= 0, CLOCKWISE, COUNTER_CLOCKWISE)


def limit_cycle_direction(fresh, was_avoiding, previous_direction, rule2, carried=True):
    """Algorithm 2 lines 8–13: keep the previous direction while avoidance stays active (Rule 2) and the
    cycle carries over to the new obstacle (`direction_carries_over`: always by default, even if the
    avoided obstacle changes); otherwise the `fresh` choice (`side_of(y_O)` in the paper)."""
    return jnp.where(rule2 & was_avoiding & carried, previous_direction, fresh)


def limit_cycle_radius(x_o, r_infl, same_obstacle, previous_rc, xi, params):
    """Algorithm 2 lines 1–7. Attractive phase (x_O ≤ 0): R_c = R_I − ξ, with ξ = 0 when Rule 3 is off
    (`xi` is `params.xi`, or its share with tangent orbits, see `simulate`).
    Repulsive phase: R_c grows by rc_growth·dt each period while the same obstacle is avoided. A cycle
    entered in the repulsive phase (fresh activation or a change of obstacle) restarts at the new
    obstacle's R_I − ξ even when the robot is farther out: our decision, argued in the README."""
    rc_attract = r_infl - jnp.where(params.rule3, xi, 0.0)
    rc_repulse = jnp.where(same_obstacle, previous_rc + params.rc_growth * params.dt, rc_attract)
    return jnp.where(x_o <= 0, rc_attract, rc_repulse)
