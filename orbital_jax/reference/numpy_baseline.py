"""NumPy baseline of the orbital obstacle-avoidance simulator, vectorised across worlds.

What it is: the yardstick for the benchmark, the method of docs/method.md (one control period, steps 1-12,
with that page's finishing rule, initial state and outcomes) written as the strongest plain NumPy a user
would write for many worlds at once. It is kept honest by tests/test_numpy_baseline.py, which checks it world
by world against the plain-Python oracle `orbital_jax.reference` and against the JAX batch (`jax.vmap` of
`orbital_jax.rollout`).

How: every step of a period is one array operation over all worlds, on arrays of shape (B,) per world and
(N, B) per obstacle slot (the per-obstacle arrays are stored obstacle-major, the transpose of the World's
(B, N), so that the reductions over obstacles of Algorithm 1, Rule 1 and the clearance run along contiguous
rows: several times faster in NumPy than reducing the short last axis). The only Python loop is over time
steps; there is no loop over worlds or obstacles and no per-world branch (`np.where` selects, as the JAX
code does). θ̇_d is the analytic Jacobian formula of method.md step 7 (as `reference.heading_rate`); the
saturation (step 9), explicit Euler integration (step 10), the freezing of finished worlds and the running
metrics (step 12, the `Outcome` fields) are those of the page. Distances are sqrt(dx² + dy²), as in the JAX
code (`safe.safe_hypot`); the reference's `math.hypot` may differ in the last bit.

What a NumPy user would also do, and this module does (none of it changes a result):
- leave the time loop once every world is finished (`stop_when_done`);
- compute what does not move once (R_I, D_TO, the padding masks folded into the radii), and reuse the
  obstacle offsets and distances measured at the new pose for the clearance (step 12) as the next period's
  perceptions (step 1);
- compute D_PRO (used only to break exact Rule 1 ties) and the tie-breaking keys only for the worlds, if any,
  whose smallest nearness is an exact tie (a subset operation, not a loop);
- branch in Python on the configuration (one scalar `Params` for the whole batch: orbital or reactive
  activation, rule switches, the readings of Rule 2 and of the saturation), never on a world;
- optionally (`compact=True`) drop finished worlds from the working arrays instead of computing them and
  freezing them with `np.where`, so that the work per period follows the number of live worlds.

Singular points are guarded like the JAX code (robot on an obstacle centre: θ_d = θ̇_d = 0; robot on the
target: D_PRO = D_RO and λ = 0; a zero speed imposes no saturation limit) with safe denominators: no NaN and
no floating-point warning. The dtype follows the worlds (float64 or float32): the parameters enter as Python
scalars, which NumPy treats as weakly typed.
"""

from __future__ import annotations

import math

import numpy as np

from orbital_jax.core.types import (
    FLAG_NAMES,
    PARAM_NAMES,
    PLUS_MECHANISMS,
    Outcome,
    Params,
    World,
)

_STATE = ("x", "y", "th", "t", "avoiding", "obstacle", "direction", "rc", "w_prev", "reached", "reach_step",
          "collided", "collision_step", "penetration", "min_clearance", "path_length", "switches",
          "avoid_steps", "abs_w", "abs_dw")


def _scalar_params(params: Params) -> Params:
    """Params with Python float / bool leaves (weakly typed scalars keep the worlds' dtype)."""
    values = {}
    for name in PARAM_NAMES:
        value = np.asarray(getattr(params, name))
        if value.size != 1:
            raise ValueError(f"numpy_baseline.rollout takes one configuration: Params.{name} has shape "
                             f"{value.shape}")
        values[name] = bool(value.item()) if name in FLAG_NAMES else float(value.item())
    plus = [name for name in PLUS_MECHANISMS if values[name]]
    if plus:
        raise ValueError(f"numpy_baseline implements the paper's modes only, not Params.{plus[0]} (orbital-plus)")
    return Params(**values)


