"""NumPy baseline of the orbital obstacle-avoidance simulator, vectorised across worlds.

This is the yardstick for the benchmark: the method of docs/method.md (one control period, steps 1-12,
with the finishing rule, the initial state and the outcomes of that page) written the way a careful NumPy
user would write it for many worlds at once. Every step is one array operation over all worlds, on arrays
of shape (B,) and (B, N) for B worlds of N obstacle slots; the only Python loop is over time steps. There is
no loop over worlds or obstacles, no per-world branch (`np.where` selects, as in the JAX code), θ̇_d is the
analytic Jacobian formula of method.md step 7 (as `orbital_jax.reference` computes it), the saturation,
explicit Euler integration, freezing of finished worlds and running metrics (step 12) are those of the
page. It is kept honest by tests/test_numpy_baseline.py, which checks it world by world against the
plain-Python oracle `orbital_jax.reference` and against the JAX batch.

What a NumPy user would also do, and this module does (none of it changes a result):
- leave the time loop once every world is finished (`stop_when_done`);
- compute what does not move once per world (R_I, D_TO, masks), and reuse the obstacle offsets and
  distances measured at the new pose for the clearance (step 12) as the next period's perceptions (step 1);
- compute D_PRO (used only to break exact Rule 1 ties) and the tie-breaking keys only for the worlds, if
  any, whose smallest nearness is an exact tie (a subset operation, not a loop);
- branch in Python on the configuration (one scalar `Params` for the whole batch: orbital or reactive
  activation, rule switches), never on a world;
- optionally (`compact=True`) drop finished worlds from the working arrays instead of freezing them with
  `np.where`, so that the work per step follows the number of live worlds.

Singular points are guarded like the JAX code (robot on an obstacle centre: θ_d = θ̇_d = 0; robot on the
target: D_PRO = D_RO and λ = 0; zero speeds impose no saturation limit), with safe denominators, so no
NaN and no floating-point warning is produced. The dtype follows the worlds (float64 or float32): the
parameters enter as Python scalars, which NumPy treats as weakly typed.
"""

from __future__ import annotations

import math

import numpy as np

from .types import FLAG_NAMES, PARAM_NAMES, Outcome, Params, World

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
    return Params(**values)


def _read_worlds(worlds: World):
    """The batched World as numpy arrays of one float dtype, and the per-world constants of the method."""
    start = np.asarray(worlds.start)
    dtype = np.result_type(start.dtype, np.float32) if np.issubdtype(start.dtype, np.floating) else np.float64
    start = start.astype(dtype, copy=False)
    if start.ndim != 2:
        raise ValueError(f"expected a batched World (leading axis B): start has shape {start.shape}")
    obstacles = np.asarray(worlds.obstacles).astype(dtype, copy=False)
    valid = np.asarray(worlds.valid, dtype=bool)
    target = np.asarray(worlds.target).astype(dtype, copy=False)
    b = start.shape[0]
    world = {
        "heading": np.broadcast_to(np.asarray(worlds.heading).astype(dtype, copy=False), (b,)),
        "px": start[:, 0], "py": start[:, 1],
        "tx": target[:, 0], "ty": target[:, 1],
        "rt": np.broadcast_to(np.asarray(worlds.target_radius).astype(dtype, copy=False), (b,)),
        "cx": obstacles[..., 0], "cy": obstacles[..., 1], "ro": obstacles[..., 2], "valid": valid,
    }
    return world, dtype


def _constants(w: dict, p: Params, dtype) -> dict:
    """Per-world arrays that do not change during a run. Padding slots are folded into the radii: R_I = −inf
    (never constrains) and R_O = −inf in the clearance (+inf gap: never collides, never the minimum)."""
    valid = w["valid"]
    r_infl = p.robot_radius + w["ro"] + p.margin  # step 1, R_I = R_R + R_O + margin
    neg_inf = np.array(-np.inf, dtype)
    return {
        "cx": w["cx"], "cy": w["cy"], "ro": w["ro"],
        "ro_gap": np.where(valid, w["ro"], neg_inf),
        "r_infl": np.where(valid, r_infl, neg_inf),
        "d_to": np.hypot(w["tx"][:, None] - w["cx"], w["ty"][:, None] - w["cy"]),
        "tx": w["tx"], "ty": w["ty"], "rt": w["rt"],
    }


def _offsets(x, y, c: dict):
    """c − p for every obstacle and D_RO = |p − c|, (B, N)."""
    dx = c["cx"] - x[:, None]
    dy = c["cy"] - y[:, None]
    return dx, dy, np.hypot(dx, dy)


