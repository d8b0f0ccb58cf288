"""Sine, cosine and arctangent of the control laws, written in plain arithmetic for float32.

XLA:CPU computes `jnp.sin`, `jnp.cos` and `jnp.arctan2` by calling the C library once per element,
which does not vectorise: in a profile of the survey a quarter of the time went to `atanf`, `sinf`
and `cosf` (docs/benchmarks.md). The same functions as polynomials of multiplies, adds and selects
vectorise with the rest of the step. They are used for float32, the survey's type; any other dtype
(float64 above all, where the tests compare with the plain reference) keeps `jnp`'s functions.
Accuracy (tests/test_trig.py, against float64): `cos_sin` within 1e-7 absolute for |θ| <= 1e5 rad (the
range reduction fails beyond about 1e7 rad; `check_params` keeps w_max·t_max, the most a heading can
turn, within 1e5), `atan2` within 3 ulp. That is two to three times the error of the C library's float32
functions that XLA calls (3e-8 absolute, 1.4 ulp) and about NumPy's (7e-8, 3 ulp). NaN gives NaN.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# atan(a) / a on [0, 1] as a polynomial in a²: fitted to the relative error by iteratively reweighted
# least squares (1.5e-8 in float64; float32 rounding brings the total to 2.3 ulp at most).
_ATAN = (0.9999999847739424, -0.333330734611023, 0.19992622064160404, -0.14203667683092894,
         0.10641032289606178, -0.07504518932341402, 0.04269434268514555, -0.01607047036844213,
         0.0028503755958333788)
# Cephes sinf / cosf (S. L. Moshier): polynomials on [−π/4, π/4], and π/2 split in three parts with
# few mantissa bits (Cody–Waite), so that k·π/2 is subtracted exactly for |k| < 2^16.
_SIN = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)
_COS = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)
_HALF_PI = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)


def _float32(x) -> bool:
    return jnp.result_type(x) == jnp.float32


def _horner(z, coefficients):
    result = jnp.float32(coefficients[-1])
    for c in coefficients[-2::-1]:
        result = result * z + jnp.float32(c)
    return result


def cos_sin(theta):
    """(cos θ, sin θ). float32: θ = kπ/2 + r with |r| <= π/4, one polynomial pair for r, the quadrant
    k mod 4 swapping and negating them."""
    if not _float32(theta):
        return jnp.cos(theta), jnp.sin(theta)
    k = jnp.round(theta * np.float32(2 / np.pi))
    r = theta
    for part in _HALF_PI:
        r = r - k * np.float32(part)
    z = r * r
    sin_r = r + r * z * _horner(z, _SIN)
    cos_r = 1.0 - 0.5 * z + z * z * _horner(z, _COS)
    quadrant = k.astype(jnp.int32) & 3
    odd = (quadrant & 1) == 1
    cos = jnp.where(odd, sin_r, cos_r)
    sin = jnp.where(odd, cos_r, sin_r)
    return jnp.where((quadrant == 1) | (quadrant == 2), -cos, cos), jnp.where(quadrant >= 2, -sin, sin)


def atan2(y, x):
    """Four-quadrant arctangent in (−π, π], signed zeros as in `jnp.arctan2` (atan2(±0, −1) = ±π).
    float32: atan of min(|x|, |y|) / max(|x|, |y|) in [0, 1], then reflected into the octant."""
    if not (_float32(y) and _float32(x)):
        return jnp.arctan2(y, x)
    ax, ay = jnp.abs(x), jnp.abs(y)
    steep = ay > ax  # a select, not max/min: at |x| = |y| those would split the derivative and cancel it
    longer, shorter = jnp.where(steep, ay, ax), jnp.where(steep, ax, ay)
    a = jnp.where(longer > 0, shorter / jnp.where(longer > 0, longer, 1.0), 0.0)
    angle = a * _horner(a * a, _ATAN)
    angle = jnp.where(steep, np.float32(np.pi / 2) - angle, angle)
    angle = jnp.where(jnp.signbit(x), np.float32(np.pi) - angle, angle)
    angle = jnp.where(jnp.isnan(x) | jnp.isnan(y), np.float32(np.nan), angle)  # NaN in, NaN out
    return jnp.where(jnp.signbit(y), -angle, angle)
