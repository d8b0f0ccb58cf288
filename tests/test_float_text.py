"""float_text writes float tables as json.dumps does, byte for byte; worldfile.batch_to_text, built on it,
encodes world entries as json.dumps encodes batch_to_json's."""

import dataclasses
import json

import jax
import numpy as np
import pytest

from orbital_jax.core.float_text import _tables, tables_json
from orbital_jax.worlds import families as worlds
from orbital_jax.worlds.worldfile import batch_to_json, batch_to_text

rng = np.random.default_rng(2026)
N = 20_000
KINDS = {
    "float32 coordinates": rng.uniform(0, 30, N).astype(np.float32).astype(np.float64),
    "float32 over 21 decades": (rng.choice([-1, 1], N) * 10 ** rng.uniform(-5, 16, N)).astype(np.float32).astype(np.float64),
    "float64 over 21 decades": rng.choice([-1, 1], N) * 10 ** rng.uniform(-5, 16, N),
    "short decimals": np.array([float(f"{v:.{d}g}") for v, d in
                                zip(rng.uniform(-100, 100, N) * 10.0 ** rng.integers(-4, 14, N), rng.integers(1, 17, N))]),
    "integers and fractions": rng.integers(-10**6, 10**6, N) / rng.choice([1, 2, 4, 8, 1024, 3, 10], N),
    "next to powers of ten": 10.0 ** rng.integers(-4, 16, N) * (1 + rng.choice([-1, 1], N) * 2.0 ** -52 * rng.integers(0, 3, N)),
    "edges": np.array([1e-4, np.nextafter(1e-4, 0), np.nextafter(1e-4, 1), 1e15, np.nextafter(1e15, 0), 0.1, 1 / 3,
                       9.999999999999999, 0.0, -0.0, 5e-324, 1.7976931348623157e308, 2.0 ** -10, 2.0 ** 40,
                       123456789012345.25, 0.9999999999999999, 1.0000000000000002, 21.8896636962890625]),
}


@pytest.mark.parametrize("kind", KINDS)
def test_each_number_is_written_as_json_writes_it(kind):
    """One number per table, so that a number Python must write does not hide the others."""
    values = KINDS[kind].reshape(-1, 1, 1)
    got = tables_json(values, np.ones(len(values), np.int64))
    assert got == [json.dumps([[x]]) for x in KINDS[kind].tolist()]


def test_the_compiled_path_writes_almost_every_float32_coordinate():
    """The fast path is what the equality above tests: float32 worlds fall back to json rarely, and
    numbers beyond its range (or −0.0, or powers of two) always."""
    def compiled(values):
        values = np.ascontiguousarray(values.reshape(-1, 1, 1))
        return _tables(values, values.view(np.uint64), np.ones(len(values), np.int64))[2]

    assert compiled(KINDS["float32 coordinates"]).mean() > 0.999
    assert compiled(KINDS["short decimals"]).mean() > 0.99
    assert not compiled(np.array([1e15, 9e-5, -0.0, 0.5, 8.0, np.inf, np.nan])).any()


def test_tables_of_several_rows_and_lengths():
    values = rng.uniform(-5, 40, (50, 7, 3)).astype(np.float32).astype(np.float64)
    values[3, 2, 1] = 1e20  # its table, and only its, written by json
    counts = rng.integers(0, 8, 50)
    expected = [json.dumps(values[w, :counts[w]].tolist()) for w in range(50)]
    assert tables_json(values, counts) == expected


@pytest.mark.parametrize("writer", ["python", "compiled"])
def test_world_entries_are_encoded_as_json_encodes_them(writer, monkeypatch):
    """Moving obstacles (velocities, bounds), noise keys, ids, metas, invalid obstacle slots; by Python's
    json (a small output) and by float_text's compiled writer (a large one)."""
    from orbital_jax.worlds import worldfile

    monkeypatch.setattr(worldfile, "_tables_written", [0])
    monkeypatch.setattr(worldfile, "COMPILED_TABLES_AFTER", 10**12 if writer == "python" else -1)
    if writer == "python":  # the compiled writer is not even imported
        monkeypatch.setattr("orbital_jax.core.float_text.tables_json", lambda *a: pytest.fail("compiled writer used"))
    batch = worlds.generate(4, np.arange(12), worlds.make_family("paper", obstacle_speed=0.4))
    batch = jax.tree.map(np.asarray, batch)
    batch = dataclasses.replace(batch, valid=batch.valid & (np.arange(batch.valid.shape[1]) % 5 != 2))
    assert batch.motion is not None and batch.key is not None
    rows, ids = [0, 3, 7, 11], [5, None, 17, 2**31 - 1]
    metas = [{"failures": {"orbital": "collision"}}, None, {}, {"note": "x"}]
    for with_key in (False, True):
        got = list(batch_to_text(batch, rows, metas, ids, with_key))
        assert got == [json.dumps(entry) for entry in batch_to_json(batch, rows, metas, ids, with_key)]
    still = jax.tree.map(np.asarray, worlds.generate(4, np.arange(3), "paper"))
    assert list(batch_to_text(still, [2], [None], [9])) == [json.dumps(e) for e in batch_to_json(still, [2], [None], [9])]