def _read_worlds(worlds: World):
    """The batched World as numpy arrays of one float dtype; obstacle columns transposed to (N, B)."""
    start = np.asarray(worlds.start)
    dtype = np.result_type(start.dtype, np.float32) if np.issubdtype(start.dtype, np.floating) else np.float64
    start = start.astype(dtype, copy=False)
    if start.ndim != 2:
        raise ValueError(f"expected a batched World (leading axis B): start has shape {start.shape}")
    obstacles = np.asarray(worlds.obstacles).astype(dtype, copy=False)
    if obstacles.ndim != 3 or obstacles.shape[1] == 0:
        raise ValueError(f"expected obstacles of shape (B, N, 3) with N >= 1, got {obstacles.shape}")
    target = np.asarray(worlds.target).astype(dtype, copy=False)
    b = start.shape[0]
    slots = np.ascontiguousarray(np.moveaxis(obstacles, 0, -1))  # (N, 3, B)
    world = {
        "heading": np.broadcast_to(np.asarray(worlds.heading).astype(dtype, copy=False), (b,)),
        "px": start[:, 0], "py": start[:, 1],
        "tx": np.ascontiguousarray(target[:, 0]), "ty": np.ascontiguousarray(target[:, 1]),
        "rt": np.ascontiguousarray(np.broadcast_to(np.asarray(worlds.target_radius).astype(dtype, copy=False), (b,))),
        "cx": slots[:, 0], "cy": slots[:, 1], "ro": slots[:, 2],
        "valid": np.ascontiguousarray(np.asarray(worlds.valid, dtype=bool).T),
    }
    return world, dtype


def _constants(w: dict, p: Params, dtype) -> dict:
    """Per-world arrays that do not change during a run. Padding slots are folded into the radii: R_I = −inf
    (never constrains) and R_O = −inf in the clearance (+inf gap: never collides, never the minimum)."""
    valid = w["valid"]
    r_infl = p.robot_radius + w["ro"] + p.margin  # step 1, R_I = R_R + R_O + margin
    neg_inf = np.array(-np.inf, dtype)
    dxt, dyt = w["tx"] - w["cx"], w["ty"] - w["cy"]
    return {
        "cx": np.ascontiguousarray(w["cx"]), "cy": np.ascontiguousarray(w["cy"]),
        "ro": np.ascontiguousarray(w["ro"]),
        "ro_gap": np.where(valid, w["ro"], neg_inf),
        "r_infl": np.where(valid, r_infl, neg_inf),
        "d_to": np.sqrt(dxt * dxt + dyt * dyt),
        "tx": w["tx"], "ty": w["ty"], "rt": w["rt"],
    }


def _norm(dx, dy):
    """|(dx, dy)| = sqrt(dx² + dy²), as the JAX code (safe_hypot) computes it."""
    return np.sqrt(dx * dx + dy * dy)


def _offsets(x, y, c: dict):
    """c − p for every obstacle and D_RO = |p − c|, (N, B)."""
    dx = c["cx"] - x
    dy = c["cy"] - y
    return dx, dy, _norm(dx, dy)


def _clearance(d_ro, c: dict, p: Params):
    """Step 12: min over valid obstacles of |p − c_i| − R_R − R_O,i (+inf with no valid obstacle)."""
    return np.min(d_ro - p.robot_radius - c["ro_gap"], axis=0, initial=np.inf)


def _initial_state(w: dict, c: dict, p: Params, dtype) -> dict:
    """method.md "Initial state"."""
    b = w["px"].shape[0]
    x, y = w["px"].copy(), w["py"].copy()
    dx, dy, d_ro = _offsets(x, y, c)
    gap = _clearance(d_ro, c, p).astype(dtype, copy=False)
    collided = gap < 0
    reached = _norm(x - c["tx"], y - c["ty"]) <= c["rt"]
    zero = np.zeros(b, dtype)
    izero = np.zeros(b, np.int32)
    return {
        "x": x, "y": y, "th": w["heading"].copy(), "t": izero.copy(),
        "avoiding": np.zeros(b, bool), "obstacle": np.full(b, -1, np.int32), "direction": zero.copy(),
        "rc": zero.copy(), "w_prev": zero.copy(),
        "reached": reached, "reach_step": np.where(reached, 0, -1).astype(np.int32),
        "collided": collided, "collision_step": np.where(collided, 0, -1).astype(np.int32),
        "penetration": np.maximum(zero, -gap), "min_clearance": gap, "path_length": zero.copy(),
        "switches": izero.copy(), "avoid_steps": izero.copy(), "abs_w": zero.copy(), "abs_dw": zero.copy(),
        "dx": dx, "dy": dy, "d_ro": d_ro,
    }


def _finished(s: dict, p: Params, n_max: int):
    """Reached, or t ≥ n_max, or (stop_on_collision and collided)."""
    done = s["reached"] | (s["t"] >= n_max)
    return done | s["collided"] if p.stop_on_collision else done


def _safe_div(num, den, fallback=0.0):
    """num / den, `fallback` where den = 0 (no warning)."""
    nonzero = den != 0
    return np.where(nonzero, num / np.where(nonzero, den, 1), fallback)


