"""The float32 sine, cosine and arctangent of `trig` against float64 NumPy, and the step compiled without
a call to the C library's transcendental functions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from orbital_jax import Params, init_state, step
from orbital_jax.core import trig
from orbital_jax.worlds import families as worlds

_cos_sin = jax.jit(trig.cos_sin)
_atan2 = jax.jit(trig.atan2)


def _ulps(got, exact):
    return np.abs(got.astype(np.float64) - exact) / np.spacing(np.abs(exact).astype(np.float32)).astype(np.float64)


def test_cos_sin_is_within_1e7_of_float64_up_to_1e5_rad():
    rng = np.random.default_rng(0)
    theta = np.concatenate([rng.uniform(-4, 4, 200_000), rng.uniform(-1e5, 1e5, 200_000),
                            np.arange(-64, 65) * np.pi / 4]).astype(np.float32)
    cos, sin = map(np.asarray, _cos_sin(theta))
    exact = theta.astype(np.float64)
    assert np.abs(cos - np.cos(exact)).max() < 1e-7
    assert np.abs(sin - np.sin(exact)).max() < 1e-7
    assert cos.dtype == sin.dtype == np.float32


def test_atan2_is_within_3_ulp_and_keeps_the_signed_zero_conventions():
    rng = np.random.default_rng(1)
    angle, size = rng.uniform(-np.pi, np.pi, 400_000), 10.0 ** rng.uniform(-20, 20, 400_000)
    x, y = (size * np.cos(angle)).astype(np.float32), (size * np.sin(angle)).astype(np.float32)
    got = np.asarray(_atan2(y, x))
    exact = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert _ulps(got, exact).max() <= 3.0
    edges = np.array([0.0, -0.0, 1.0, -1.0, 1e-30, -1e-30], np.float32)  # XLA:CPU flushes subnormals
    ey, ex = (a.ravel() for a in np.meshgrid(edges, edges))
    np.testing.assert_array_equal(np.signbit(np.asarray(_atan2(ey, ex))), np.signbit(np.arctan2(ey, ex)))
    np.testing.assert_allclose(np.asarray(_atan2(ey, ex)), np.arctan2(ey, ex), rtol=3e-7, atol=0)


def test_other_dtypes_keep_jnp_functions():
    with jax.enable_x64(True):
        theta = jnp.linspace(-10.0, 10.0, 101, dtype=jnp.float64)
        cos, sin = trig.cos_sin(theta)
        np.testing.assert_array_equal(cos, jnp.cos(theta))
        np.testing.assert_array_equal(trig.atan2(sin, cos), jnp.arctan2(sin, cos))


def test_derivatives_match_the_exact_ones():
    theta = jnp.float32(0.7)
    d_cos, d_sin = (jax.grad(lambda t, i=i: trig.cos_sin(t)[i])(theta) for i in (0, 1))
    np.testing.assert_allclose([d_cos, d_sin], [-np.sin(0.7), np.cos(0.7)], rtol=1e-5)
    for y, x in ((-0.4, -1.3), (1.0, 1.0), (2.0, -2.0)):  # |x| = |y| too
        y, x = jnp.float32(y), jnp.float32(x)
        dy, dx = jax.grad(trig.atan2, argnums=(0, 1))(y, x)
        np.testing.assert_allclose([dy, dx], [x / (x * x + y * y), -y / (x * x + y * y)], rtol=1e-5)


def test_atan2_of_nan_is_nan():
    nan, one = np.float32(np.nan), np.float32(1.0)
    assert np.isnan(np.asarray(_atan2(np.array([nan, one, nan]), np.array([one, nan, nan])))).all()


def test_float32_step_compiles_to_no_transcendental_call():
    """XLA:CPU calls the C library per element for sin, cos and atan2, which does not vectorise
    (docs/benchmarks.md); the float32 step must contain none of them."""
    params = Params()
    world = jax.tree.map(lambda a: np.asarray(a)[0], worlds.generate(0, np.arange(1), "paper", 4, params))
    world = jax.tree.map(lambda a: a.astype(np.float32) if a.dtype.kind == "f" else a, world)
    hlo = jax.jit(step).lower(init_state(world, params), world, params).as_text()
    assert "stablehlo.add" in hlo  # the step was lowered at all
    for op in ("sine", "cosine", "atan2"):
        assert f"stablehlo.{op}" not in hlo, op
