"""World files (docs/reference.md): JSON `{"params": {...}, "worlds": [world, ...]}`, read with full
validation and written for replay.

A world: `{"id": 17, "start": [x, y], "heading": θ, "target": [x, y], "target_radius": r,
"obstacles": [[x, y, r], ...]}` (`id`, `heading` and `target_radius` optional; `id` is a non-negative
integer, unique in the file, that names the world in runs.csv, by default its position). An obstacle row
[x, y, r, vx, vy] moves at the velocity (vx, vy) [m/s] (`motion`), its centre reflecting at the world's
optional `"bounds": [x_min, y_min, x_max, y_max]` (without them it never turns). `"noise_key": [k0, k1]`
(two uint32) gives the world's noise key; by default it is `noise.world_key(seed, id)`. A world may carry a
`"meta"` object (ignored on reading: the survey writes there why a world failed). Every problem is reported
as one `WorldFileError` naming the world by its position in the file (and its id where that differs)
and the field.
"""

from __future__ import annotations

import itertools
import json
import math
from typing import Any, Iterable, Iterator, Sequence

import jax
import numpy as np

from orbital_jax.core.types import (
    FLAG_NAMES,
    PARAM_NAMES,
    Motion,
    Params,
    World,
    make_world,
    stack_worlds,
)
from orbital_jax.sim.noise import world_key

WORLD_FIELDS = {"id", "start", "heading", "target", "target_radius", "obstacles", "bounds", "noise_key", "meta"}
POSITIVE_PARAMS = {"dt", "t_max", "speed", "v_max", "w_max", "k", "k_p", "l1", "target_radius", "apf_rho0",
                   "dwa_v_resolution", "dwa_w_resolution", "dwa_step"}
NON_NEGATIVE_PARAMS = {"robot_radius", "margin", "xi", "rc_growth", "pass_clearance", "apf_eta", "dwa_accel",
                       "dwa_yaw_accel", "dwa_horizon", "dwa_heading_gain", "dwa_clearance_gain", "dwa_speed_gain",
                       "dwa_stuck_speed", "obstacle_noise", "radius_noise", "pose_noise", "heading_noise",
                       "v_noise", "w_noise", "assumed_obstacle_noise", "assumed_radius_noise", "assumed_pose_noise",
                       "assumed_heading_noise", "assumed_v_noise", "assumed_w_noise", "assumed_obstacle_accel",
                       "assumed_obstacle_speed", "prediction_horizon"}
# Params that may be infinite: an unlimited sensing range (`null` in a world file, `inf` on the command line).
UNBOUNDED_PARAMS = {"sensing_range"}


class WorldFileError(ValueError):
    """A malformed or inconsistent world file; the message names the world and the field."""


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WorldFileError(f"{where}: expected a number, got {json.dumps(value)}")
    if not math.isfinite(value):
        raise WorldFileError(f"{where}: must be finite, got {value}")
    return float(value)


def _point(value: Any, where: str) -> list[float]:
    if not isinstance(value, list) or len(value) != 2:
        raise WorldFileError(f"{where}: expected [x, y], got {json.dumps(value)}")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def parse_param_value(name: str, value: Any, where: str = "params") -> float | bool:
    """A validated value for Params field `name` (flags accept true/false or 0/1). `where` names the
    source in errors: a file's params (`params.dt: ...`) or a flag (`--param dt: ...`)."""
    field = f"{where} {name}" if where.startswith("--") else f"{where}.{name}"
    if name not in PARAM_NAMES:
        raise WorldFileError(f"{where}: unknown parameter {name!r} (known: {', '.join(PARAM_NAMES)})")
    if name in FLAG_NAMES:
        if value in (True, False, 0, 1):
            return bool(value)
        raise WorldFileError(f"{field}: expected true/false or 0/1, got {json.dumps(value)}")
    if name in UNBOUNDED_PARAMS and (value is None or value == math.inf):
        return math.inf
    number = _number(value, field)
    if name in UNBOUNDED_PARAMS and number <= 0:
        raise WorldFileError(f"{field}: must be > 0 (null or inf: unlimited), got {number}")
    if name in POSITIVE_PARAMS and number <= 0:
        raise WorldFileError(f"{field}: must be > 0, got {number}")
    if name in NON_NEGATIVE_PARAMS and number < 0:
        raise WorldFileError(f"{field}: must be >= 0, got {number}")
    if name in ("confidence", "safety_confidence") and not 0.5 <= number < 1.0:
        raise WorldFileError(f"{field}: must be in [0.5, 1) (a one-sided confidence level), got {number}")
    return number


