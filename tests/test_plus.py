"""The orbital-plus mechanisms (orbital_jax.method.plus_mechanisms, control.tangent_approach; docs/method.md, "Beyond the
paper") one at a time, in float64: the world's groups and margins against the reference and against
their definitions, the speed bound of safe tracking against the geometry of the Euler step, the tangent
approach's θ̇_d against a finite difference and its continuity with the limit cycle on the orbit."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax.method import control
from orbital_jax.method import plus_mechanisms as plus
from orbital_jax.reference import engine as reference
from orbital_jax.reference import laws
from orbital_jax.survey.modes import MODES
from orbital_jax.worlds import families as worlds

PLUS = oj.Params().replace(**MODES["orbital-plus"])


@pytest.fixture(scope="module")
def family_worlds():
    """8 worlds of each of the paper, dense and u-trap families (float64 numpy), one family per entry."""
    with jax.enable_x64(True):
        return {f: jax.tree.map(np.asarray, worlds.generate(3, np.arange(8), f, 15)) for f in ("paper", "dense", "u-trap")}


def test_geometry_matches_reference_and_its_definition(family_worlds):
    params = PLUS
    robot, need = float(params.robot_radius), 2 * float(params.robot_radius) + float(params.pass_clearance)
    with jax.enable_x64(True):
        for family, batch in family_worlds.items():
            geom = jax.tree.map(np.asarray, jax.vmap(lambda w: plus.geometry(w, params))(batch))
            for i in range(len(batch.heading)):
                world = jax.tree.map(lambda a: a[i], batch)
                ref = reference.geometry(reference.read_world(world), reference.read_params(params))
                valid = np.flatnonzero(world.valid)
                assert {int(j): int(geom.group[i][j]) for j in valid} == ref.group, (family, i)
                for j in valid:
                    assert geom.margin[i][j] == pytest.approx(ref.margin[j], abs=1e-12)
                # Joined pairs share a group; circles of influence of pairs the robot can pass are at most tangent.
                o = world.obstacles
                for a in valid:
                    for b in valid[valid > a]:
                        gap = math.dist(o[a, :2], o[b, :2]) - o[a, 2] - o[b, 2]
                        if gap < need:
                            assert geom.group[i][a] == geom.group[i][b]
                        else:
                            r_a = robot + o[a, 2] + geom.margin[i][a]
                            r_b = robot + o[b, 2] + geom.margin[i][b]
                            assert r_a + r_b <= math.dist(o[a, :2], o[b, :2]) + 1e-9
                            assert geom.margin[i][a] >= 0.5 * float(params.pass_clearance) - 1e-12
        # Groups really differ somewhere: the crowded families have joined pairs and several groups.
        groups = jax.vmap(lambda w: plus.geometry(w, params))(family_worlds["dense"]).group
        assert len(np.unique(np.asarray(groups)[0])) > 1


def test_safe_speed_ends_every_step_outside_every_obstacle():
    """Random poses, headings and speeds around random obstacles: the bounded step p → p + v dt h never
    enters a disc R_O + R_R (checked at 200 points along the segment); where the speed is not cut, the
    unbounded step did not enter one and w is untouched; where it is cut, |w| ≤ w_max; and the reference
    gives the same (v, w)."""
    rng = np.random.default_rng(0)
    params = PLUS
    rho_pad = float(params.robot_radius)
    cut = 0
    with jax.enable_x64(True):
        for trial in range(150):
            obstacles = np.column_stack([rng.uniform(-3, 3, (6, 2)), rng.uniform(0.3, 0.8, 6)])
            p = rng.uniform(-3, 3, 2)
            gaps = np.hypot(*(obstacles[:, :2] - p).T) - obstacles[:, 2] - rho_pad
            if gaps.min() <= 0:
                continue  # the bound keeps a robot outside; it cannot take one out
            theta, v = rng.uniform(-np.pi, np.pi), rng.uniform(-0.5, 0.5) * 60  # up to 3 m in one period
            direction = float(rng.choice([-1.0, 0.0, 1.0]))
            world = oj.make_world(p, [10.0, 10.0], obstacles, heading=theta)
            heading = jnp.array([math.cos(theta), math.sin(theta)])
            v_safe, w_safe = plus.safe_speed(jnp.float64(v), jnp.float64(0.3), jnp.asarray(p), heading,
                                             jnp.float64(direction), world, params)
            v_safe, w_safe = float(v_safe), float(w_safe)
            assert abs(v_safe) <= abs(v) and v_safe * v >= 0
            s = np.linspace(0, 1, 200)[:, None]
            path = p + s * v_safe * float(params.dt) * np.array([math.cos(theta), math.sin(theta)])
            distance = np.hypot(path[:, None, 0] - obstacles[:, 0], path[:, None, 1] - obstacles[:, 1])
            assert np.all(distance > obstacles[:, 2] + rho_pad), trial
            unbounded = p + s * v * float(params.dt) * np.array([math.cos(theta), math.sin(theta)])
            would_enter = np.any(np.hypot(unbounded[:, None, 0] - obstacles[:, 0],
                                          unbounded[:, None, 1] - obstacles[:, 1]) < obstacles[:, 2] + rho_pad)
            if v_safe != v:
                cut += 1
                assert abs(w_safe) <= float(params.w_max)
            else:
                assert not would_enter and w_safe == 0.3
            ref = laws.safe_speed(v, 0.3, tuple(p), theta, int(direction), reference.read_world(world),
                                       reference.read_params(params))
            assert ref == pytest.approx((v_safe, w_safe), abs=1e-12)
    assert cut > 10  # the bound did bind in many trials


def test_tangent_approach_turn_rate_is_the_derivative_of_its_heading():
    """θ̇_d of the tangent approach (K_p = 0 gives w = θ̇_d) against a central difference of θ_d along
    ṗ = speed · h; on the orbit its heading is the limit cycle's (eq. 7), for both directions."""
    params = PLUS
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        for _ in range(50):
            rc, direction = rng.uniform(1.0, 2.0), float(rng.choice([-1.0, 1.0]))
            rel = rng.uniform(-6, 6, 2)
            if np.hypot(*rel) < rc + 0.2:
                continue
            theta = rng.uniform(-np.pi, np.pi)
            h = np.array([math.cos(theta), math.sin(theta)])
            w, theta_e = control.tangent_approach(jnp.asarray(rel), jnp.asarray(h), rc, direction, params, 0.0)

            def theta_d(r):
                d = np.hypot(*r)
                return math.atan2(-r[1], -r[0]) + direction * math.asin(rc / d)

            eps = 1e-6
            step = float(params.speed) * h * eps
            numeric = (theta_d(rel + step) - theta_d(rel - step)) / (2 * eps)
            assert float(w) == pytest.approx(numeric, abs=1e-6)
            assert float(theta_e) == pytest.approx(laws.wrap(theta_d(rel) - theta), abs=1e-9)
        for angle in np.linspace(-3, 3, 7):
            rel = 1.5 * np.array([math.cos(angle), math.sin(angle)]) * (1 + 1e-9)
            for direction in (-1.0, 1.0):
                on_cycle = float(control.desired_heading(jnp.asarray(rel), 1.5, direction))
                _, theta_e = control.tangent_approach(jnp.asarray(rel), jnp.array([1.0, 0.0]), 1.5, direction,
                                                      params, 0.0)
                assert float(theta_e) == pytest.approx(laws.wrap(on_cycle), abs=1e-4)
