"""Branch-free numerics that stay finite at singular points (the double-`where` pattern, cf. jax-md's
`safe_mask`): the unselected branch never sees the singular input, so neither values nor derivatives
become NaN."""

import jax.numpy as jnp


def safe_norm(v, axis=-1):
    """|v| along `axis`, 0 (with zero derivative) at v = 0."""
    sq = jnp.sum(v * v, axis=axis)
    nonzero = sq > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, sq, 1.0)), 0.0)


def safe_divide(num, den, fallback=0.0):
    """num / den, `fallback` where den = 0."""
    nonzero = den != 0
    return jnp.where(nonzero, num / jnp.where(nonzero, den, 1.0), fallback)


def wrap_angle(a):
    """Angle wrapped to (−π, π] (used for the heading error θ_e of eq. 8)."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))
