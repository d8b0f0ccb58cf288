"""The survey: determinism, chunk-size independence, world-file round trip, bad input, compile once."""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import survey as cli
from orbital_jax import Params, init_state, num_steps_for, rollout, step
from orbital_jax.core import traces
from orbital_jax.core.types import OUTCOME_NAMES, stack_worlds
from orbital_jax.outputs import comparison, runs_table
from orbital_jax.sim.metrics import outcome
from orbital_jax.sim.noise import Noise
from orbital_jax.survey import engine as survey
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds.worldfile import (
    WorldFileError,
    build,
    build_batch,
    dumps,
    iter_dumps,
    params_to_json,
    world_to_json,
)

# Small, fast runs: 100 s horizon, shared shapes so the compiled chunk program is reused across tests.
FAST = ["--param", "t_max=100", "--no-progress", "--chunk", "16"]


def _run(tmp_path, name, *flags):
    out = tmp_path / name
    status = cli.main(["--out", str(out), *FAST, *flags])
    return status, out


def test_same_seed_gives_byte_identical_runs_csv(tmp_path, capsys):
    capsys.readouterr()
    s1, a = _run(tmp_path, "a", "--worlds", "24", "--seed", "5")
    lines = capsys.readouterr().out.splitlines()  # the paper's modes on its worlds: its numbers beside them
    assert lines[0].startswith("24 worlds of the paper family, seed 5: obstacles=25 ")
    assert "paper (§VI), beside orbital and reactive: success 100.0 % in every run" in lines
    assert any(line.startswith("time gain orbital vs reactive (all worlds): ") and line.endswith("; paper 6.0 %")
               for line in lines)
    s2, b = _run(tmp_path, "b", "--worlds", "24", "--seed", "5")
    s3, c = _run(tmp_path, "c", "--worlds", "24", "--seed", "6")
    assert s1 == s2 == s3 == 0
    assert (a / "runs.csv").read_bytes() == (b / "runs.csv").read_bytes()
    assert (a / "runs.csv").read_bytes() != (c / "runs.csv").read_bytes()
    summary = json.loads((a / "summary.json").read_text())
    assert summary["run"]["seed"] == 5 and summary["configs"]["orbital"]["worlds"] == 24
    assert set(summary["paired"]["all worlds"]) >= {"mean_gain", "ci95", "orbital_faster"}


def test_batched_step_pairs_each_slot_with_its_world_and_params():
    """`step` on a batch with the slot axis last, with as many slots as obstacles (so that an obstacle
    axis taken for the slot axis would still broadcast) and different numbers and flags in every slot,
    equals the one-world rollouts (float64)."""
    slots, num_steps = 8, 600
    base = Params(t_max=60.0)
    configs = [base.replace(orbital=bool(i % 2), rule1_edge=bool(i % 3), rule2=i % 4 < 2, v_max=0.5 + 0.05 * i,
                            w_max=1.5 + 0.1 * i, robot_radius=0.6 + 0.05 * i, margin=0.3 + 0.05 * i,
                            xi=0.2 + 0.02 * i) for i in range(slots)]
    with jax.enable_x64(True):
        params = jax.tree.map(lambda *xs: jnp.asarray(np.array(xs)), *configs)
        batch = jax.tree.map(np.asarray, worlds.generate(1, np.arange(slots), "paper", slots, base))
        last = jax.tree.map(lambda a: jnp.moveaxis(jnp.asarray(a), 0, -1), batch)
        run = jax.jit(lambda s: jax.lax.fori_loop(0, num_steps, lambda _, s: step(s, last, params), s))
        got = outcome(run(init_state(last, params)), last, params)
        want = jax.vmap(lambda w, p: rollout(w, p, num_steps, noise=Noise()))(batch, params)
    for name in OUTCOME_NAMES:
        np.testing.assert_allclose(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)),
                                   rtol=1e-9, atol=1e-9, err_msg=name)
    assert (np.asarray(want.time_avoiding) > 0).sum() >= 6  # the slots did avoid obstacles


def test_x64_survey_runs_in_float64(tmp_path):
    """`--x64` once crashed in the queue loop (int64 job counters against its int32 carry); it is the
    command's own: the calling process gets float32 back (it once leaked into the next tests)."""
    status, out = _run(tmp_path, "x64", "--worlds", "4", "--x64")
    assert status == 0
    assert json.loads((out / "summary.json").read_text())["run"]["dtype"] == "float64"
    assert not jax.config.jax_enable_x64


