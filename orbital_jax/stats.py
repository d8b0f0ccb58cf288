"""Survey statistics: per-configuration rates and times, the paired orbital-vs-reactive comparison with a
bootstrap interval, and the failure types."""

from __future__ import annotations

import numpy as np

OSCILLATION_SWITCHES = 20  # a timed-out run with at least this many controller switches is "oscillating"
BOOTSTRAP_ELEMENTS = 1 << 22  # indices drawn per batch of bootstrap resamples (64 MB with the gathered gains)


def failure_type(reached: bool, collided: bool, switches: int) -> str | None:
    """'collision', 'oscillation' (timed out while switching controllers ≥ 20 times), 'trapped'
    (timed out otherwise: caught in a notch or orbiting), or None for a clean success."""
    if collided:
        return "collision"
    if reached:
        return None
    return "oscillation" if switches >= OSCILLATION_SWITCHES else "trapped"


def _times(r: dict, c: int) -> np.ndarray:
    return r["time_to_target"][c][r["reached"][c]]


def summarise(r: dict, c: int) -> dict:
    """Rates and times of configuration `c` of a survey result `r` (arrays (configs, worlds))."""
    n = r["reached"].shape[1]
    times = _times(r, c)
    failures = [failure_type(a, b, s) for a, b, s in zip(r["reached"][c], r["collided"][c], r["switches"][c])]

    def stat(f):
        return float(f(times)) if times.size else None

    return {
        "worlds": int(n),
        "success_rate": float(np.mean(r["success"][c])),
        "reach_rate": float(np.mean(r["reached"][c])),
        "collision_rate": float(np.mean(r["collided"][c])),
        "timeout_rate": float(np.mean(r["timed_out"][c])),
        "time_to_target_mean": stat(np.mean),
        "time_to_target_median": stat(np.median),
        "time_to_target_p95": stat(lambda t: np.percentile(t, 95)),
        "path_length_mean": float(np.mean(r["path_length"][c])),
        "min_clearance": float(np.min(r["min_clearance"][c])),
        "min_clearance_mean": float(np.mean(r["min_clearance"][c])),
        "switches_mean": float(np.mean(r["switches"][c])),
        "failures": {k: failures.count(k) for k in ("collision", "oscillation", "trapped")},
    }


def paired_gain(t_orbital: np.ndarray, t_reactive: np.ndarray, both: np.ndarray, seed: int = 0,
                resamples: int = 2000) -> dict:
    """Relative time gain 1 − T_orbital / T_reactive on the worlds where both reached the target: its mean
    with a percentile-bootstrap 95 % interval, and the fraction of worlds where orbital was faster."""
    gain = 1.0 - t_orbital[both] / t_reactive[both]
    if gain.size == 0:
        return {"worlds_both_reached": 0, "mean_gain": None, "ci95": None, "orbital_faster": None}
    rng = np.random.default_rng(seed)
    # Resamples drawn in batches of about BOOTSTRAP_ELEMENTS indices: all at once would take 16 bytes ×
    # resamples × paired worlds (18 GB for the ~580 000 of a 10^6-world survey). The batches draw the
    # same random stream as one call would, so the interval does not depend on the batch size.
    batch = max(1, min(resamples, BOOTSTRAP_ELEMENTS // gain.size))
    means = np.concatenate([gain[rng.integers(0, gain.size, (min(batch, resamples - done), gain.size))].mean(axis=1)
                            for done in range(0, resamples, batch)])
    return {
        "worlds_both_reached": int(gain.size),
        "mean_gain": float(gain.mean()),
        "ci95": [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))],
        "orbital_faster": float(np.mean(gain > 0)),
    }
