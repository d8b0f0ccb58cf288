"""The figure gallery: `orbital-figures --quick` writes every expected PNG, each a real picture; all the
trajectory figures share one compiled batched rollout; bad input gets one error line and exit 2."""

from __future__ import annotations

import contextlib
import io
import os

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from experiments import figures  # noqa: E402
from orbital_jax import plotting  # noqa: E402

EXPECTED = figures.FIGURE_FILES + plotting.SURVEY_FILES


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    """Run the quick gallery once: (output folder, exit status, printed lines, batch traces during it)."""
    out = tmp_path_factory.mktemp("figures")
    traces = plotting.TRACE_COUNT["batch"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = figures.main(["--out", str(out), "--quick"])
    lines = printed.getvalue().splitlines()
    return out, status, lines, plotting.TRACE_COUNT["batch"] - traces


def test_exit_status_and_printed_paths(gallery):
    out, status, lines, _ = gallery
    assert status == 0
    assert sorted(os.path.basename(line) for line in lines) == sorted(EXPECTED)
    assert all(os.path.isfile(line) for line in lines)


@pytest.mark.parametrize("name", EXPECTED)
def test_every_figure_is_a_real_picture(gallery, name):
    out, *_ = gallery
    path = out / name
    assert path.is_file(), name
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    image = mpimg.imread(str(path))
    assert image.ndim == 3 and image.shape[0] >= 300 and image.shape[1] >= 300, image.shape
    rgb = image[..., :3].astype(np.float64)
    assert rgb.std() > 0.05, f"{name} looks like a flat colour (pixel std {rgb.std():.3f})"
    # more than a few colours: there is a drawing, not only a frame
    q = (rgb[::3, ::3] * 15).round().astype(np.int64)
    assert len(np.unique(q[..., 0] * 256 + q[..., 1] * 16 + q[..., 2])) > 20, name


def test_all_trajectories_share_one_compiled_program(gallery):
    *_, traces = gallery
    assert traces <= 1, f"the batched rollout was traced {traces} times during one gallery run"


def test_missing_survey_folder_is_one_error_line(tmp_path, capsys):
    status = figures.main(["--out", str(tmp_path / "o"), "--survey", str(tmp_path / "nowhere")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("orbital-figures: error:"), err
    assert not (tmp_path / "o").exists() or not os.listdir(tmp_path / "o")


def test_malformed_survey_and_bad_flags_exit_2(tmp_path, capsys):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "summary.json").write_text("{not json")
    (folder / "runs.csv").write_text("world,mode,reached,time_to_target\n0,orbital,1,3.0\n")
    assert figures.main(["--out", str(tmp_path / "o"), "--survey", str(folder)]) == 2
    assert figures.main(["--frobnicate"]) == 2
    (tmp_path / "file").write_text("x")
    assert figures.main(["--out", str(tmp_path / "file")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("orbital-figures: error:") for line in err), err