def _rule1(candidates, nearness, s: dict, c: dict, ux, uy, length, avoid):
    """Step 3, Rule 1: the candidate with the smallest nearness; exact ties go to the smallest D_PRO, then
    the smallest D_TO, then the lowest index (0 when nothing is constrained)."""
    masked = np.full_like(nearness, np.inf)  # nearness of the candidates, +inf elsewhere
    np.copyto(masked, nearness, where=candidates)
    best = np.minimum.reduce(masked, axis=0)
    first = masked == best
    n = first.shape[0]
    if n < 256:  # index of the first minimum: N − max((N − i)·first_i), in uint8 (faster than argmax)
        k = n - np.maximum.reduce(first * np.arange(n, 0, -1, dtype=np.uint8)[:, None], axis=0).astype(np.intp)
    else:
        k = np.argmax(first, axis=0)
    tied = avoid & (np.add.reduce(first.view(np.uint8), axis=0, dtype=np.int32) > 1)
    if tied.any():  # exact ties are rare: break them on the few worlds that have one
        r = np.flatnonzero(tied)
        cand = first[:, r]
        dx, dy, d_ro, length_r = s["dx"][:, r], s["dy"][:, r], s["d_ro"][:, r], length[r]
        cross = np.abs(ux[r] * dy - uy[r] * dx)
        d_pro = np.where(length_r == 0, d_ro, cross / np.where(length_r == 0, 1, length_r))
        for key in (d_pro, c["d_to"][:, r]):
            key_best = np.min(np.where(cand, key, np.inf), axis=0)
            cand = cand & (key == key_best)
        k[r] = np.argmax(cand, axis=0)
    return k


