"""The paper's figure worlds as named constructors.

All coordinates are APPROXIMATIONS: the paper's figures survive only as garbled text (axis ticks and time
labels), so positions were read off as well as the text allows (axis ranges, label positions) and the
obstacle radius is the author's 0.8 m. Each docstring says what was read and what was chosen.
"""

from __future__ import annotations

from orbital_jax.core.types import Params, World, make_world

_R = 0.8  # obstacle radius of the author's course code


def fig3(params: Params = Params()) -> World:
    """Fig. 3: one world crossed with reactive (a) and orbital (b) activation. Axes x 0–15, y 15–25; the
    robot starts on the left near y ≈ 20.5, the target is on the right near y ≈ 21.5 and both paths rise
    to y ≈ 23 on the way. Two obstacles are chosen (their number is not legible): the orbital robot goes
    over both in one smooth avoidance, the reactive one threads between them. Of the 54 two-obstacle
    layouts we tried around this reading, orbital was faster in 16; this is the one closest to the
    figure's paths, not a typical case (the survey gives the typical one)."""
    return make_world([1.0, 20.5], [14.0, 21.5], [[6.0, 20.8, _R], [9.0, 22.6, _R]], params=params)


def fig7(params: Params = Params()) -> World:
    """Fig. 7: two overlapping obstacles between the robot and the target (axes x 9–20, y 16–24).
    Without Rule 2 the robot, switching between them, flips its direction and is caught in the notch
    between the two; with Rule 2 it keeps its direction and goes round both."""
    return make_world([9.0, 19.7], [19.0, 20.0], [[14.0, 20.7, _R], [14.0, 19.3, _R]], params=params)


def fig8(params: Params = Params()) -> World:
    """Fig. 8: obstacles in a U opening toward the robot (axes x 4–20, y 15–25): five make the bottom of
    the U across the way at x = 16, one more on each arm at x = 14.4; the robot starts on the left, the
    target lies beyond the bottom. The paper's U has nine obstacles (two per arm, as the labels suggest);
    a nine-obstacle U with arms 3.2 m deep traps our robot in the inner corner (see README), this
    shallower one is passed in orbital mode (the reactive baseline is caught inside)."""
    bottom = [[16.0, 20.5 + y, _R] for y in (-3.2, -1.6, 0.0, 1.6, 3.2)]
    arms = [[14.4, 20.5 + y, _R] for y in (-3.2, 3.2)]
    return make_world([5.0, 20.8], [19.5, 20.5], bottom + arms, params=params)


def fig9(params: Params = Params()) -> World:
    """Fig. 9: one obstacle skirted on the way to the target (axes 0–25 in x and y). Without Rule 3
    (ξ = 0) the cycle lies on the circle of influence itself and the reactive test D_RO ≤ R_I flips
    every few periods (oscillations); with ξ > 0 the robot stays inside and leaves once."""
    return make_world([2.0, 2.0], [22.0, 22.0], [[12.0, 12.5, 1.0]], params=params)


# Fig. 11: 25 obstacles in the 16 m square (axes 10–26), start and target at opposite corners. The
# obstacle places are not legible; this is world 3 of seed 0 of our `paper` family (the first one where
# both modes reach the target without collision), frozen here to 1 mm.
_FIG11 = [
    (25.259, 21.956, 0.725),
    (16.707, 22.806, 0.580),
    (22.541, 11.186, 0.656),
    (19.319, 21.841, 0.656),
    (24.560, 12.758, 0.704),
    (20.692, 24.969, 0.705),
    (13.396, 13.030, 0.649),
    (21.294, 24.298, 0.337),
    (13.011, 20.288, 0.554),
    (24.102, 16.604, 0.364),
    (18.987, 11.893, 0.309),
    (18.377, 25.335, 0.308),
    (13.029, 22.030, 0.763),
    (24.233, 10.559, 0.351),
    (18.106, 16.700, 0.599),
    (18.649, 10.297, 0.332),
    (20.896, 23.526, 0.763),
    (13.316, 14.492, 0.575),
    (24.540, 12.357, 0.644),
    (13.691, 19.741, 0.507),
    (19.275, 14.137, 0.783),
    (12.055, 16.532, 0.485),
    (19.391, 21.660, 0.653),
    (16.993, 14.357, 0.409),
    (21.103, 17.950, 0.773),
]


def fig11(params: Params = Params()) -> World:
    """Fig. 11: the 25-obstacle world crossed with reactive (a) and orbital (b) activation."""
    return make_world([11.0, 11.0], [25.0, 25.0], _FIG11, params=params)


SCENARIOS = {"fig3": fig3, "fig7": fig7, "fig8": fig8, "fig9": fig9, "fig11": fig11}


def deep_u(params: Params = Params()) -> World:
    """The U that traps the paper's mode (our first reading of fig. 8, README): nine touching obstacles of
    0.8 m, five across the way at x = 14 and two more on each arm (x = 12.4 and 10.8), the U opening
    toward the robot at (5, 20); the target (20, 20) lies behind its bottom. No gap of the U lets the
    robot through: it has to come out of the U and go round an arm."""
    bottom = [[14.0, 20.0 + y, _R] for y in (-3.2, -1.6, 0.0, 1.6, 3.2)]
    arms = [[x, 20.0 + y, _R] for x in (12.4, 10.8) for y in (-3.2, 3.2)]
    return make_world([5.0, 20.0], [20.0, 20.0], bottom + arms, params=params)


def wall_gap(params: Params = Params()) -> World:
    """A wall of touching obstacles of 0.8 m across the way at x = 12, from y = 15.2 to 29.6 (ten), and one
    more at y = 10.4 that leaves a gap of 3.2 m between surfaces near the wall's lower end; the robot
    starts at (5, 20.5) and the target is at (20, 20). The short way is through the gap, the long way is
    over the top of the wall."""
    wall = [[12.0, y, _R] for y in [10.4] + [15.2 + 1.6 * i for i in range(10)]]
    return make_world([5.0, 20.5], [20.0, 20.0], wall, params=params)


# The hand-made traps of orbital-plus (docs/method.md, "Beyond the paper"): the deep U traps the paper's
# modes, the wall sends them the long way round, the notch pair needs Rule 2 (fig. 7).
TRAPS = {"deep-u": deep_u, "notch": fig7, "wall-gap": wall_gap}