def test_a_seed_gives_the_same_worlds_with_and_without_x64():
    """`jax.random` draws other numbers in float64: the worlds are drawn in float32 and cast, so that
    `--x64` reruns the same worlds in higher precision (it once ran other worlds)."""
    for family in ("paper", "u-trap"):
        plain = worlds.generate(3, np.arange(4), family)
        with jax.enable_x64(True):
            wide = worlds.generate(3, np.arange(4), family)
            assert wide.obstacles.dtype == np.float64
        for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(wide)):
            np.testing.assert_array_equal(np.asarray(a).astype(np.asarray(b).dtype), np.asarray(b))


def test_chunk_size_does_not_change_per_world_results():
    base = Params(t_max=100.0)
    configs = survey.make_configs(base, ["orbital", "reactive"])
    make = lambda idx: worlds.generate(3, idx, "paper", 25, base)  # noqa: E731
    small = survey.run(make, 30, configs, num_steps_for(base), chunk=7, progress=False)
    large = survey.run(make, 30, configs, num_steps_for(base), chunk=64, progress=False)
    for name in small:
        np.testing.assert_array_equal(small[name], large[name], err_msg=name)


def test_paper_modes_give_the_same_rows_beside_orbital_plus_and_other_planners():
    """The paper's configurations run their own program (not the orbital-plus one, whose float32 rounding
    differs, nor the other planners') whatever else is surveyed, and every row lands at its configuration."""
    base = Params(t_max=100.0)
    make = lambda idx: worlds.generate(3, idx, "paper", 25, base)  # noqa: E731
    alone = survey.run(make, 30, survey.make_configs(base, ["orbital", "reactive"]), num_steps_for(base),
                       chunk=64, progress=False)
    mixed_configs = survey.make_configs(base, ["orbital-plus", "orbital", "apf", "reactive-plus", "reactive", "dwa"])
    mixed = survey.run(make, 30, mixed_configs, num_steps_for(base), chunk=64, progress=False)
    for name in alone:
        np.testing.assert_array_equal(mixed[name][[1, 4]], alone[name], err_msg=name)
    assert not mixed["collided"][[0, 3]].any()  # the plus rows are the plus modes' (safe tracking)
    # the other planners' rows are theirs: the dynamic window's, whose memory (the last v) a refilled slot
    # starts afresh, are the same in 4 slots refilled from the queue as in the 30 slots above
    refilled = survey.run(make, 30, survey.make_configs(base, ["dwa"]), num_steps_for(base), chunk=64, slots=4,
                          min_slots=4, progress=False)
    for name in refilled:
        np.testing.assert_array_equal(refilled[name][0], mixed[name][5], err_msg=name)
    # and they are its: one-world rollouts of the dynamic window (float32 rounds the survey's layout apart
    # from vmap's, and a flipped choice moves a finish by a period or two; another planner by hundreds)
    one = jax.vmap(lambda w: rollout(w, base, num_steps_for(base), planner="dwa", noise=Noise()))(make(np.arange(8)))
    assert np.abs(mixed["steps"][5][:8] - np.asarray(one.steps)).max() <= 3
    assert (mixed["switches"][2] != mixed["switches"][1]).any()


def test_survey_slots_match_one_world_rollouts():
    """The survey steps its slots as one batch, slot axis last (the layout `simulate` takes any batch
    in); every world must come out as its own `rollout` gives it. float64, so that the two compiled
    programs (fused differently) cannot drift apart; counts and events must be equal."""
    base = Params(t_max=120.0)
    configs = survey.make_configs(base, ["orbital", "reactive"])
    num_steps = num_steps_for(base)
    with jax.enable_x64(True):
        batch = jax.tree.map(np.asarray, worlds.generate(5, np.arange(12), "paper", 25, base))
        got = survey.run(survey.slicer(batch), 12, configs, num_steps, chunk=12, slots=8, min_slots=2,
                         dtype=np.float64, progress=False)
        for c, config in enumerate(configs):
            want = jax.vmap(lambda w: rollout(w, config.params, num_steps, noise=Noise()))(batch)
            for name in OUTCOME_NAMES:
                np.testing.assert_allclose(got[name][c], np.asarray(getattr(want, name)), rtol=1e-9, atol=1e-9,
                                           err_msg=f"{config.mode} {name}")
    assert got["steps"].min() < num_steps  # some worlds finish early: slots were refilled