def _period(s: dict, c: dict, p: Params) -> dict:
    """One control period (method.md steps 1-12) for every world of `s`; the caller freezes finished ones."""
    x, y, th = s["x"], s["y"], s["th"]
    dx, dy, d_ro = s["dx"], s["dy"], s["d_ro"]  # c − p and |p − c|, (N, B), measured at the end of last period
    tx, ty = c["tx"], c["ty"]

    # Steps 1-2: perceptions and Algorithm 1 (padding slots have R_I = −inf, so they never constrain).
    ux, uy = tx - x, ty - y
    len2 = ux * ux + uy * uy
    length = np.sqrt(len2)
    if p.orbital:
        # λ = clip((c − p)·u / L², 0, 1); at L = 0 the numerator is 0 too, so a unit denominator gives λ = 0.
        lam = np.clip((dx * ux + dy * uy) / np.where(len2 == 0, 1, len2), 0.0, 1.0)
        d_seg = _norm(x + lam * ux - c["cx"], y + lam * uy - c["cy"])
        candidates = d_seg <= c["r_infl"]
    else:
        candidates = d_ro <= c["r_infl"]
    avoid = np.logical_or.reduce(candidates, axis=0)

    # Step 3: Rule 1.
    nearness = d_ro - c["r_infl"] if p.rule1_edge else d_ro
    k = _rule1(candidates, nearness, s, c, ux, uy, length, avoid)
    cols = np.arange(k.shape[0])
    ckx, cky = c["cx"][k, cols], c["cy"][k, cols]

    # Step 4: obstacle frame (eq. 12).
    # cos α, sin α of α = atan2(T − c) as (T − c) / |T − c|, as the JAX code does (α = 0 when T = c).
    ax, ay = tx - ckx, ty - cky
    a_len = _norm(ax, ay)
    ca = np.where(a_len > 0, _safe_div(ax, a_len), 1.0)
    sa = _safe_div(ay, a_len)
    xs, ys = x - ckx, y - cky  # also the limit-cycle coordinates of step 7
    x_o = ca * xs + sa * ys
    y_o = -sa * xs + ca * ys

    # Step 5: direction (Rule 2; with rule2_overlap kept across a change of obstacle only if the circles of
    # influence overlap, fig. 7).
    fresh = np.where(y_o >= 0, 1.0, -1.0).astype(x.dtype)
    same = s["avoiding"] & (s["obstacle"] == k)
    r_infl_k = p.robot_radius + c["ro"][k, cols] + p.margin
    keep = s["avoiding"]
    if p.rule2_overlap:
        prev = np.maximum(s["obstacle"], 0)  # −1 (none) reads slot 0: only used while avoiding
        between = _norm(ckx - c["cx"][prev, cols], cky - c["cy"][prev, cols])
        keep = keep & (same | (between < r_infl_k + c["r_infl"][prev, cols]))
    direction = np.where(keep, s["direction"], fresh) if p.rule2 else fresh

    # Step 6: radius (Rule 3, Algorithm 2 lines 1-7).
    rc_attract = r_infl_k - (p.xi if p.rule3 else 0.0)
    rc = np.where((x_o > 0) & same, s["rc"] + p.rc_growth * p.dt, rc_attract)

    # Step 7: limit cycle (eqs. 5-6), θ_d (eq. 7) and the analytic θ̇_d, heading law (eqs. 8-9).
    cos_th, sin_th = np.cos(th), np.sin(th)
    sq = rc * rc - xs * xs - ys * ys
    fx = direction * ys + xs * sq
    fy = -direction * xs + ys * sq
    norm2 = fx * fx + fy * fy
    dxs, dys = p.speed * cos_th, p.speed * sin_th
    dfx = (sq - 2.0 * xs * xs) * dxs + (direction - 2.0 * xs * ys) * dys
    dfy = (-direction - 2.0 * xs * ys) * dxs + (sq - 2.0 * ys * ys) * dys
    theta_d_dot = _safe_div(fx * dfy - fy * dfx, norm2)
    # θ_e = wrap(θ_d − θ) as the angle from the heading to f, atan2(h × f, h · f), as the JAX code does;
    # f = 0 (the obstacle centre) stands for θ_d = 0, i.e. f = (1, 0).
    zero_f = norm2 == 0
    fxs, fys = np.where(zero_f, 1.0, fx), np.where(zero_f, 0.0, fy)
    theta_e = np.arctan2(cos_th * fys - sin_th * fxs, cos_th * fxs + sin_th * fys)
    w_av = theta_d_dot + p.k_p * theta_e

    # Step 8: attraction to the target (eqs. 2-3).
    ex = x + p.l1 * cos_th - tx
    ey = y + p.l1 * sin_th - ty
    v_at = -p.k * (cos_th * ex + sin_th * ey)
    w_at = -p.k * (-sin_th * ex + cos_th * ey) / p.l1

    # Step 9: selection and saturation (a zero speed imposes no limit).
    v = np.where(avoid, np.asarray(p.speed, x.dtype), v_at)
    w = np.where(avoid, w_av, w_at)
    # Divided by the excess, as the JAX code does (docs/method.md step 9). A free attraction has no v bound;
    # a constant-speed avoidance divides v and w each by its own excess (clips them).
    v_max, w_max = x.dtype.type(p.v_max), x.dtype.type(p.w_max)
    if not p.attraction_saturated:
        v_max = np.where(avoid, v_max, x.dtype.type(np.inf))
    v_excess = np.maximum(1.0, np.where(v == 0, 0.0, _safe_div(np.abs(v), v_max, np.inf)))
    w_excess = np.maximum(1.0, np.where(w == 0, 0.0, _safe_div(np.abs(w), w_max, np.inf)))
    excess = np.maximum(v_excess, w_excess)
    if p.avoidance_constant_speed:
        v, w = v / np.where(avoid, v_excess, excess), w / np.where(avoid, w_excess, excess)
    else:
        v, w = v / excess, w / excess

    # Step 10: unicycle, explicit Euler.
    x_new = x + v * cos_th * p.dt
    y_new = y + v * sin_th * p.dt
    th_new = th + w * p.dt

    # Step 12: metrics at the new pose; its obstacle offsets are the next period's perceptions too.
    t = s["t"]
    t_new = t + 1
    dx_new, dy_new, d_ro_new = _offsets(x_new, y_new, c)
    gap = _clearance(d_ro_new, c, p)
    colliding = gap < 0
    reached = _norm(x_new - tx, y_new - ty) <= c["rt"]
    not_first = t > 0
    zero = np.zeros_like(rc)
    return {
        "x": x_new, "y": y_new, "th": th_new, "t": t_new,
        # Step 11: the carried decisions.
        "avoiding": avoid,
        "obstacle": np.where(avoid, k, -1).astype(np.int32),
        "direction": np.where(avoid, direction, zero),
        "rc": np.where(avoid, rc, zero),
        "w_prev": w,
        "reached": s["reached"] | reached,
        "reach_step": np.where(reached & ~s["reached"], t_new, s["reach_step"]),
        "collided": s["collided"] | colliding,
        "collision_step": np.where(colliding & ~s["collided"], t_new, s["collision_step"]),
        "penetration": np.where(colliding, np.maximum(s["penetration"], -gap), s["penetration"]),
        "min_clearance": np.minimum(s["min_clearance"], gap),
        "path_length": s["path_length"] + _norm(x_new - x, y_new - y),
        "switches": s["switches"] + (not_first & (avoid != s["avoiding"])),
        "avoid_steps": s["avoid_steps"] + avoid,
        "abs_w": s["abs_w"] + np.abs(w) * p.dt,
        "abs_dw": s["abs_dw"] + np.where(not_first, np.abs(w - s["w_prev"]), zero),
        "dx": dx_new, "dy": dy_new, "d_ro": d_ro_new,
    }


