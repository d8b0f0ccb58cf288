"""What the robust planner remembers of what it perceived (docs/method.md, "Estimation, margins and
prediction"): a constant-velocity Kalman filter per obstacle and an extended Kalman filter of the robot's
own pose, both with the noise levels the user *assumes* (the `assumed_*` fields of `Params`: a sensor
model, never the simulator's true levels).

- Obstacles (`Track`, `track`): per slot and axis, position and velocity under the discrete white-noise
  acceleration model (Bar-Shalom, Li and Kirubarajan, *Estimation with applications to tracking*, 2001,
  §6.3.2; σ_a = `assumed_obstacle_accel`), measured by the perceived centre with σ = `assumed_obstacle_noise`
  per axis. Both axes have the same model and noise, so one 2 × 2 covariance (p_pp, p_pv, p_vv) serves
  both. The radius is a constant, measured with σ = `assumed_radius_noise`: its filter is the running mean.
  A slot starts at its first perception (position and radius as measured, velocity 0 with σ =
  `assumed_obstacle_speed`), is predicted every period, and updated whenever perceived; out of sensing
  range it is kept, its uncertainty growing. An innovation beyond `MANOEUVRE_GATE` standard deviations (an
  obstacle that bounced at its world's border) restarts the velocity's uncertainty from the prior.
  Obstacles keep their slot from period to period (the simulator's data association).
- The pose (`PoseEstimate`, `pose`): the unicycle of `sim.motion` driven by the planner's own previous
  command (v, w), with σ = `assumed_v_noise`, `assumed_w_noise` on it (EKF prediction), fused with the
  perceived pose, σ = `assumed_pose_noise` per axis and `assumed_heading_noise`, each at least
  `READING_FLOOR` = 1 mm (1 mrad) (EKF update). It starts at the first perceived pose.

Why Kalman filters and not alpha-beta filters: the measurement noise is white and Gaussian and the model
linear for the obstacles, where the Kalman gains are the optimal ones and come with the covariance the
margins need (an alpha-beta filter is the same filter with constant gains, and has no covariance).

Per-obstacle arrays have the obstacle axis first and any batch axes after it (see `simulate`); the pose
covariance is (3, 3, ...).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from orbital_jax.core.safe import MANOEUVRE_GATE, READING_FLOOR, safe_divide
from orbital_jax.core.types import Params
from orbital_jax.method import control


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Track:
    """Every obstacle slot's estimate: centre (N, 2) and velocity (N, 2) [m, m/s], their covariance per
    axis (p_pp [m²], p_pv [m²/s], p_vv [m²/s²], each (N,)), radius [m] and its variance [m²] (N,), and
    whether the slot is remembered (N,): perceived once and not forgotten since (`planners.robust`)."""

    centre: jax.Array
    velocity: jax.Array
    p_pp: jax.Array
    p_pv: jax.Array
    p_vv: jax.Array
    radius: jax.Array
    p_r: jax.Array
    seen: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PoseEstimate:
    """The robot's estimate of its pose (x, y, θ) (3, ...) and its covariance (3, 3, ...)."""

    mean: jax.Array
    cov: jax.Array


def no_track(valid, dtype) -> Track:
    """The tracks before any perception: nothing seen."""
    zero = jnp.zeros(valid.shape, dtype)
    pair = jnp.zeros(valid.shape[:1] + (2,) + valid.shape[1:], dtype)
    return Track(pair, pair, zero, zero, zero, zero, zero, jnp.zeros(valid.shape, bool))


def measured(centre, radius, valid, params: Params) -> Track:
    """The tracks of this period's perception alone (no memory): what a planner without estimation knows,
    with the assumed measurement noise as its uncertainty and no velocity."""
    zero = jnp.zeros_like(radius)
    return Track(centre, jnp.zeros_like(centre), zero + params.assumed_obstacle_noise ** 2, zero, zero, radius,
                 zero + params.assumed_radius_noise ** 2, valid)