def test_halving_the_slots_keeps_every_result_and_computes_fewer_slot_steps():
    """As the queue runs dry the live jobs move into half as many slots (16 → 8 → 4 → 2): the same
    outcomes, bit for bit, for fewer computed slot-steps."""
    assert survey.slot_widths(16, 2) == (16, 8, 4, 2) and survey.slot_widths(16) == (16,)
    base = Params(t_max=100.0)
    configs = survey.make_configs(base, ["orbital", "reactive"])
    make = lambda idx: worlds.generate(4, idx, "paper", 25, base)  # noqa: E731
    fixed, halved = {}, {}
    a = survey.run(make, 20, configs, num_steps_for(base), chunk=20, slots=16, min_slots=None, progress=False,
                   stats=fixed)
    b = survey.run(make, 20, configs, num_steps_for(base), chunk=20, slots=16, min_slots=2, progress=False,
                   stats=halved)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert fixed["live_steps"] == halved["live_steps"] == a["steps"].sum()
    assert halved["slot_steps"] < fixed["slot_steps"]


def test_survey_compiles_once_for_repeated_calls_with_the_same_shapes():
    base = Params(t_max=50.0)
    configs = survey.make_configs(base, ["orbital", "reactive"])
    make = lambda idx: worlds.generate(0, idx, "sparse", 25, base)  # noqa: E731
    survey.run(make, 10, configs, num_steps_for(base), chunk=5, progress=False)
    before = traces.count("chunk")
    longer = base.replace(margin=0.8, xi=0.2, t_max=80.0)
    other = survey.make_configs(longer, ["orbital-no-rule2", "reactive"])
    # new param values, modes and horizon (traced, as the leaves are): no retrace
    for seed_configs, horizon in ((configs, num_steps_for(base)), (other, num_steps_for(longer))):
        survey.run(make, 10, seed_configs, horizon, chunk=5, progress=False)
    # and a min_slots that gives the same slot widths (none narrower than the chunk's) is the same program
    for min_slots in (None, 64):
        survey.run(make, 10, configs, num_steps_for(base), chunk=5, progress=False, min_slots=min_slots)
    assert traces.count("chunk") == before


def test_a_small_run_sized_for_the_survey_reuses_its_program_with_the_same_results():
    """`sized_for` (how fig. 11's gain runs beside a survey): one world runs in the program compiled for
    the survey's chunks, and comes out as it did in the survey."""
    base = Params(t_max=50.0)
    configs = survey.make_configs(base, ["orbital", "reactive"])
    make = lambda idx: worlds.generate(0, idx, "sparse", 25, base)  # noqa: E731
    whole = survey.run(make, 10, configs, num_steps_for(base), chunk=5, progress=False)
    before = traces.count("chunk")
    one = survey.run(make, 1, configs, num_steps_for(base), chunk=5, progress=False, sized_for=10)
    assert traces.count("chunk") == before  # no new program (1 world alone runs 2 slots, not 10)
    for name in one:
        np.testing.assert_array_equal(one[name], whole[name][:, :1], err_msg=name)


def test_sparse_worlds_are_always_passed_without_collision():
    base = Params()
    configs = survey.make_configs(base, ["orbital", "reactive"])
    make = lambda idx: worlds.generate(11, idx, "sparse", 25, base)  # noqa: E731
    r = survey.run(make, 64, configs, num_steps_for(base), chunk=64, progress=False)
    assert r["reached"].all() and not r["collided"].any()
    assert (r["min_clearance"] > 0).all()


def test_sweep_gives_one_summary_row_per_grid_point(tmp_path):
    status, out = _run(tmp_path, "sweep", "--worlds", "8", "--sweep", "margin=0.4,0.6", "--sweep", "xi=0.1,0.2")
    assert status == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["configs"]) == 2 * 2 * 2 and len(summary["paired"]) == 4
    rows = runs_table.read_csv(str(out / "runs.csv"))
    assert len(rows) == 8 * 8 and {r["margin"] for r in rows} == {"0.4", "0.6"}