def _outcome(s: dict, c: dict, p: Params, dtype) -> Outcome:
    """method.md "Outcomes after a rollout", numpy arrays of shape (B,)."""
    reached, collided = s["reached"], s["collided"]
    nan = np.asarray(np.nan, dtype)
    return Outcome(
        reached=reached,
        collided=collided,
        collision_at_fault=collided & (s["collision_step"] > 0),  # standing obstacles: every contact after t = 0
        timed_out=~reached & ~collided,
        success=reached & ~collided,
        time_to_target=np.where(reached, s["reach_step"].astype(dtype) * p.dt, nan),
        collision_time=np.where(collided, s["collision_step"].astype(dtype) * p.dt, nan),
        penetration=s["penetration"],
        path_length=s["path_length"],
        min_clearance=s["min_clearance"],
        switches=s["switches"].astype(np.int32),
        time_avoiding=s["avoid_steps"].astype(dtype) * p.dt,
        abs_w=s["abs_w"],
        abs_dw=s["abs_dw"],
        final_distance=_norm(s["x"] - c["tx"], s["y"] - c["ty"]),
        steps=s["t"].astype(np.int32),
    )


def _take(arrays: dict, keep) -> dict:
    """The worlds `keep` (a mask or indices over B, the last axis) of every array."""
    return {name: a[..., keep] for name, a in arrays.items()}


def rollout(worlds: World, params: Params = Params(), num_steps: int | None = None,
            stop_when_done: bool = True, *, compact: bool = False, return_stats: bool = False):
    """Run `num_steps` periods (default `num_steps_for(params)`) of every world of a batched `World`.

    `worlds`: leaves with a leading axis B (numpy or anything `np.asarray` takes, e.g. from
    `orbital_jax.stack_worlds` or `orbital_jax.worlds.families.generate`); `params`: one scalar configuration.
    `stop_when_done`: leave the time loop as soon as every world is finished (the results are the same).
    `compact`: work only on the live worlds (finished ones leave the working arrays) instead of computing
    every world and freezing the finished ones with `np.where` (the results are the same).
    Returns the `Outcome` (numpy arrays of shape (B,), the worlds' float dtype), and with
    `return_stats=True` the pair (Outcome, {"steps": loop iterations run, "live_world_steps": periods
    computed for unfinished worlds, summed over the iterations}).
    """
    p = _scalar_params(params)
    n_max = math.floor(p.t_max / p.dt + 0.5)
    n = n_max if num_steps is None else int(num_steps)
    w, dtype = _read_worlds(worlds)
    c = _constants(w, p, dtype)
    s = _initial_state(w, c, p, dtype)
    constants = c
    iterations = live_steps = 0
    if compact:
        # The working arrays hold the live worlds only: a world that finishes has its final state copied
        # out and leaves them (a copy of every array, in the periods where some world finished).
        final = {name: s[name].copy() for name in _STATE}
        index = np.arange(s["x"].shape[0])  # the worlds of the working arrays
        finished = _finished(s, p, n_max)
        for _ in range(n):
            if finished.any():
                out = index[finished]
                for name in _STATE:
                    final[name][out] = s[name][finished]
                keep = ~finished
                index = index[keep]
                s, c = (_take(d, keep) for d in (s, c))
            if index.size == 0 and stop_when_done:
                break
            iterations += 1
            live_steps += index.size
            s = _period(s, c, p)
            finished = _finished(s, p, n_max)
        for name in _STATE:
            final[name][index] = s[name]
        s = final
    else:
        alive = ~_finished(s, p, n_max)
        for _ in range(n):
            if stop_when_done and not alive.any():
                break
            new = _period(s, c, p)
            iterations += 1
            live = int(np.count_nonzero(alive))
            live_steps += live
            all_alive = live == alive.shape[0]
            if not all_alive:  # freeze the finished worlds (their cached offsets are never used again)
                for name in _STATE:
                    new[name] = np.where(alive, new[name], s[name])
            s = new
            alive = ~_finished(s, p, n_max)
    result = _outcome(s, constants, p, dtype)
    if return_stats:
        return result, {"steps": iterations, "live_world_steps": live_steps}
    return result


__all__ = ["rollout"]
