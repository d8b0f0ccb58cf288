"""orbital_jax: a JAX-vectorised Monte-Carlo evaluator of L. Adouane's orbital obstacle-avoidance method."""

from orbital_jax.core.types import (
    FLAG_NAMES,
    PARAM_NAMES,
    Metrics,
    Outcome,
    Params,
    State,
    Trajectory,
    World,
    make_world,
    num_steps_for,
    stack_worlds,
)
from orbital_jax.sim.simulate import finished, init_state, rollout, step

__all__ = [
    "FLAG_NAMES",
    "PARAM_NAMES",
    "Metrics",
    "Outcome",
    "Params",
    "State",
    "Trajectory",
    "World",
    "finished",
    "init_state",
    "make_world",
    "num_steps_for",
    "rollout",
    "stack_worlds",
    "step",
]
