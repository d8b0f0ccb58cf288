"""Branch-free numerics that stay finite at singular points (the double-`where` pattern, cf. jax-md's
`safe_mask`): the unselected branch never sees the singular input, so neither values nor derivatives
become NaN."""

import jax.numpy as jnp


def safe_norm(v, axis=-1):
    """|v| along `axis`, 0 (with zero derivative) at v = 0."""
    sq = jnp.sum(v * v, axis=axis)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def safe_hypot(x, y):
    """sqrt(x² + y²) elementwise, 0 (with zero derivative) at x = y = 0: `safe_norm` on separate
    components, for per-obstacle arrays (a trailing axis of length 2 would not vectorise)."""
    sq = x * x + y * y
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def safe_divide(num, den, fallback=0.0):
    """num / den, `fallback` where den = 0."""
    nonzero = den != 0
    return jnp.where(nonzero, num / jnp.where(nonzero, den, 1.0), fallback)