def check_params(params: Params, where: str = "params") -> Params:
    """Consistency checks that involve several fields (l1 ≤ R_T, so that the axle centre ends in the target;
    dt ≤ t_max; w_max·t_max ≤ 1e5)."""
    if float(params.l1) > float(params.target_radius):
        raise WorldFileError(f"{where}: l1 = {params.l1} must be <= target_radius = {params.target_radius}")
    if float(params.dt) > float(params.t_max):
        raise WorldFileError(f"{where}: dt = {params.dt} must be <= t_max = {params.t_max}")
    if float(params.w_max) * float(params.t_max) > 1e5:  # the heading's range in float32 (trig.cos_sin)
        raise WorldFileError(f"{where}: w_max · t_max = {float(params.w_max) * float(params.t_max):g} rad must be "
                             "<= 1e5 (the most a heading can turn in a run)")
    return params


def _world(raw: Any, i: int, world_id: int, params: Params, key) -> World:
    where = f"world {i}" if world_id == i else f"world {i} (id {world_id})"  # its position in the file, its name
    if not isinstance(raw, dict):
        raise WorldFileError(f"{where}: expected an object, got {json.dumps(raw)[:40]}")
    unknown = set(raw) - WORLD_FIELDS
    if unknown:
        raise WorldFileError(f"{where}: unknown field {sorted(unknown)[0]!r}")
    for field in ("start", "target", "obstacles"):
        if field not in raw:
            raise WorldFileError(f"{where}: missing field {field!r}")
    start = _point(raw["start"], f"{where}: field 'start'")
    target = _point(raw["target"], f"{where}: field 'target'")
    heading = None if raw.get("heading") is None else _number(raw["heading"], f"{where}: field 'heading'")
    target_radius = raw.get("target_radius")
    if target_radius is not None:
        target_radius = _number(target_radius, f"{where}: field 'target_radius'")
        if target_radius <= 0:
            raise WorldFileError(f"{where}: field 'target_radius' must be > 0, got {target_radius}")
    if not isinstance(raw["obstacles"], list):
        raise WorldFileError(f"{where}: field 'obstacles' must be a list of [x, y, r] or [x, y, r, vx, vy]")
    bounds = _bounds(raw["bounds"], f"{where}: field 'bounds'") if "bounds" in raw else None
    obstacles, velocities = [], []
    for j, row in enumerate(raw["obstacles"]):
        at = f"{where}: field 'obstacles[{j}]'"
        if not isinstance(row, list) or len(row) not in (3, 5):
            raise WorldFileError(f"{at}: expected [x, y, r] or [x, y, r, vx, vy], got {json.dumps(row)}")
        x, y, r, *velocity = (_number(v, at) for v in row)
        if r <= 0:
            raise WorldFileError(f"{at}: radius must be > 0, got {r}")
        reach = float(params.robot_radius) + r
        if math.dist(start, (x, y)) < reach:
            raise WorldFileError(f"{at}: the start {start} is inside this obstacle (robot radius included)")
        if math.dist(target, (x, y)) < reach:
            raise WorldFileError(f"{at}: the target {target} is inside this obstacle (robot radius included)")
        if bounds is not None and any(velocity) and not (bounds[0] <= x <= bounds[2] and bounds[1] <= y <= bounds[3]):
            raise WorldFileError(f"{at}: a moving obstacle's centre must start inside 'bounds' {bounds}")
        obstacles.append([x, y, r])
        velocities.append(velocity or [0.0, 0.0])
    moving = any(len(row) == 5 for row in raw["obstacles"])
    if bounds is not None and not moving:
        raise WorldFileError(f"{where}: field 'bounds' without a moving obstacle ([x, y, r, vx, vy])")
    if "noise_key" in raw:
        key = _noise_key(raw["noise_key"], f"{where}: field 'noise_key'")
    return make_world(start, target, obstacles, heading, target_radius, params=params,
                      velocities=velocities if moving else None, bounds=bounds, key=key)