def test_failures_round_trip_through_worlds_file(tmp_path):
    status, out = _run(tmp_path, "dense", "--worlds", "32", "--family", "dense")
    assert status == 0
    failed = json.loads((out / "failures.json").read_text())
    assert failed["worlds"], "dense worlds should give some failures to replay"
    first = {(r["world"], r["mode"]): r for r in runs_table.read_csv(str(out / "runs.csv"))}
    status, replay = _run(tmp_path, "replay", "--worlds-file", str(out / "failures.json"))
    assert status == 0
    rows = runs_table.read_csv(str(replay / "runs.csv"))
    # the replay keeps the original world ids (not 0, 1, ...), and each world gives its original results
    assert [r["world"] for r in rows if r["mode"] == "orbital"] == [str(w["id"]) for w in failed["worlds"]]
    assert {r["world"] for r in rows} != {str(i) for i in range(len(failed["worlds"]))}
    for row in rows:
        old = first[(row["world"], row["mode"])]
        for name in runs_table.OUTCOME_COLUMNS + ("time_to_target", "switches", "steps"):
            assert row[name] == old[name], (row["world"], row["mode"], name)


def _write_rows(path, rows):
    header = list(rows[0])
    path.write_text(runs_table.csv_text([header] + [[r[h] for h in header] for r in rows]))
    return str(path)


def test_compare_summarises_changes_with_exit_status_1(tmp_path, capsys):
    status, out = _run(tmp_path, "base", "--worlds", "8")
    rows = runs_table.read_csv(str(out / "runs.csv"))
    flipped = rows[3]
    flipped["reached"] = "0" if flipped["reached"] == "1" else "1"
    moved = next(r for r in rows if r["time_to_target"] and r is not flipped)
    moved["time_to_target"] = f"{float(moved['time_to_target']) + 2:.6g}"
    baseline = _write_rows(tmp_path / "baseline.csv", rows)
    capsys.readouterr()
    assert _run(tmp_path, "again", "--worlds", "8", "--compare", baseline)[0] == 1
    text = capsys.readouterr().out
    assert f"2 of the {len(rows)} rows both tables hold differ: " in text
    assert "reached 1" in text and "time_to_target 1" in text
    assert f"largest change: time_to_target at world={moved['world']}, mode={moved['mode']}: " in text
    assert "(-2 s)" in text and "only in" not in text
    assert _run(tmp_path, "tolerant", "--worlds", "8", "--compare", baseline, "--tolerance", "3")[0] == 1
    assert "1 of the" in capsys.readouterr().out  # the flipped outcome still counts
    assert _run(tmp_path, "same", "--worlds", "8", "--compare", str(out / "runs.csv"))[0] == 0
    assert f"no difference in the {len(rows)} rows both tables hold" in capsys.readouterr().out


def test_compare_against_a_baseline_of_another_size_counts_the_rows_of_one_table_apart(tmp_path, capsys):
    """A run of 4 worlds against the 8-world baseline of the same seed: its 8 rows are the baseline's
    first 8 and equal, the baseline's other 8 rows are counted as the baseline's only, none as changed;
    the other way round, as this run's only."""
    _, big = _run(tmp_path, "big", "--worlds", "8")
    capsys.readouterr()
    assert _run(tmp_path, "small", "--worlds", "4", "--compare", str(big / "runs.csv"))[0] == 1
    lines = capsys.readouterr().out.splitlines()
    assert "no difference in the 8 rows both tables hold" in lines
    only = next(line for line in lines if "only in the baseline" in line)
    assert only.startswith("8 rows only in the baseline: world=4, mode=orbital; world=5, mode=orbital; ")
    assert only.endswith("; and 5 more") and not any("rows differ" in line for line in lines)
    assert _run(tmp_path, "bigger", "--worlds", "8", "--compare", str(tmp_path / "small" / "runs.csv"))[0] == 1
    text = capsys.readouterr().out
    assert "no difference in the 8 rows both tables hold" in text and "8 rows only in this run: world=4" in text


def test_resume_or_start_starts_afresh_where_there_is_nothing_to_resume(tmp_path):
    status, out = _run(tmp_path, "fresh", "--worlds", "4", "--resume-or-start")
    assert status == 0 and len(runs_table.read_csv(str(out / "runs.csv"))) == 8


