"""Uncertainty (`orbital_jax.sim.noise`, `orbital_jax.sim.motion`, docs/robustness.md): a noise level of zero is the
noiseless run exactly, noisy runs are reproducible whatever the chunk, slot, device and repetition, the
compiled simulator agrees in float64 with the plain reference fed the same draws (every noise, a sensing
range and moving obstacles, for every planner family), moving obstacles reflect at their bounds and are
collided with where they stand, and no output of a noisy survey is NaN or infinite where it must not be.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import orbital_jax as oj
from orbital_jax.core.types import ROBUST_MECHANISMS, Motion, make_world
from orbital_jax.planners import Decision, robust
from orbital_jax.reference import engine as reference
from orbital_jax.sim import motion, noise
from orbital_jax.sim.simulate import planner_for
from orbital_jax.survey import engine as survey
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds import worldfile

# Every perturbation at once, at levels that change the runs but leave most of them reaching.
NOISY = dict(obstacle_noise=0.05, radius_noise=0.05, pose_noise=0.03, heading_noise=0.02, v_noise=0.02,
             w_noise=0.05, sensing_range=4.0)


def _paper(count, speed=0.0, seed=3):
    return worlds.generate(seed, np.arange(count), worlds.make_family("paper", obstacle_speed=speed))


def _world(batch, i):
    return jax.tree.map(lambda a: np.asarray(a)[i], batch)


def test_resolve_compiles_in_only_what_the_params_switch_on():
    assert noise.resolve(oj.Params()) == noise.Noise()
    assert noise.resolve(oj.Params(v_noise=0.1)) == noise.Noise(actuator=True)
    assert noise.resolve(oj.Params(sensing_range=3.0)) == noise.Noise(range=True)
    stacked = survey.stack_params(survey.make_configs(oj.Params(), ["orbital"], {"heading_noise": [0.0, 0.1]}),
                                  np.float32)
    assert noise.resolve(stacked) == noise.Noise(pose=True)


def test_draws_refuse_a_threefry_that_is_not_partitionable():
    """With jax_threefry_partitionable off, a world's draws would depend on how many slots it shares a
    program with: they are refused, not silently different."""
    previous = jax.config.jax_threefry_partitionable
    jax.config.update("jax_threefry_partitionable", False)
    try:
        with pytest.raises(RuntimeError, match="jax_threefry_partitionable"):
            noise.draws(jnp.zeros(2, jnp.uint32), 0, 4, jnp.float32)
    finally:
        jax.config.update("jax_threefry_partitionable", previous)


def test_draws_are_per_group_streams_and_batch_like_single_worlds():
    keys = noise.world_key(0, np.arange(3))
    one = noise.draws(keys[1], 7, 5, np.float32)
    alone = noise.draws(keys[1], 7, 5, np.float32, noise.Noise(actuator=True))
    assert alone.centre is None and np.array_equal(alone.actuator, one.actuator)  # a group's draws are its own
    batched = noise.draws(keys.T, np.full(3, 7), 5, np.float32)  # batch axes last, as in the survey
    assert np.array_equal(batched.centre[..., 1], one.centre) and np.array_equal(batched.pose[..., 1], one.pose)
    assert not np.array_equal(noise.draws(keys[1], 8, 5, np.float32).pose, one.pose)  # redrawn every period
    assert np.array_equal(noise.world_key(0, 4), worlds.generate(0, np.array([4])).key[0])


def test_a_zero_noise_level_in_a_noisy_program_is_the_noiseless_run():
    """One survey runs every planner noiseless and with every perturbation on, so one program per planner
    computes every perturbation; its noiseless rows equal, column by column and bit for bit, those of
    the survey without noise (the noiseless program)."""
    batch = _paper(6)
    modes = ["orbital", "apf", "dwa"]
    clean = survey.run(survey.slicer(batch), 6, survey.make_configs(oj.Params(), modes), progress=False)
    configs = survey.make_configs(oj.Params(), modes) + survey.make_configs(oj.Params(**NOISY), modes)
    noisy = survey.run(survey.slicer(batch), 6, configs, progress=False)
    assert noise.resolve(survey.stack_params(configs, np.float32)) == noise.ALL
    for name in clean:
        np.testing.assert_array_equal(noisy[name][:3], clean[name], err_msg=name)
    assert not np.array_equal(noisy["path_length"][3:], clean["path_length"])  # the noise does act


@pytest.fixture(scope="module")
def noisy_configs():
    return survey.make_configs(oj.Params(**NOISY), ["orbital", "reactive"])


def test_noisy_runs_are_the_same_whatever_the_chunk_slots_devices_and_repetition(noisy_configs):
    batch = _paper(20, speed=0.1)
    runs = [survey.run(survey.slicer(batch), 20, noisy_configs, progress=False, chunk=chunk, slots=slots,
                       min_slots=min(slots, 8), devices=devices)
            for chunk, slots, devices in ((7, 8, 1), (64, 16, 2), (7, 8, 1))]  # chunk, slots and devices changed
    for other in runs[1:]:
        for name in runs[0]:
            np.testing.assert_array_equal(other[name], runs[0][name], err_msg=name)


def _reference_agreement(mode, planner, count, num_steps, speed=0.1):
    """Max pose difference over `count` worlds between the compiled rollout (x64) and the reference, both
    with every noise, a 4 m sensing range and obstacles moving at `speed`; and whether outcomes agree."""
    params = oj.Params(**NOISY).replace(**survey.MODES[mode])
    with jax.enable_x64(True):
        batch = _paper(count, speed)
        out, traj = _batched(num_steps, planner_for(params, planner))(batch, params)
        out, traj = jax.tree.map(np.asarray, (out, traj))
        gaps, agree = [], []
        for i in range(count):
            ref, ref_traj = reference.rollout(_world(batch, i), params, num_steps, True, planner)
            gaps.append(np.abs(traj.pose[i] - ref_traj.pose).max())
            agree.append((bool(out.reached[i]), bool(out.collided[i]), bool(out.collision_at_fault[i]),
                          int(out.steps[i])) == (ref.reached, ref.collided, ref.collision_at_fault, ref.steps))
    return max(gaps), all(agree)


@functools.cache
def _batched(num_steps, planner):
    return jax.jit(jax.vmap(lambda w, p: oj.rollout(w, p, num_steps, record=True, planner=planner,
                                                    noise=noise.ALL), in_axes=(0, None)))


# The potential field's heading rate is a forward-mode derivative in JAX and a hand-written Jacobian in the
# reference: they round differently (4e-9 over these runs). The robust planner's pose filter inverts its
# 3 × 3 matrix by the adjugate in JAX and by Gauss–Jordan in the reference (2.5e-9 over these runs); the
# others agree to the last digits.
@pytest.mark.parametrize("mode, planner, tolerance", [("orbital", "orbital", 1e-9), ("orbital-plus", "orbital", 1e-9),
                                                      ("orbital-rule2-overlap", "orbital", 1e-9),
                                                      ("orbital-robust", "robust", 1e-8),
                                                      ("orbital-robust-no-estimation", "robust", 1e-8),
                                                      ("apf", "apf", 1e-6), ("dwa", "dwa", 1e-9)])
def test_the_reference_fed_the_same_draws_agrees_in_float64(mode, planner, tolerance):
    gap, agree = _reference_agreement(mode, planner, count=4, num_steps=250 if planner != "dwa" else 120)
    assert agree
    assert gap < tolerance


def test_with_every_robust_switch_off_the_robust_planner_is_orbital_plus_bit_for_bit():
    """With every noise, a 4 m range and moving obstacles: the same trajectories, period by period (the
    programs of the reference checks above, already compiled)."""
    params = oj.Params(**NOISY).replace(**survey.MODES["orbital-plus"], **{m: False for m in ROBUST_MECHANISMS})
    with jax.enable_x64(True):  # as `_reference_agreement`, whose programs these are
        batch = _paper(4, 0.1)
        got = _batched(250, robust.Robust())(batch, params)[1]
        want = _batched(250, planner_for(params, "orbital"))(batch, params)[1]
    for name in ("pose", "v", "w", "obstacle", "direction", "rc"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_moving_centres_reflect_at_the_bounds_and_keep_their_speed():
    rng = np.random.default_rng(0)
    centres = rng.uniform(10, 26, (40, 2))
    velocity = rng.normal(0, 0.3, (40, 2))
    velocity[:3] = 0.0  # standing obstacles in a moving world stay exactly put
    m = Motion(velocity, np.array([10.0, 10.0, 26.0, 26.0]))
    with jax.enable_x64(True):
        path = np.stack([np.asarray(motion.centres_at(centres, m, 0.1 * t)) for t in range(600)])
    assert np.all((path >= 10.0 - 1e-9) & (path <= 26.0 + 1e-9))
    assert np.array_equal(path[:, :3], np.broadcast_to(centres[:3], (600, 3, 2)))
    step = np.abs(np.diff(path, axis=0))  # per axis, |Δ| = |v| dt except across a reflection
    assert np.mean(np.isclose(step, 0.1 * np.abs(velocity), atol=1e-9)) > 0.95
    scene = reference.read_world(make_world((11, 11), (25, 25), np.c_[centres, np.full(40, 0.3)], velocities=velocity,
                                            bounds=(10, 10, 26, 26)))
    for t in (0, 137, 599):
        moved = reference.obstacles_at(scene, t, reference.read_params(oj.Params()))
        np.testing.assert_allclose([o[1:3] for o in moved.obstacles], path[t], atol=1e-9)


def test_a_moving_obstacle_is_collided_with_where_it_stands():
    """A robot facing away from an obstacle that drives into it: the collision is judged against the
    moving disc (the standing one never touches the robot), by the compiled simulator and the reference."""
    world = make_world((11.0, 11.0), (25.0, 11.0), [[5.0, 11.0, 0.5]], heading=math.pi / 2,
                       velocities=[[1.0, 0.0]])
    params = oj.Params(t_max=20.0)
    still = dataclasses.replace(world, motion=None)
    assert not bool(oj.rollout(still, params, 200).collided)
    out = oj.rollout(world, params, 200)
    ref = reference.rollout(world, params, 200)
    assert bool(out.collided) and ref.collided
    assert float(out.collision_time) == pytest.approx(ref.collision_time)
    # it was caught from behind: where the robot stood a period before, the disc touches it too
    assert not bool(out.collision_at_fault) and not ref.collision_at_fault


@dataclasses.dataclass(frozen=True)
class _Straight:
    """A planner that drives straight on at speed v (0: stands still)."""

    v: float

    def init(self, world, params):
        return ()

    def remap(self, memory, world, params):
        return memory

    def act(self, memory, sense, state, world, params):
        return Decision.command(self.v + jnp.zeros_like(sense.theta), 0.0), memory


@pytest.mark.parametrize("speed, at_fault", [(0.0, True), (2.0, False)])
def test_a_collision_is_at_fault_when_the_robots_own_step_made_the_contact(speed, at_fault):
    """Driving into an obstacle that stands (or moves, unseen, at 0 m/s) is the robot's fault; standing
    still while one drives in at 2 m/s is not (`collision_at_fault`, docs/reference.md)."""
    params = oj.Params(t_max=10.0)
    moving = make_world((11.0, 11.0), (25.0, 11.0), [[15.0, 11.0, 0.5]], velocities=[[-speed, 0.0]])
    for world, planner in ((moving, _Straight(0.5 if at_fault else 0.0)),
                           (dataclasses.replace(moving, motion=None), _Straight(0.5))):
        out = oj.rollout(world, params, 100, planner=planner)
        assert bool(out.collided)
        assert bool(out.collision_at_fault) == (at_fault or world.motion is None)


def test_record_carries_the_moving_obstacles():
    batch = _paper(1, speed=0.2)
    _, traj = oj.rollout(_world(batch, 0), oj.Params(t_max=5.0), 50, record=True)
    assert traj.obstacles.shape == (50, 25, 3)
    assert not np.allclose(traj.obstacles[0, :, :2], traj.obstacles[-1, :, :2])
    _, still = oj.rollout(_world(_paper(1), 0), oj.Params(t_max=5.0), 50, record=True)
    assert still.obstacles is None


def test_world_files_carry_velocities_bounds_and_noise_keys():
    world = {"id": 5, "start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, 0.5, 0.1, -0.2], [14, 20, 0.4]],
             "bounds": [10, 10, 26, 26]}
    text = json.dumps({"params": {"sensing_range": None, "v_noise": 0.1}, "worlds": [world]})
    params, (built,) = worldfile.loads(text, seed=9)
    assert params.sensing_range == math.inf and params.v_noise == 0.1
    np.testing.assert_array_equal(built.motion.velocity, [[0.1, -0.2], [0.0, 0.0]])
    assert np.array_equal(built.key, noise.world_key(9, 5))  # the seed's key of the world's id
    again = worldfile.world_to_json(built, id=5, with_key=True)
    assert again["obstacles"][0] == [18, 18, 0.5, 0.1, -0.2] and again["bounds"] == [10, 10, 26, 26]
    _, (replayed,) = worldfile.loads(json.dumps({"worlds": [again]}), seed=0)
    assert np.array_equal(replayed.key, built.key)  # a written key wins over the seed's
    assert worldfile.params_to_json(oj.Params())["sensing_range"] is None


@pytest.mark.parametrize("change, message", [
    ({"bounds": [10, 10, 5, 26]}, "x_min < x_max"),
    ({"obstacles": [[18, 18, 0.5, 0.1]]}, "[x, y, r, vx, vy]"),
    ({"obstacles": [[30, 18, 0.5, 0.1, 0.0]], "bounds": [10, 10, 26, 26]}, "start inside 'bounds'"),
    ({"bounds": [10, 10, 26, 26]}, "without a moving obstacle"),
    ({"noise_key": [1, -2]}, "two integers"),
])
def test_bad_motion_or_key_fields_are_one_clear_error(change, message):
    world = {"start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, 0.5]], **change}
    with pytest.raises(worldfile.WorldFileError, match=message.replace("[", r"\[").replace("]", r"\]")):
        worldfile.loads(json.dumps({"worlds": [world]}))


def test_bad_noise_params_are_refused():
    with pytest.raises(worldfile.WorldFileError, match="must be >= 0"):
        worldfile.parse_param_value("pose_noise", -0.1)
    with pytest.raises(worldfile.WorldFileError, match="must be > 0"):
        worldfile.parse_param_value("sensing_range", 0.0)
    with pytest.raises(ValueError, match="obstacle_speed"):
        worlds.make_family("paper", obstacle_speed=-1.0)


def test_a_noisy_survey_has_finite_outputs(noisy_configs):
    """Every noise at once (and at a large level), moving obstacles: the per-world outputs are finite
    where they are defined (times are NaN exactly where the event did not happen). The closing note of
    the uncertainty issue states the same check over 10^5 worlds (docs/robustness.md)."""
    loud = survey.make_configs(oj.Params(**{k: 4 * v for k, v in NOISY.items() if k != "sensing_range"}),
                               ["orbital", "apf"])
    r = survey.run(survey.slicer(_paper(32, speed=0.2)), 32, noisy_configs + loud, progress=False)
    for name, column in r.items():
        if name == "time_to_target":
            assert np.array_equal(np.isnan(column), ~r["reached"])
        elif name == "collision_time":
            assert np.array_equal(np.isnan(column), ~r["collided"])
        elif column.dtype.kind == "f":
            assert np.all(np.isfinite(column)), name