def _bounds(value: Any, where: str) -> list[float]:
    if not isinstance(value, list) or len(value) != 4:
        raise WorldFileError(f"{where}: expected [x_min, y_min, x_max, y_max], got {json.dumps(value)}")
    bounds = [_number(v, where) for v in value]
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise WorldFileError(f"{where}: needs x_min < x_max and y_min < y_max, got {bounds}")
    return bounds


def _noise_key(value: Any, where: str) -> list[int]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32 for v in value)):
        raise WorldFileError(f"{where}: expected two integers in [0, 2**32), got {json.dumps(value)}")
    return value


def world_ids(raw_worlds: list) -> np.ndarray:
    """Each world's `id` (its position in the file where it gives none); ids must be unique."""
    ids, first = [], {}
    for i, raw in enumerate(raw_worlds):
        value = raw.get("id", i) if isinstance(raw, dict) else i
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise WorldFileError(f"world {i}: field 'id' must be a non-negative integer, got {json.dumps(value)}")
        if value >= 2**31:  # folded into the world's default noise key as a 32-bit integer
            raise WorldFileError(f"world {i}: field 'id' must be below 2**31, got {value}")
        if value in first:
            raise WorldFileError(f"world {i}: id {value} is also the id of world {first[value]}")
        first[value] = i
        ids.append(value)
    return np.asarray(ids, dtype=np.int64)