def test_compare_summary_counts_columns_and_finds_the_largest_change():
    row = lambda world, reached, time: {"world": str(world), "mode": "orbital", "reached": reached,  # noqa: E731
                                        "collided": "0", "timed_out": "0", "success": reached,
                                        "time_to_target": time}
    baseline = [row(0, "1", "10"), row(1, "1", "20"), row(2, "1", "30"), row(3, "0", "")]
    new = [row(0, "1", "10.2"), row(1, "1", "23"), row(2, "1", "25"), row(3, "1", "40")]
    diffs = comparison.differences(new, baseline)
    assert comparison.compare_summary(diffs).splitlines() == [
        "3 of the 4 rows both tables hold differ: time_to_target 2, reached 1, success 1",
        "largest change: time_to_target at world=2, mode=orbital: 30 -> 25 (-5 s)"]
    assert comparison.compare_summary(comparison.differences(new, baseline, time_tol=5)).splitlines() == [
        "1 of the 4 rows both tables hold differ: reached 1, success 1",
        "largest change: reached at world=3, mode=orbital: 0 -> 1"]
    assert comparison.compare(new[1:], baseline) == ["world=1, mode=orbital: time_to_target 20 -> 23",
                                                 "world=2, mode=orbital: time_to_target 30 -> 25",
                                                 "world=3, mode=orbital: reached 0 -> 1",
                                                 "world=3, mode=orbital: success 0 -> 1",
                                                 "world=0, mode=orbital: missing from this run"]
    assert comparison.compare_summary(comparison.differences(new[1:], baseline)).splitlines()[-1] == \
        "1 row only in the baseline: world=0, mode=orbital"
    same = comparison.compare_summary(comparison.differences(baseline, baseline))
    assert same == "no difference in the 4 rows both tables hold"