def _clearance(d_ro, c: dict, p: Params):
    """Step 12: min over valid obstacles of |p − c_i| − R_R − R_O,i (+inf with no valid obstacle)."""
    return np.min(d_ro - p.robot_radius - c["ro_gap"], axis=1, initial=np.inf)


def _initial_state(w: dict, c: dict, p: Params, dtype) -> dict:
    """method.md "Initial state"."""
    b = w["px"].shape[0]
    x, y = w["px"].copy(), w["py"].copy()
    dx, dy, d_ro = _offsets(x, y, c)
    gap = _clearance(d_ro, c, p).astype(dtype, copy=False)
    collided = gap < 0
    reached = np.hypot(x - c["tx"], y - c["ty"]) <= c["rt"]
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
    masked = np.where(candidates, nearness, np.inf)
    k = np.argmin(masked, axis=1)
    rows = np.arange(k.shape[0])
    best = masked[rows, k]
    tied = avoid & (np.count_nonzero(masked == best[:, None], axis=1) > 1)
    if tied.any():  # exact ties are rare: break them on the few worlds that have one
        r = np.flatnonzero(tied)
        cand = candidates[r] & (masked[r] == best[r, None])
        dx, dy, d_ro = s["dx"][r], s["dy"][r], s["d_ro"][r]
        cross = np.abs(ux[r, None] * dy - uy[r, None] * dx)
        d_pro = np.where(length[r, None] == 0, d_ro, _safe_div(cross, length[r, None]))
        for key in (d_pro, c["d_to"][r]):
            key_best = np.min(np.where(cand, key, np.inf), axis=1)
            cand = cand & (key == key_best[:, None])
        k = k.copy()
        k[r] = np.argmax(cand, axis=1)
    return k, rows


def _period(s: dict, c: dict, p: Params) -> dict:
    """One control period (method.md steps 1-12) for every world of `s`; the caller freezes finished ones."""
    x, y, th = s["x"], s["y"], s["th"]
    dx, dy, d_ro = s["dx"], s["dy"], s["d_ro"]
    tx, ty = c["tx"], c["ty"]

    # Steps 1-2: perceptions and Algorithm 1 (padding slots have R_I = −inf).
    ux, uy = tx - x, ty - y
    length = np.hypot(ux, uy)
    if p.orbital:
        len2 = ux * ux + uy * uy
        dot = dx * ux[:, None] + dy * uy[:, None]
        lam = np.clip(_safe_div(dot, len2[:, None]), 0.0, 1.0)
        if not length.all():  # robot exactly on the target: the segment is the point p
            lam = np.where(length[:, None] == 0, 0.0, lam)
        d_seg = np.hypot(x[:, None] + lam * ux[:, None] - c["cx"], y[:, None] + lam * uy[:, None] - c["cy"])
        candidates = d_seg <= c["r_infl"]
    else:
        candidates = d_ro <= c["r_infl"]
    avoid = candidates.any(axis=1)

    # Step 3: Rule 1.
    nearness = d_ro - c["r_infl"] if p.rule1_edge else d_ro
    k, rows = _rule1(candidates, nearness, s, c, ux, uy, length, avoid)
    ckx, cky = c["cx"][rows, k], c["cy"][rows, k]

    # Step 4: obstacle frame (eq. 12).
    alpha = np.arctan2(ty - cky, tx - ckx)
    ca, sa = np.cos(alpha), np.sin(alpha)
    xs, ys = x - ckx, y - cky  # also the limit-cycle coordinates of step 7
    x_o = ca * xs + sa * ys
    y_o = -sa * xs + ca * ys

    # Step 5: direction (Rule 2).
    fresh = np.where(y_o >= 0, 1.0, -1.0).astype(x.dtype)
    direction = np.where(s["avoiding"], s["direction"], fresh) if p.rule2 else fresh

    # Step 6: radius (Rule 3, Algorithm 2 lines 1-7).
    rc_attract = (p.robot_radius + c["ro"][rows, k] + p.margin) - (p.xi if p.rule3 else 0.0)
    same = s["avoiding"] & (s["obstacle"] == k)
    rc = np.where(x_o <= 0, rc_attract, np.where(same, s["rc"] + p.rc_growth * p.dt, rc_attract))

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
    theta_d = np.arctan2(fy, fx)  # atan2(0, 0) = 0: θ_d = 0 on the obstacle centre, as method.md says
    err = theta_d - th
    theta_e = np.arctan2(np.sin(err), np.cos(err))
    w_av = theta_d_dot + p.k_p * theta_e

    # Step 8: attraction to the target (eqs. 2-3).
    ex = x + p.l1 * cos_th - tx
    ey = y + p.l1 * sin_th - ty
    v_at = -p.k * (cos_th * ex + sin_th * ey)
    w_at = -p.k * (-sin_th * ex + cos_th * ey) / p.l1

    # Step 9: selection and saturation.
    v = np.where(avoid, np.asarray(p.speed, x.dtype), v_at)
    w = np.where(avoid, w_av, w_at)
    scale = np.minimum(1.0, np.minimum(_safe_div(p.v_max, np.abs(v), np.inf), _safe_div(p.w_max, np.abs(w), np.inf)))
    v, w = scale * v, scale * w

    # Step 10: unicycle, explicit Euler.
    x_new = x + v * cos_th * p.dt
    y_new = y + v * sin_th * p.dt
    th_new = th + w * p.dt

    # Step 12: metrics at the new pose; the offsets are the next period's perceptions too.
    t = s["t"]
    t_new = t + 1
    dx_new, dy_new, d_ro_new = _offsets(x_new, y_new, c)
    gap = _clearance(d_ro_new, c, p)
    colliding = gap < 0
    reached = np.hypot(x_new - tx, y_new - ty) <= c["rt"]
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
        "path_length": s["path_length"] + np.hypot(x_new - x, y_new - y),
        "switches": s["switches"] + (not_first & (avoid != s["avoiding"])),
        "avoid_steps": s["avoid_steps"] + avoid,
        "abs_w": s["abs_w"] + np.abs(w) * p.dt,
        "abs_dw": s["abs_dw"] + np.where(not_first, np.abs(w - s["w_prev"]), zero),
        "dx": dx_new, "dy": dy_new, "d_ro": d_ro_new,
    }