def track(previous: Track, centre, radius, valid, params: Params) -> Track:
    """One period of every obstacle's filter: predict `previous` over dt, then update it with the perceived
    `centre` (N, 2, ...) and `radius` where `valid` (perceived this period); a slot perceived for the first
    time starts from the measurement."""
    dt, a2 = params.dt, params.assumed_obstacle_accel ** 2
    r, r_radius, prior = params.assumed_obstacle_noise ** 2, params.assumed_radius_noise ** 2, params.assumed_obstacle_speed ** 2
    # Prediction (DWNA: Q = σ_a² [[dt⁴/4, dt³/2], [dt³/2, dt²]]).
    mean = previous.centre + previous.velocity * dt
    p_pp = previous.p_pp + dt * (2.0 * previous.p_pv + dt * previous.p_vv) + a2 * dt ** 4 / 4.0
    p_pv = previous.p_pv + dt * previous.p_vv + a2 * dt ** 3 / 2.0
    p_vv = previous.p_vv + a2 * dt * dt
    # Update: one innovation per axis, the same gains for both.
    innovation = centre - mean
    s = p_pp + r
    manoeuvre = jnp.any(innovation * innovation > MANOEUVRE_GATE * MANOEUVRE_GATE * s[:, None], axis=1)
    p_pv, p_vv = jnp.where(manoeuvre, 0.0, p_pv), jnp.where(manoeuvre, prior, p_vv)
    k_p, k_v = safe_divide(p_pp, s, 1.0), safe_divide(p_pv, s)
    k_r = safe_divide(previous.p_r, previous.p_r + r_radius, 1.0)
    updated = Track(centre=mean + k_p[:, None] * innovation, velocity=previous.velocity + k_v[:, None] * innovation,
                    # p_vv − k_v p_pv ≥ 0 in exact arithmetic; rounding may cross 0 when the noise is assumed 0
                    p_pp=(1.0 - k_p) * p_pp, p_pv=(1.0 - k_p) * p_pv, p_vv=jnp.maximum(p_vv - k_v * p_pv, 0.0),
                    radius=previous.radius + k_r * (radius - previous.radius), p_r=(1.0 - k_r) * previous.p_r,
                    seen=previous.seen | valid)
    predicted = dataclasses.replace(previous, centre=mean, p_pp=p_pp, p_pv=p_pv, p_vv=p_vv)
    first = measured(centre, radius, valid, params)
    first = dataclasses.replace(first, p_vv=first.p_vv + prior)

    def pick(a, b, c):  # first perception, update, prediction (obstacle axis first, then any pair axis)
        shape = valid.shape[:1] + (1,) * (a.ndim - valid.ndim) + valid.shape[1:]
        new, now = (valid & ~previous.seen).reshape(shape), valid.reshape(shape)
        return jnp.where(new, a, jnp.where(now, b, c))

    return jax.tree.map(pick, first, updated, predicted)


def _diag(a, b, c):
    """The (3, 3, ...) diagonal matrix of a, b, c."""
    zero = jnp.zeros_like(a)
    return jnp.stack([jnp.stack([a, zero, zero]), jnp.stack([zero, b, zero]), jnp.stack([zero, zero, c])])


def _matmul(a, b):
    return jnp.einsum("ij...,jk...->ik...", a, b)


def _inverse3(m):
    """The inverse of (3, 3, ...) matrices by their adjugate (a symmetric positive definite one here)."""
    cof = [[m[(i + 1) % 3, (j + 1) % 3] * m[(i + 2) % 3, (j + 2) % 3] - m[(i + 1) % 3, (j + 2) % 3] * m[(i + 2) % 3, (j + 1) % 3]
            for j in range(3)] for i in range(3)]
    det = m[0, 0] * cof[0][0] + m[0, 1] * cof[0][1] + m[0, 2] * cof[0][2]
    return jnp.stack([jnp.stack([safe_divide(cof[j][i], det) for j in range(3)]) for i in range(3)])


def measured_pose(p, theta, params: Params) -> PoseEstimate:
    """The pose as perceived this period alone, with the assumed noise as its covariance (each σ at least
    `READING_FLOOR`)."""
    zero = jnp.zeros_like(theta)
    s2 = jnp.maximum(params.assumed_pose_noise, READING_FLOOR) ** 2 + zero
    return PoseEstimate(jnp.concatenate([p, theta[None]]),
                        _diag(s2, s2, jnp.maximum(params.assumed_heading_noise, READING_FLOOR) ** 2 + zero))


def pose(previous: PoseEstimate, command, p, theta, first, params: Params) -> PoseEstimate:
    """One period of the pose EKF: predict `previous` with last period's command (v, w) (2, ...), then fuse
    the perceived position p and heading θ; where `first` (t = 0), the perceived pose itself."""
    dt = params.dt
    v, w = command[0], command[1]
    cos, sin = control.heading_vector(previous.mean[2])
    mean = previous.mean + jnp.stack([v * dt * cos, v * dt * sin, w * dt])
    zero, one = jnp.zeros_like(v), jnp.ones_like(v)
    f = jnp.stack([jnp.stack([one, zero, -v * dt * sin]), jnp.stack([zero, one, v * dt * cos]),
                   jnp.stack([zero, zero, one])])
    g = jnp.stack([jnp.stack([dt * cos, zero]), jnp.stack([dt * sin, zero]), jnp.stack([zero, dt + zero])])
    q = jnp.stack([jnp.stack([zero + params.assumed_v_noise ** 2, zero]), jnp.stack([zero, zero + params.assumed_w_noise ** 2])])
    cov = _matmul(_matmul(f, previous.cov), jnp.swapaxes(f, 0, 1)) + _matmul(_matmul(g, q), jnp.swapaxes(g, 0, 1))
    reading = measured_pose(p, theta, params)
    gain = _matmul(cov, _inverse3(cov + reading.cov))
    updated = PoseEstimate(mean + jnp.einsum("ij...,j...->i...", gain, reading.mean - mean),
                           cov - _matmul(gain, cov))
    return jax.tree.map(lambda a, b: jnp.where(first, a, b), reading, updated)


def position_variance(estimate: PoseEstimate):
    """The largest variance of the estimated position in any direction [m²]: the larger eigenvalue of its
    2 × 2 covariance."""
    xx, xy, yy = estimate.cov[0, 0], estimate.cov[0, 1], estimate.cov[1, 1]
    half = 0.5 * (xx - yy)
    return 0.5 * (xx + yy) + jnp.sqrt(half * half + xy * xy)