def _world_file(tmp_path, world=None, params=None, raw=None):
    good = {"start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, 0.8]]}
    body = raw if raw is not None else json.dumps({"params": params or {}, "worlds": [good, world or good]})
    path = tmp_path / "w.json"
    path.write_text(body)
    return str(path)


BAD_WORLDS = {
    "missing field": ({"start": [11, 11], "obstacles": []}, "world 1: missing field 'target'"),
    "NaN": ({"start": [11, float("nan")], "target": [25, 25], "obstacles": []}, "world 1: field 'start'"),
    "negative radius": ({"start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, -0.5]]},
                        "world 1: field 'obstacles[0]': radius must be > 0"),
    "start inside": ({"start": [18, 18.5], "target": [25, 25], "obstacles": [[18, 18, 0.8]]},
                     "world 1: field 'obstacles[0]': the start"),
    "target inside": ({"start": [11, 11], "target": [18.2, 18], "obstacles": [[18, 18, 0.8]]},
                      "world 1: field 'obstacles[0]': the target"),
    "bad point": ({"start": [11], "target": [25, 25], "obstacles": []}, "world 1: field 'start'"),
    "with an id": ({"id": 7, "start": [11, 11], "target": [25, 25], "obstacles": [[18, 18, -0.5]]},
                   "world 1 (id 7): field 'obstacles[0]': radius must be > 0"),
}


# Valid worlds of every form a file may hold: no obstacles, given heading and target radius, moving rows
# beside standing ones, bounds, a noise key, zero velocities, a meta object.
VARIED_WORLDS = [
    {"start": [0, 0], "target": [10, 10], "obstacles": []},
    {"id": 7, "start": [0.5, 0], "target": [10, 9], "heading": 0.3, "target_radius": 0.5,
     "obstacles": [[5, 5, 1], [3, 7, 0.5, 0.1, 0], [8, 2, 0.4]], "bounds": [0, 0, 20, 20], "noise_key": [1, 2**32 - 1]},
    {"id": 12, "start": [0, 0], "target": [10, 10], "obstacles": [[5, 5, 1, 0, 0]], "meta": {"why": "x"}},
    {"start": [1.25, 1], "target": [2, 2.5], "obstacles": [[5, 5, 1], [6.5, 2, 0.3]]},
]
# Changes to VARIED_WORLDS[1], each of which the file's checks refuse (as (field, value); None: removed).
MALFORMED = [("start", [0.5]), ("start", [True, 0]), ("start", ["0.5", 0]), ("start", [float("nan"), 0]),
             ("target", None), ("heading", "north"), ("heading", float("inf")), ("target_radius", 0),
             ("target_radius", False), ("obstacles", {}), ("obstacles", [[5, 5]]), ("obstacles", [[5, 5, 1, 0]]),
             ("obstacles", [[5, 5, -1]]), ("obstacles", [[5, 5, None]]), ("obstacles", [[5, 5, True]]),
             ("obstacles", [[0.5, 0.2, 0.3]]), ("obstacles", [[10, 9.5, 0.1]]), ("obstacles", [[30, 5, 1, 0.1, 0]]),
             ("obstacles", [[5, 5, 1]]), ("bounds", [0, 0, 20]), ("bounds", [20, 0, 0, 20]),
             ("noise_key", [1, 2**32]), ("noise_key", [1, True]), ("id", -1), ("id", 12), ("colour", "red")]


@pytest.mark.parametrize("robot_radius", [0.2, 0.8])
def test_the_vectorised_world_file_build_is_the_plain_one_bit_for_bit(robot_radius):
    """`build_batch` (NumPy over every obstacle at once) against `stack_worlds(build(...))` (world by world):
    the same batch, leaf for leaf and bit for bit, on worlds of every form and on family worlds."""
    params = Params(robot_radius=robot_radius)
    family = jax.tree.map(np.asarray, worlds.generate(0, np.arange(40), "paper", 25, params))
    written = [world_to_json(jax.tree.map(lambda a: a[w], family), id=w) for w in range(40)]
    for raw in (VARIED_WORLDS, written, written[:3] + VARIED_WORLDS[3:]):
        fast, plain = build_batch(raw, params, seed=5), stack_worlds(build(raw, params, seed=5))
        assert jax.tree.structure(fast) == jax.tree.structure(plain)
        for a, b in zip(jax.tree.leaves(fast), jax.tree.leaves(plain)):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("field, value", MALFORMED, ids=[f"{f}={v}" for f, v in MALFORMED])
def test_a_malformed_world_file_gets_the_plain_builds_error(field, value):
    """Whatever the vectorised checks meet that the file format forbids, the error is the one the
    world-by-world build gives (the first, naming the world and the field)."""
    broken = dict(VARIED_WORLDS[1])
    if value is None:
        broken.pop(field)
    else:
        broken[field] = value
    if field == "bounds" and value is not None:  # bounds are refused without a moving obstacle too
        broken["obstacles"] = VARIED_WORLDS[1]["obstacles"]
    raw = VARIED_WORLDS[:1] + [broken] + VARIED_WORLDS[2:]
    _same_error(raw)
    # two worlds whose faults would cancel in a count over every value: a start of 3 numbers, one of 1
    _same_error([VARIED_WORLDS[0] | {"start": [0, 0, 0.5]}, VARIED_WORLDS[3] | {"start": [1]}])


def _same_error(raw):
    with pytest.raises(WorldFileError) as plain:
        build(raw, Params(), 0)
    with pytest.raises(WorldFileError) as fast:
        build_batch(raw, Params(), 0)
    assert str(fast.value) == str(plain.value)


def _rejected(tmp_path, capsys, argv, expect):
    out = tmp_path / "out"
    capsys.readouterr()
    status = cli.main(["--out", str(out), "--no-progress", *argv])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and expect in err, err
    assert not out.exists(), "nothing may be written on bad input"


@pytest.mark.parametrize("case", sorted(BAD_WORLDS))
def test_bad_world_file_is_rejected_with_one_line(tmp_path, capsys, case):
    world, expect = BAD_WORLDS[case]
    raw = json.dumps({"worlds": [{"start": [11, 11], "target": [25, 25], "obstacles": []}, world]})
    _rejected(tmp_path, capsys, ["--worlds-file", _world_file(tmp_path, raw=raw)], expect)


@pytest.mark.parametrize("argv, expect", [
    (["--worlds", "0"], "--worlds must be at least 1"),
    (["--chunk", "0"], "--chunk must be at least 1"),
    (["--family", "maze"], "--family 'maze'"),
    (["--modes", "orbital,fast"], "unknown mode 'fast'"),
    (["--pair", "orbital:fast"], "'fast' is not one of --modes"),
    (["--pair", "orbital"], "expected A:B"),
    (["--pair", "orbital:orbital"], "a mode against itself"),
    (["--pair", "orbital:reactive", "--pair", "orbital:reactive"], "a pair is given twice"),
    (["--param", "gain=3"], "unknown parameter 'gain'"),
    (["--param", "dt=-1"], "dt: must be > 0"),
    (["--param", "l1=0.5"], "l1 = 0.5 must be <= target_radius"),
    (["--sweep", "margin=0.2,abc"], "not a number"),
    (["--worlds", "ten"], "invalid int value"),
    (["--worlds-file", "/nonexistent.json"], "cannot read"),
    (["--compare", "/nonexistent.csv"], "no such file"),
    (["--tolerance", "-1"], "--tolerance -1.0: must be at least 0"),
    (["--slots", "0"], "--slots must be at least 1 and --min-slots at least 0"),
    (["--param", "t_max=1e6"], "w_max · t_max = 2e+06 rad must be <= 1e5"),
    (["--processes", "999"], "--processes 999: this machine has"),
    (["--processes", "-1"], "--processes must be at least 0"),
    (["--processes", "2", "--coordinator", "localhost:1"], "not both"),
    (["--processes", "2", "--devices", "2"], "leave --devices out"),
    (["--processes", "2", "--worlds", "0"], "--worlds must be at least 1"),  # checked before starting any
    (["--resume"], "--resume: no interrupted run in"),  # a mistyped --out would start the whole run afresh
    (["--param", "rule2=maybe"], "rule2=maybe: expected true or false"),
])
def test_bad_flags_are_rejected_with_one_line(tmp_path, capsys, argv, expect):
    _rejected(tmp_path, capsys, argv, expect)


def test_bad_world_file_params_are_rejected(tmp_path, capsys):
    _rejected(tmp_path, capsys, ["--worlds-file", _world_file(tmp_path, params={"speeed": 1})],
              "unknown parameter 'speeed'")
    _rejected(tmp_path, capsys, ["--worlds-file", _world_file(tmp_path, raw="{not json")], "not valid JSON")


@pytest.mark.parametrize("count", [0, 1, 3])
def test_streamed_world_file_is_the_whole_document(count):
    """failures.json is written piece by piece (iter_dumps): the pieces join to the whole document, each
    world on a line of its own."""
    entries = [{"world": i, "obstacles": [[1.0, 2.0, 0.5]] * i, "meta": {"x": [i]}} for i in range(count)]
    pieces = list(iter_dumps(Params(), iter(entries)))
    text = "".join(pieces)
    assert json.loads(text) == {"params": params_to_json(Params()), "worlds": entries}
    assert len(pieces) == max(1, 2 * count + 1)
    lines = text.splitlines()
    assert [json.loads(line.strip().rstrip(",")) for line in lines if line.startswith("  {")] == entries


def test_write_atomic_streams_text_pieces_and_leaves_nothing_on_error(tmp_path):
    path = tmp_path / "out.json"
    runs_table.write_atomic(str(path), (piece for piece in ["{", '"a": 1', "}"]))
    assert path.read_text() == '{"a": 1}'

    def broken():
        yield "{"
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        runs_table.write_atomic(str(tmp_path / "bad.json"), broken())
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


def test_world_file_writer_output_is_accepted(tmp_path):
    batch = worlds.generate(1, np.arange(2), "u-trap")
    one = jax.tree.map(lambda a: np.asarray(a)[0], batch)
    path = tmp_path / "one.json"
    path.write_text(dumps(Params(), [world_to_json(one, {"note": "x"})]))
    status = cli.main(["--worlds-file", str(path), "--out", str(tmp_path / "o"), *FAST])
    assert status == 0 and os.path.exists(tmp_path / "o" / "failures.json")


def test_num_steps_shorter_than_t_max_stops_every_world_there():
    """Worlds advance in blocks between refills; none may run past num_steps inside a block."""
    base = Params()
    configs = survey.make_configs(base, ["orbital"])
    make = lambda idx: worlds.generate(0, idx, "paper", 25, base)  # noqa: E731
    r = survey.run(make, 6, configs, 37, chunk=6, progress=False)
    assert (r["steps"] == 37).all() and not r["reached"].any()


def test_bootstrap_in_batches_matches_one_batch(monkeypatch):
    """The paired-gain interval is drawn in batches of resamples (bounded memory at 10^6 worlds); small
    batches with a remainder draw the same random stream, hence the same interval, as one batch."""
    from orbital_jax.survey import stats

    t_reactive = np.linspace(60.0, 140.0, 500)
    t_orbital = t_reactive * (1.0 + 0.1 * np.sin(np.arange(500)))
    both = np.ones(500, bool)
    whole = stats.paired_gain(t_orbital, t_reactive, both)
    monkeypatch.setattr(stats, "BOOTSTRAP_ELEMENTS", 7 * 500 + 3)  # batches of 7 resamples, 5 in the last
    batched = stats.paired_gain(t_orbital, t_reactive, both)
    assert batched == whole
    lo, hi = whole["ci95"]
    assert lo < whole["mean_gain"] < hi
    lo, hi = whole["gain_of_means_ci95"]
    assert lo < whole["gain_of_means"] < hi


def test_the_gain_both_ways():
    """The mean of per-world gains and the gain of the mean times agree when every world gains alike and
    differ when the long runs gain differently from the short ones (the paper compares mean times)."""
    from orbital_jax.survey import stats

    t_reactive = np.array([50.0, 100.0, 150.0, 200.0])
    alike = stats.paired_gain(0.9 * t_reactive, t_reactive, np.ones(4, bool))
    assert alike["mean_gain"] == pytest.approx(0.1) and alike["gain_of_means"] == pytest.approx(0.1)
    assert alike["ci95"] == pytest.approx([0.1, 0.1]) and alike["gain_of_means_ci95"] == pytest.approx([0.1, 0.1])
    # short runs 20 % slower, long runs 20 % faster: per-world gains average 0, the mean times gain
    t_orbital = t_reactive * np.array([1.2, 1.2, 0.8, 0.8])
    mixed = stats.paired_gain(t_orbital, t_reactive, np.array([True, True, True, True]))
    assert mixed["mean_gain"] == pytest.approx(0.0, abs=1e-12)
    assert mixed["gain_of_means"] == pytest.approx(1 - (60 + 120 + 120 + 160) / 500)
    only = stats.paired_gain(t_orbital, t_reactive, np.array([True, False, False, False]))
    assert only["worlds_both_reached"] == 1 and only["gain_of_means"] == pytest.approx(-0.2)


def test_spl_weights_success_by_the_shortest_path():
    from orbital_jax.survey import stats

    success = np.array([True, True, False, True])
    path = np.array([10.0, 20.0, 5.0, 8.0])
    shortest = np.array([10.0, 10.0, 5.0, 9.0])  # the last robot path is "shorter": it stops R_T early
    passable = np.array([True, True, True, False])
    assert stats.spl(success, path, shortest, passable) == pytest.approx((1.0 + 0.5 + 0.0) / 3)
    assert stats.spl(success, path, shortest, np.zeros(4, bool)) is None


def test_a_timeline_marks_each_phase_of_a_survey_in_order(tmp_path, monkeypatch, capsys):
    """ORBITAL_JAX_TIMELINE: the command marks its phases (`orbital_jax.timeline`), and
    `python -m orbital_jax.timeline` prints them from the process's start."""
    from orbital_jax import timeline

    path = tmp_path / "timeline.jsonl"
    path.write_text('{"pid": 1, "parent": 0, "t": 0.0, "started": 0.0, "label": "an earlier run"}\n')
    monkeypatch.setenv(timeline.ENV, str(path))
    status, _ = _run(tmp_path, "run", "--worlds", "8")  # the command starts the file afresh
    assert status == 0
    (process,) = timeline.read(str(path)).values()  # one process, this one
    times, labels = zip(*process["marks"])
    assert labels == ("imports (Python, NumPy, JAX)", "input checked", "first chunk: worlds built",
                      "first chunk: run", "first chunk: oracle", "every chunk", "results in", "fig. 11 gain",
                      "outputs written")
    assert process["started"] <= times[0] and list(times) == sorted(times)
    capsys.readouterr()
    assert timeline.main([str(path)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith(f"process {os.getpid()} (the command)") and printed[-1].endswith("outputs written")
    assert timeline.main([str(tmp_path / "missing")]) == 2


def test_a_timeline_file_that_cannot_be_written_is_one_warning(tmp_path, monkeypatch, capsys):
    from orbital_jax import timeline

    monkeypatch.setattr(timeline, "_failed", [])
    monkeypatch.setenv(timeline.ENV, str(tmp_path / "missing" / "timeline.jsonl"))
    timeline.mark("one")
    timeline.mark("two")
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("orbital_jax.timeline: warning:")