def parse(text: str, source: str = "world file") -> tuple[dict, list]:
    """A world file's text as its validated `params` overrides and its list of (not yet built) worlds."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as error:
        raise WorldFileError(f"{source}: not valid JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(raw, dict) or "worlds" not in raw:
        raise WorldFileError(f"{source}: expected an object with a 'worlds' list")
    unknown = set(raw) - {"params", "worlds"}
    if unknown:
        raise WorldFileError(f"{source}: unknown top-level field {sorted(unknown)[0]!r}")
    overrides = raw.get("params", {}) or {}
    if not isinstance(overrides, dict):
        raise WorldFileError(f"{source}: 'params' must be an object")
    if not isinstance(raw["worlds"], list) or not raw["worlds"]:
        raise WorldFileError(f"{source}: 'worlds' must be a non-empty list")
    return {k: parse_param_value(k, v) for k, v in overrides.items()}, raw["worlds"]


def build(raw_worlds: list, params: Params, seed: int = 0) -> list[World]:
    """The worlds of a parsed file, validated against `params` (its robot radius and default target
    radius); a world without a `noise_key` gets `noise.world_key(seed, id)`."""

    ids = world_ids(raw_worlds)
    keys = world_key(seed, ids)
    return [_world(w, i, int(ids[i]), params, keys[i]) for i, w in enumerate(raw_worlds)]


def build_batch(raw_worlds: list, params: Params, seed: int = 0) -> World:
    """`stack_worlds(build(raw_worlds, params, seed))`, bit for bit, checked and built vectorised: NumPy
    over every obstacle of every world at once, Python per world only for its few scalar fields (a
    16 000-world file of 25 obstacles each in about a tenth of the time). A file the vectorised checks
    find anything wrong with goes through `build`, which raises its first error as it always has."""
    try:
        batch = _batch(raw_worlds, params, seed)
    except (WorldFileError, TypeError, ValueError, OverflowError, KeyError):
        batch = None
    return stack_worlds(build(raw_worlds, params, seed)) if batch is None else batch


def _batch(raw_worlds: list, params: Params, seed: int) -> World | None:
    """`build_batch`'s vectorised path: the batch, or None (or an exception) wherever `build` might
    raise, so that only a file `build` accepts is built here."""
    ids = world_ids(raw_worlds)
    if set(map(type, raw_worlds)) != {dict} or any(not WORLD_FIELDS >= w.keys() for w in raw_worlds):
        return None
    count = len(raw_worlds)
    start, target = (_numbers([w[field] for w in raw_worlds], 2) for field in ("start", "target"))
    tables = [w["obstacles"] for w in raw_worlds]
    if set(map(type, tables)) != {list}:
        return None
    counts = np.fromiter(map(len, tables), np.int64, count)
    rows = list(itertools.chain.from_iterable(tables))
    width = np.fromiter(map(len, rows), np.int64, len(rows)) if set(map(type, rows)) <= {list} else None
    if width is None or not {3, 5} >= set(width.tolist()):
        return None
    table = np.zeros((len(rows), 5))
    for n in (3, 5):  # rows of each length at once
        at = np.flatnonzero(width == n)
        if len(at):
            table[at, :n] = _numbers(rows if len(at) == len(rows) else [rows[i] for i in at], n)
    world_of = np.repeat(np.arange(count), counts)
    centre, r, velocity = table[:, :2], table[:, 2], table[:, 3:]
    reach = float(params.robot_radius) + r
    finite = np.all(np.isfinite(table)) and np.all(np.isfinite(start)) and np.all(np.isfinite(target))
    if not (finite and np.all(r > 0) and _clear(start[world_of], centre, reach) and _clear(target[world_of], centre, reach)):
        return None
    moving_world = np.zeros(count, bool)
    np.logical_or.at(moving_world, world_of, width == 5)
    bounds = np.tile([-math.inf, -math.inf, math.inf, math.inf], (count, 1))
    keys = world_key(seed, ids)
    heading, target_radius = np.empty(count), np.full(count, float(params.target_radius))
    for i, w in enumerate(raw_worlds):  # the few scalar fields, world by world (`_world`'s checks)
        value = w.get("heading")
        heading[i] = (math.atan2(target[i, 1] - start[i, 1], target[i, 0] - start[i, 0]) if value is None
                      else _number(value, ""))
        if w.get("target_radius") is not None:
            target_radius[i] = _number(w["target_radius"], "")
            if target_radius[i] <= 0:
                return None
        if "bounds" in w:
            if not moving_world[i]:
                return None
            bounds[i] = _bounds(w["bounds"], "")
        if "noise_key" in w:
            keys[i] = _noise_key(w["noise_key"], "")
    inside = np.all((bounds[world_of, :2] <= centre) & (centre <= bounds[world_of, 2:]), axis=1)
    if np.any(np.any(velocity != 0, axis=1) & ~inside):  # a moving centre starts outside its bounds
        return None
    slots = max(int(counts.max()), 1)
    column = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)  # each row's slot
    obstacles, velocities = np.zeros((count, slots, 3)), np.zeros((count, slots, 2))
    obstacles[world_of, column], velocities[world_of, column] = table[:, :3], velocity
    valid = np.arange(slots) < counts[:, None]
    motion = Motion(velocities, bounds) if moving_world.any() else None
    return World(start, heading, target, target_radius, obstacles, valid, keys.astype(np.uint32), motion)


def _numbers(rows: list, n: int) -> np.ndarray:
    """`rows` (lists of n JSON numbers each) as one float64 array (len(rows), n), read in one pass; a row
    not a list of n, or a value not an int or a float (a bool, a string, null), raises."""
    values = list(itertools.chain.from_iterable(rows))
    if not (set(map(type, rows)) <= {list} and set(map(len, rows)) <= {n} and {int, float} >= set(map(type, values))):
        raise WorldFileError("not numbers")
    return np.fromiter(values, np.float64, len(values)).reshape(len(rows), n)


def _clear(ends: np.ndarray, centres: np.ndarray, reach: np.ndarray) -> bool:
    """Whether every end lies at least `reach` from its centre, as `_world` tests it (math.dist): the
    distances within round-off of `reach` are measured again by math.dist itself."""
    distance = np.hypot(*(ends - centres).T)
    near = np.abs(distance - reach) <= 1e-9 * (1.0 + reach)
    return bool(np.all((distance >= reach) | near)
                and all(math.dist(ends[j], centres[j]) >= reach[j] for j in np.flatnonzero(near)))


def loads(text: str, base: Params = Params(), source: str = "world file", seed: int = 0) -> tuple[Params, list[World]]:
    """Parse and validate a world file's text; its `params` override `base`; `seed` as in `build`."""
    overrides, raw_worlds = parse(text, source)
    params = check_params(base.replace(**overrides))
    return params, build(raw_worlds, params, seed)


