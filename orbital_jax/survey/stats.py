"""Survey statistics: per-configuration rates and times, the paired orbital-vs-reactive comparison with a
bootstrap interval, and the failure types."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

OSCILLATION_SWITCHES = 20  # a timed-out run with at least this many controller switches is "oscillating"
BOOTSTRAP_ELEMENTS = 1 << 18  # indices drawn per batch of bootstrap resamples (2 MB: gathered in a core's cache)
BOOTSTRAP_THREADS = 2  # threads gathering the batches while one draws them (NumPy releases the GIL in both)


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
        "collision_at_fault_rate": float(np.mean(r["collision_at_fault"][c])),
        "timeout_rate": float(np.mean(r["timed_out"][c])),
        "time_to_target_mean": stat(np.mean),
        "time_to_target_median": stat(np.median),
        "time_to_target_p95": stat(lambda t: np.percentile(t, 95)),
        "path_length_mean": float(np.mean(r["path_length"][c])),
        "min_clearance": float(np.min(r["min_clearance"][c])),
        "min_clearance_mean": float(np.mean(r["min_clearance"][c])),
        "switches_mean": float(np.mean(r["switches"][c])),
        "failures": {k: failures.count(k) for k in ("collision", "oscillation", "trapped")},
        **(_on_passable(r, c) if "passable" in r else {}),
    }


def _on_passable(r: dict, c: int) -> dict:
    """The rates that the passability oracle allows: how many worlds have a collision-free path, the
    success rate on those (what the paper's "every run reaches the target" is held against) and SPL."""
    passable = r["passable"][c].astype(bool)
    return {
        "passable_rate": float(np.mean(passable)),
        "success_rate_passable": float(np.mean(r["success"][c][passable])) if passable.any() else None,
        "spl": spl(r["success"][c], r["path_length"][c], r["shortest_path"][c], passable),
    }


def world_gains(t_a: np.ndarray, t_b: np.ndarray, both: np.ndarray) -> np.ndarray:
    """The per-world time gains 1 − T_A / T_B of A over B on the worlds where both reached (`both`)."""
    return 1.0 - t_a[both] / t_b[both]


def paired_gain(t_orbital: np.ndarray, t_reactive: np.ndarray, both: np.ndarray, seed: int = 0,
                resamples: int = 2000) -> dict:
    """The time gain of orbital over reactive on the worlds where both reached the target, two ways, each
    with a percentile-bootstrap 95 % interval (the same resamples for both):
    `mean_gain`, the mean of the per-world gains 1 − T_orbital / T_reactive, and `gain_of_means`,
    1 − mean T_orbital / mean T_reactive (the paper's comparison of the mean times of its runs); and the
    fraction of worlds where orbital was faster."""
    t_o, t_r = t_orbital[both], t_reactive[both]
    gain = world_gains(t_orbital, t_reactive, both)
    if gain.size == 0:
        return {"worlds_both_reached": 0, "mean_gain": None, "ci95": None, "gain_of_means": None,
                "gain_of_means_ci95": None, "orbital_faster": None}
    rng = np.random.default_rng(seed)
    # Resamples drawn in batches of about BOOTSTRAP_ELEMENTS indices: all at once would take 16 bytes ×
    # resamples × paired worlds (18 GB for the ~580 000 of a 10^6-world survey). The batches are drawn in
    # order from the one stream, as one call would draw them, so the interval depends neither on the batch
    # size nor on the threads that average them (at most 2 × BOOTSTRAP_THREADS batches held at a time).
    batch = max(1, min(resamples, BOOTSTRAP_ELEMENTS // gain.size))

    def averaged(picks):
        return gain[picks].mean(axis=1), 1.0 - t_o[picks].mean(axis=1) / t_r[picks].mean(axis=1)

    done, pending = [], []
    with ThreadPoolExecutor(BOOTSTRAP_THREADS) as pool:
        for first in range(0, resamples, batch):
            if len(pending) == 2 * BOOTSTRAP_THREADS:
                done.append(pending.pop(0).result())
            pending.append(pool.submit(averaged, rng.integers(0, gain.size, (min(batch, resamples - first), gain.size))))
        done += [future.result() for future in pending]
    means, ratios = (np.concatenate(column) for column in zip(*done))
    return {
        "worlds_both_reached": int(gain.size),
        "mean_gain": float(gain.mean()),
        "ci95": _interval(means),
        "gain_of_means": float(1.0 - t_o.mean() / t_r.mean()),
        "gain_of_means_ci95": _interval(ratios),
        "orbital_faster": float(np.mean(gain > 0)),
    }


def _interval(resampled: np.ndarray) -> list[float]:
    return [float(np.percentile(resampled, 2.5)), float(np.percentile(resampled, 97.5))]


def spl(success: np.ndarray, path_length: np.ndarray, shortest: np.ndarray, passable: np.ndarray) -> float | None:
    """Success weighted by path length (Anderson et al. 2018), over the passable worlds:
    mean of S_i · ℓ_i / max(p_i, ℓ_i), with ℓ_i the shortest collision-free path and p_i the robot's."""
    if not passable.any():
        return None
    s, p, best = success[passable], path_length[passable], shortest[passable]
    return float(np.mean(np.where(s, best / np.maximum(np.maximum(p, best), 1e-12), 0.0)))


def wilson(rate: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a rate observed on n worlds."""
    if n == 0:
        return math.nan, math.nan
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half