def _outcome(s: dict, c: dict, p: Params, dtype) -> Outcome:
    """method.md "Outcomes after a rollout", numpy arrays of shape (B,)."""
    reached, collided = s["reached"], s["collided"]
    minus_one = np.asarray(-1.0, dtype)
    return Outcome(
        reached=reached,
        collided=collided,
        timed_out=~reached & ~collided,
        success=reached & ~collided,
        time_to_target=np.where(reached, s["reach_step"].astype(dtype) * p.dt, minus_one),
        collision_time=np.where(collided, s["collision_step"].astype(dtype) * p.dt, minus_one),
        penetration=s["penetration"],
        path_length=s["path_length"],
        min_clearance=s["min_clearance"],
        switches=s["switches"].astype(np.int32),
        time_avoiding=s["avoid_steps"].astype(dtype) * p.dt,
        abs_w=s["abs_w"],
        abs_dw=s["abs_dw"],
        final_distance=np.hypot(s["x"] - c["tx"], s["y"] - c["ty"]),
        steps=s["t"].astype(np.int32),
    )


def rollout(worlds: World, params: Params = Params(), num_steps: int | None = None,
            stop_when_done: bool = True, *, compact: bool = False, return_stats: bool = False):
    """Run `num_steps` periods (default `num_steps_for(params)`) of every world of a batched `World`.

    `worlds`: leaves with a leading axis B (numpy or anything `np.asarray` takes, e.g. from
    `orbital_jax.stack_worlds` or `orbital_jax.worlds.generate`); `params`: one scalar configuration.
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
        final = {name: s[name].copy() for name in _STATE}
        index = np.arange(s["x"].shape[0])
        live = ~_finished(s, p, n_max)
        if not live.all():
            index = index[live]
            s, c = ({name: a[live] for name, a in d.items()} for d in (s, c))
        for _ in range(n):
            if index.size == 0:
                if stop_when_done:
                    break
                iterations += 1
                continue
            s = _period(s, c, p)
            iterations += 1
            live_steps += index.size
            done = _finished(s, p, n_max)
            if done.any():
                out = index[done]
                for name in _STATE:
                    final[name][out] = s[name][done]
                keep = ~done
                index = index[keep]
                s, c = ({name: a[keep] for name, a in d.items()} for d in (s, c))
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
            live_steps += int(np.count_nonzero(alive))
            for name in _STATE:  # freeze the finished worlds (their cached offsets are never used again)
                new[name] = np.where(alive, new[name], s[name])
            s = new
            alive = ~_finished(s, p, n_max)
    result = _outcome(s, constants, p, dtype)
    if return_stats:
        return result, {"steps": iterations, "live_world_steps": live_steps}
    return result


__all__ = ["rollout"]