def read(path: str) -> str:
    """A world file's text; an unreadable file is a `WorldFileError`."""
    try:
        with open(path, encoding="utf-8") as handle:
            return handle.read()
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, "strerror", None) or "not UTF-8 text"
        raise WorldFileError(f"{path}: cannot read ({reason})") from None


def load(path: str, base: Params = Params()) -> tuple[Params, World]:
    """Read a world file into its Params and one batched World (padded to the largest obstacle count)."""
    params, worlds = loads(read(path), base, source=path)
    return params, stack_worlds(worlds)


def ends_in_influence(world: World, params: Params) -> list[str]:
    """Why a world's start or target lies inside a circle of influence (R_I = R_R + R_O + margin), one text
    per case; [] when neither does. Inside one, the avoidance controller may never let go: the orbital test
    sees the obstacle near the segment to the target for ever, and the robot circles it."""
    obstacles = np.asarray(world.obstacles)[np.asarray(world.valid)]
    r_infl = float(params.robot_radius) + obstacles[:, 2] + float(params.margin)
    found = []
    for end, point in (("start", world.start), ("target", world.target)):
        inside = np.flatnonzero(np.hypot(*(obstacles[:, :2] - np.asarray(point)).T) < r_infl)
        found += [f"the {end} is inside obstacle {j}'s circle of influence (R_I = {r_infl[j]:.2f} m)" for j in inside]
    return found


def world_to_json(world: World, meta: dict | None = None, id: int | None = None, with_key: bool = False) -> dict:
    """One world (unbatched, numpy leaves) in the file format, valid obstacles only (with their velocities
    and the bounds when they move), its noise key if `with_key`."""
    batch = jax.tree.map(lambda a: np.asarray(a)[None], world)
    return next(batch_to_json(batch, [0], [meta], [id], with_key))


def batch_to_json(batch: World, rows: Sequence[int], metas: Sequence[dict | None], ids: Sequence[int | None],
                  with_key: bool = False) -> Iterator[dict]:
    """`world_to_json` of worlds `rows` of a batch (numpy leaves), with their metas and ids: the batch's
    arrays are read once, not once per world."""
    for head, table, tail in _entry_parts(batch, rows, metas, ids, with_key):
        yield head | {"obstacles": table.tolist()} | tail


# Numbers of obstacle tables this process writes with Python's json before it turns to `float_text`'s
# compiled writer (4× faster, byte for byte the same): below, Python costs less than compiling that writer
# (4 s on a first run: docs/speed.md), so a survey of a few thousand worlds never compiles it.
COMPILED_TABLES_AFTER = 2_000_000
_tables_written = [0]


def _tables_json(tables: np.ndarray, counts: np.ndarray) -> list[str]:
    """`json.dumps(tables[w, :counts[w]].tolist())` for each w: by Python's json for this process's first
    COMPILED_TABLES_AFTER numbers, by `float_text.tables_json` after them."""
    _tables_written[0] += int(np.sum(counts)) * tables.shape[2]
    if _tables_written[0] <= COMPILED_TABLES_AFTER:
        return [json.dumps(tables[w, :counts[w]].tolist()) for w in range(len(counts))]
    from orbital_jax.core import float_text  # deferred: Numba, imported only for a large output

    return float_text.tables_json(tables, counts)


def batch_to_text(batch: World, rows: Sequence[int], metas: Sequence[dict | None], ids: Sequence[int | None],
                  with_key: bool = False) -> Iterator[str]:
    """`json.dumps` of each `batch_to_json` entry, byte for byte, its obstacle tables written by
    `_tables_json` (failures.json of a large survey: Python's float repr cost 40 µs a 25-obstacle world)."""
    parts = list(_entry_parts(batch, rows, metas, ids, with_key))
    if not parts:
        return
    counts = np.array([len(table) for _, table, _ in parts])
    tables = np.zeros((len(parts), max(counts.max(), 1), parts[0][1].shape[1]))
    for j, (_, table, _) in enumerate(parts):
        tables[j, :len(table)] = table
    for (head, _, tail), text in zip(parts, _tables_json(tables, counts)):
        yield json.dumps(head)[:-1] + ', "obstacles": ' + text + (", " + json.dumps(tail)[1:] if tail else "}")


