"""The notebooks run top to bottom in a fresh kernel (the survey at small sizes), and are committed clean.

The kernel is started from a temporary kernelspec that points at this interpreter (`sys.executable`), so
it imports the same environment as the tests whatever kernelspecs the machine has; the working tree is
put first on its PYTHONPATH, and matplotlib draws with Agg.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
KERNEL = "orbital-jax-tests"
CELL_TIMEOUT = 300  # seconds per cell
SMALL = {  # values substituted into each notebook's "parameters" cell
    "01_one_world.ipynb": {},
    "02_survey.ipynb": {"NUM_WORLDS": 64, "SWEEP_WORLDS": 32},
}
EXPECTED = {  # text each notebook must print
    "01_one_world.ipynb": ["fig. 3, orbital", "fig. 3, reactive", "slalom, orbital", "animation:"],
    "02_survey.ipynb": ["64 worlds × 2 configs", "time gain orbital vs reactive", "failures:",
                        "32 worlds × 6 configs", "paired gain of orbital over reactive per margin"],
}


def _read(name: str):
    return nbformat.read(NOTEBOOKS / name, as_version=4)


def _parameters_cell(nb):
    cells = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(cells) <= 1, "more than one cell tagged 'parameters'"
    return cells[0] if cells else None


def _override(nb, values: dict) -> None:
    """Replace the `NAME = ...` lines of the parameters cell (each must be there)."""
    if not values:
        return
    cell = _parameters_cell(nb)
    assert cell is not None, "no cell tagged 'parameters'"
    source = cell.source
    for name, value in values.items():
        source, count = re.subn(rf"^{name}\s*=.*$", f"{name} = {value!r}", source, flags=re.M)
        assert count == 1, f"parameter {name} not found in the parameters cell"
    cell.source = source


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    """A kernelspec running this interpreter, found through JUPYTER_PATH (restored afterwards)."""
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "orbital_jax tests",
        "language": "python",
        "env": {"MPLBACKEND": "Agg", "PYTHONPATH": path},
    }))
    saved = {k: os.environ.get(k) for k in ("JUPYTER_PATH", "MPLBACKEND")}
    os.environ["JUPYTER_PATH"] = os.pathsep.join(filter(None, [str(root), saved["JUPYTER_PATH"]]))
    os.environ["MPLBACKEND"] = "Agg"
    yield KERNEL
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


def _text(nb) -> str:
    parts = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.output_type == "stream":
                parts.append(out.text)
            elif out.output_type in ("execute_result", "display_data"):
                parts.append(out.data.get("text/plain", ""))
    return "".join(parts)


@pytest.mark.parametrize("name", sorted(SMALL))
def test_notebook_is_committed_without_outputs(name):
    nb = _read(name)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{name}: cell {i} has outputs"
            assert cell.execution_count is None, f"{name}: cell {i} has an execution count"
    if SMALL[name]:
        source = _parameters_cell(nb).source
        for key in SMALL[name]:
            assert re.search(rf"^{key}\s*=", source, flags=re.M), f"{name}: {key} not in the parameters cell"


@pytest.mark.parametrize("name", sorted(SMALL))
def test_notebook_runs(name, kernel_env):
    nb = _read(name)
    _override(nb, SMALL[name])
    client = nbclient.NotebookClient(nb, kernel_name=kernel_env, timeout=CELL_TIMEOUT, startup_timeout=120,
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()  # raises CellExecutionError at the first cell that fails
    errors = [out for cell in nb.cells for out in cell.get("outputs", []) if out.output_type == "error"]
    assert not errors, f"{name}: {errors[0].ename}: {errors[0].evalue}"
    text = _text(nb)
    for expected in EXPECTED[name]:
        assert expected in text, f"{name}: {expected!r} was not printed"
    if name == "01_one_world.ipynb":
        _check_compile_counts(text)


def _check_compile_counts(text: str) -> None:
    """Notebook 01's section 3: the twelve runs with changed parameters (an int margin among them) built
    no program, and the count it prints is one that counts: the static change after them built one."""
    runs, before, after, new = map(int, re.search(
        r"programs compiled before these (\d+) runs: (\d+), after: (\d+) \((-?\d+) new\)", text).groups())
    assert runs == 12 and before >= 2 and after == before and new == 0, (before, after)
    static = int(re.search(r"num_steps \+ 1 \(static\): [\d.]+ s, programs compiled after it: (\d+)", text).group(1))
    assert static == after + 1
