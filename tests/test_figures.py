"""The figure gallery: `orbital-figures --quick` writes every expected PNG into figures/ under the working
directory (never into the repository's docs/figures), each a real picture; all the trajectory figures share
one compiled batched rollout; the failure page fits its figure with or without failing worlds; bad input
gets one error line and exit 2."""

from __future__ import annotations

import contextlib
import io
import os

import matplotlib

matplotlib.use("Agg")

import matplotlib.image as mpimg  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.text import Text  # noqa: E402
from outputs import one_error_line  # noqa: E402

from experiments import figures  # noqa: E402
from orbital_jax import Params  # noqa: E402
from orbital_jax.core import traces  # noqa: E402
from orbital_jax.outputs import runs_table
from orbital_jax.viz import paper_figures, plotting, survey_plots
from orbital_jax.worlds import scenarios

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "docs", "example_worlds.json")

EXPECTED = paper_figures.FIGURE_FILES + runs_table.SURVEY_FILES


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    """Run the quick gallery once, without --out, from an empty working directory: (output folder, exit
    status, printed lines, batch traces during it). The output folder is <working directory>/figures."""
    cwd = tmp_path_factory.mktemp("cwd")
    before = traces.count("batch")
    printed = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(printed):
        mp.chdir(cwd)
        status = figures.main(["--quick"])
    lines = printed.getvalue().splitlines()
    return cwd / "figures", status, lines, traces.count("batch") - before


def test_exit_status_and_printed_paths(gallery):
    out, status, lines, _ = gallery
    assert status == 0
    assert sorted(os.path.basename(line) for line in lines) == sorted(EXPECTED)
    assert all((out.parent / line).is_file() for line in lines)


def test_default_out_is_figures_under_the_working_directory(gallery):
    """No --out: everything lands in ./figures and nothing else is written (the committed docs/figures,
    and so `git status`, stay untouched)."""
    out, _, lines, _ = gallery
    assert os.listdir(out.parent) == ["figures"]
    assert sorted(os.listdir(out)) == sorted(EXPECTED)
    assert all(os.path.dirname(line) == "figures" for line in lines), lines
    assert figures.build_parser().get_default("out") == "figures"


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


def _layout_problems(fig) -> list[str]:
    """The figure-level texts (title), legends and panels of `fig` that its edges cut, and the texts and
    legends that overlap a panel (with its titles and tick labels)."""
    FigureCanvasAgg(fig)  # a bare Figure has no renderer
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    tops = [(repr(t.get_text()), t.get_window_extent(renderer)) for t in fig.texts if t.get_text()]
    tops += [("legend", legend.get_window_extent(renderer)) for legend in fig.legends]
    panels = [(f"panel {i}", ax.get_tightbbox(renderer)) for i, ax in enumerate(fig.axes) if ax.axison]
    problems = [f"{name} cut by the figure's edge" for name, box in tops + panels
                if not (page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1)]
    problems += [f"{name} overlaps {panel}" for name, box in tops for panel, pbox in panels
                 if box.overlaps(pbox)]
    return problems


NO_FAILURE = ({"worlds": []}, None, [])  # parse_failures of a failures.json without failing world


def _one_failure() -> tuple:
    """A parsed failures.json holding one world (fig. 3's) marked as failing in the reactive mode."""
    p = Params()
    return {"worlds": [{"meta": {"world": 3, "failures": {"reactive": "trapped"}}}]}, p, [scenarios.fig3(p)]


@pytest.mark.parametrize("failures", [None, NO_FAILURE, "one"], ids=["no-file", "no-failure", "one-failure"])
def test_failure_page_fits_its_figure(failures):
    """The failure page keeps its title, legend and panels inside the figure and apart, even when it has
    no panel (it used to be one panel wide, cutting the title and legend) or a single one."""
    fig = survey_plots.failures_figure(_one_failure() if failures == "one" else failures)
    problems = _layout_problems(fig)
    assert not problems, problems
    texts = [t.get_text() for t in fig.findobj(Text)]
    if failures == "one":
        assert sum(ax.axison for ax in fig.axes) == 1 and fig.legends
    else:
        assert "no failing world in this survey" in texts and not fig.legends


def test_an_animation_has_a_frame_per_drawn_period_and_both_panels(tmp_path):
    from PIL import Image

    from orbital_jax.viz import animation

    p = Params(t_max=30.0)
    runs = plotting.simulate([(scenarios.fig7(p), p), (scenarios.fig7(p), p.replace(orbital=False))])
    path = animation.animate(runs, ["orbital", "reactive"], str(tmp_path / "a.gif"), max_frames=6)
    frames = animation.frame_periods([r.steps for r in runs], 6)
    assert frames[0] == 0 and frames[-1] == max(r.steps for r in runs) and len(frames) <= 7
    with Image.open(path) as gif:
        assert gif.n_frames == len(frames) and gif.size[0] > gif.size[1]  # two panels side by side
    assert [f.name for f in tmp_path.iterdir()] == ["a.gif"]  # no partial file left


def _blank_rows(frame: np.ndarray) -> int:
    """The longest run of rows of one colour (the background) in an image (rows, columns, channels)."""
    plain = (frame == frame[:, :1]).all(axis=(1, 2))
    longest = run = 0
    for row in plain:
        run = run + 1 if row else 0
        longest = max(longest, run)
    return longest


def test_the_fig3_animation_has_its_frames_and_size(tmp_path, capsys):
    """`orbital-figures --animate fig3 --out DIR --frames 100`: one GIF of at least 100 frames (every k-th
    period and the last), a 500 px wide panel per mode, as tall as its world: no band of background rows
    over a tenth of its height (fig. 3's world is about twice as wide as tall: the 500 × 540 panel it
    had left a band of about a fifth above the axes and another below), and the robot's disc inside the
    axes at every pose, at the target too."""
    from PIL import Image

    from orbital_jax.viz import animation

    assert figures.main(["--animate", "fig3", "--out", str(tmp_path), "--frames", "100"]) == 0
    path = tmp_path / "animation_fig3.gif"
    assert capsys.readouterr().out.strip() == str(path)
    with Image.open(path) as gif:
        assert 100 <= gif.n_frames <= 101 and gif.size[0] == 500 and gif.size[1] < 400
        assert _blank_rows(np.asarray(gif.convert("RGB"))) < 0.1 * gif.size[1]
    assert [f.name for f in tmp_path.iterdir()] == ["animation_fig3.gif"]
    p = Params()
    run, = plotting.simulate([(scenarios.fig3(p), p)])
    (x0, x1), (y0, y1) = animation.panel_limits(run)
    path_xy, r = run.path(), float(p.robot_radius)
    assert (path_xy[:, 0] - r >= x0).all() and (path_xy[:, 0] + r <= x1).all()
    assert (path_xy[:, 1] - r >= y0).all() and (path_xy[:, 1] + r <= y1).all()


@pytest.mark.parametrize("argv, expect", [(["--animate", "fig4"], "no such scenario"),
                                          (["--animate", "fig3", "--frames", "1"], "--frames must be at least 2"),
                                          (["--world", "1"], "go together"),
                                          (["--animate", "fig3", "--modes", "orbital,bug"], "unknown mode 'bug'"),
                                          (["--worlds-file", EXAMPLE, "--world", "3"], "has worlds 0 to 2")])
def test_bad_animation_input_is_one_line(tmp_path, capsys, argv, expect):
    one_error_line(figures.main(["--out", str(tmp_path / "out"), *argv]), capsys, expect)
    assert not (tmp_path / "out").exists()