def _entry_parts(batch: World, rows: Sequence[int], metas: Sequence[dict | None], ids: Sequence[int | None],
                 with_key: bool) -> Iterator[tuple[dict, np.ndarray, dict]]:
    """Each world's entry in the file format, in three parts: the fields before its obstacles, its table
    of valid obstacles (with their velocities when they move), the fields after."""
    valid = np.asarray(batch.valid, bool)
    obstacles = np.asarray(batch.obstacles)
    velocity = None if batch.motion is None else np.asarray(batch.motion.velocity)
    bounds = None if batch.motion is None else np.asarray(batch.motion.bounds)
    start, target = np.asarray(batch.start).tolist(), np.asarray(batch.target).tolist()
    heading, target_radius = np.asarray(batch.heading).tolist(), np.asarray(batch.target_radius).tolist()
    keys = np.asarray(batch.key).tolist() if with_key and batch.key is not None else None
    for j, meta, id in zip(rows, metas, ids):
        table = obstacles[j][valid[j]]
        if velocity is not None:
            table = np.concatenate([table, velocity[j][valid[j]]], axis=1)
        head = {} if id is None else {"id": int(id)}
        head |= {"start": start[j], "heading": heading[j], "target": target[j], "target_radius": target_radius[j]}
        tail = {}
        if bounds is not None and np.all(np.isfinite(bounds[j])):
            tail["bounds"] = bounds[j].tolist()
        if keys is not None:
            tail["noise_key"] = keys[j]
        if meta:
            tail["meta"] = meta
        yield head, table, tail


def params_to_json(params: Params) -> dict:
    """Params as a JSON object (flags as booleans, an unlimited sensing range as null)."""
    def value(name):
        v = (bool if name in FLAG_NAMES else float)(getattr(params, name))
        return None if name in UNBOUNDED_PARAMS and v == math.inf else v

    return {n: value(n) for n in PARAM_NAMES}


WORLD_SEPARATOR = ",\n  "  # between two worlds of a world file's list, each on a line of its own


def iter_dumps(params: Params, worlds: Iterable[dict]) -> Iterator[str]:
    """The world file {"params": ..., "worlds": [...]} as text pieces, one world at a time, so that a
    file of many worlds is written without holding it (or its worlds) in memory: the params indented,
    then each world on a line of its own (greppable by id; json's compact C encoder writes 10^5 worlds in
    about a second, where its indented one, pure Python, took ten)."""
    return iter_dump_parts(params, ([json.dumps(world)] for world in worlds))


def separated(texts: Iterable[str]) -> Iterator[str]:
    """A part of a world file's list (`iter_dump_parts`): worlds already encoded, WORLD_SEPARATOR between."""
    for count, text in enumerate(texts):
        yield text if count == 0 else WORLD_SEPARATOR + text


def iter_dump_parts(params: Params, parts: Iterable[Iterable[str]]) -> Iterator[str]:
    """`iter_dumps` of worlds already encoded, in parts (each the text blocks of `separated`, an
    empty part holding none): the parts that local processes wrote for their shares join into the file
    one process would have written."""
    head = json.dumps({"params": params_to_json(params), "worlds": []}, indent=1)  # ends '"worlds": []\n}'
    opening = head[: -len("]\n}")]
    count = 0
    for part in parts:
        blocks = iter(part)
        first = next(blocks, "")
        if not first:
            continue
        yield opening + "\n  " if count == 0 else WORLD_SEPARATOR
        yield first
        yield from blocks
        count += 1
    yield head if count == 0 else "\n ]\n}"


def dumps(params: Params, worlds: Iterable[dict]) -> str:
    return "".join(iter_dumps(params, worlds))
