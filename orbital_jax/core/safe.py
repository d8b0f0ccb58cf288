"""Branch-free numerics that stay finite at singular points, values and derivatives alike: a division
by zero takes a fallback (the double-`where` pattern, cf. jax-md's `safe_mask`: the unselected branch
never sees the singular input), a length has a derivative defined at the origin."""

import jax
import jax.numpy as jnp

# The potential field's least obstacle gap [m] (`planners.apf` and its plain reference): inside an
# obstacle (ρ ≤ 0) the repulsion stops growing, stays finite and keeps pointing outward.
RHO_FLOOR = 1e-3
# The robust planner's obstacle tracks (`method.estimation` and its plain reference): an innovation this
# many standard deviations off on an axis restarts a track's velocity (a manoeuvre: a bounce at a border).
MANOEUVRE_GATE = 4.0
# The least σ of a pose reading the robust planner's pose filter assumes [m, rad]: told that its reading is
# exact (σ = 0), the filter's 3 × 3 innovation covariance would be singular.
READING_FLOOR = 1e-3


@jax.custom_jvp
def safe_hypot(x, y):
    """|(x, y)| = sqrt(x² + y²) elementwise for floating-point x, y, with derivative 0 at x = y = 0
    (`jnp.sqrt`'s is infinite there). Vectors are passed as separate components: a trailing axis of
    length 2 would not vectorise.
    The value is a bare square root, not a double `where`: XLA keeps a square root's result in memory
    for all its readers, where a `where` after it would have every reader recompute x² + y²."""
    return jnp.sqrt(x * x + y * y)


@safe_hypot.defjvp
def _safe_hypot_jvp(primals, tangents):
    (x, y), (dx, dy) = primals, tangents
    length = safe_hypot(x, y)
    return length, safe_divide(x * dx + y * dy, length)


def safe_divide(num, den, fallback=0.0):
    """num / den, `fallback` where den = 0."""
    nonzero = den != 0
    return jnp.where(nonzero, num / jnp.where(nonzero, den, 1.0), fallback)

