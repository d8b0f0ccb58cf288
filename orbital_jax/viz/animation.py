"""Animated runs: one recorded rollout per panel (side by side for several modes), as a GIF.

Each frame shows, per panel, the world (obstacles, where they stand then when they move, circles of
influence, target), the trajectory so far, the robot's disc (R_R) and heading, and while it avoids: the
obstacle it acts on and its limit cycle (radius R_c); the title carries the time. Written by matplotlib's
Pillow writer (Pillow is a matplotlib dependency) into a temporary file renamed into place, so a failed
run leaves no half-written GIF.
"""

from __future__ import annotations

import math
import os
import tempfile
from typing import Sequence

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from orbital_jax.survey.modes import MODES, planner_of
from orbital_jax.viz.plotting import (
    AVOIDANCE_COLOUR,
    Run,
    describe,
    finish_axes,
    influence_radii,
    plot_world,
    simulate,
    world_limits,
)

MAX_FRAMES = 200  # a longer run is drawn every k-th period


def frame_periods(run_steps: Sequence[int], max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The periods drawn: every k-th of the longest run (k the least that keeps `max_frames` frames),
    and its last one."""
    last = max(run_steps)
    stride = max(1, math.ceil((last + 1) / max_frames))
    return np.unique(np.append(np.arange(0, last + 1, stride), last))


PANEL_WIDTH = 5.0  # inches of one panel's axes box (100 dpi: 500 px)
TITLE_HEIGHT = 0.9  # inches above and below a panel's axes: its two-line title and the axis labels


def panel_limits(run: Run) -> tuple:
    """A panel's axis limits: the world, its circles of influence and the whole path, with room for the
    robot's disc (R_R) at every pose of it, the last one in the target included."""
    return world_limits(run.world, run.params, [run.path()], pad=float(run.params.robot_radius) + 0.2)


def figure_size(limits: Sequence[tuple]) -> tuple[float, float]:
    """(width, height) in inches of panels side by side, each PANEL_WIDTH wide: as tall as the tallest
    panel's limits make its equal-aspect axes, so that no empty band lies above or below them."""
    aspect = max((y1 - y0) / (x1 - x0) for (x0, x1), (y0, y1) in limits)
    return PANEL_WIDTH * len(limits), PANEL_WIDTH * aspect + TITLE_HEIGHT


def animate(runs: Sequence[Run], titles: Sequence[str], path: str, fps: float = 10.0,
            max_frames: int = MAX_FRAMES) -> str:
    """Write the runs (recorded rollouts of `plotting.simulate`) side by side as an animated GIF at
    `path`; returns `path`."""
    limits = [panel_limits(run) for run in runs]
    fig = Figure(figsize=figure_size(limits), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(runs)))
    panels = []
    for ax, run, title, (xlim, ylim) in zip(axes, runs, titles, limits):
        moving = run.trajectory.obstacles is not None
        plot_world(ax, run.world, run.params, robot=False, influence=True, obstacles=not moving)
        pose = np.asarray(run.trajectory.pose)
        valid = np.asarray(run.world.valid, bool)
        # moving obstacles: a disc and a circle of influence per obstacle, moved every frame
        discs = [(ax.add_patch(Circle(row[:2], row[2], facecolor="0.45", edgecolor="0.15", lw=0.8, zorder=2)),
                  ax.add_patch(Circle(row[:2], ri, fill=False, edgecolor="0.35", ls=(0, (4, 3)), lw=0.8, zorder=1)))
                 for row, ri in zip(np.asarray(run.world.obstacles)[valid],
                                    np.asarray(influence_radii(run.world, run.params))[valid])] if moving else []
        finish_axes(ax, xlim, ylim)
        radius = float(run.params.robot_radius)
        panels.append(dict(
            run=run, pose=pose, title=title, ax=ax, discs=discs, valid=valid,
            path=ax.plot([], [], color="tab:blue", lw=1.5, zorder=5)[0],
            robot=ax.add_patch(Circle(pose[0, :2], radius, fill=False, edgecolor="k", lw=1.2, zorder=6)),
            heading=ax.plot([], [], color="k", lw=1.5, zorder=6)[0],
            active=ax.add_patch(Circle((0, 0), 0, fill=False, edgecolor=AVOIDANCE_COLOUR, lw=2.0, zorder=5,
                                       visible=False)),
            cycle=ax.add_patch(Circle((0, 0), 0, fill=False, edgecolor=AVOIDANCE_COLOUR, ls="--", lw=1.2,
                                      zorder=5, visible=False))))

    def draw(t):
        artists = []
        for panel in panels:
            run, pose = panel["run"], panel["pose"]
            k = min(int(t), run.steps, len(pose) - 1)  # a finished run stays on its last pose
            x, y, theta = pose[k]
            panel["path"].set_data(pose[:k + 1, 0], pose[:k + 1, 1])
            panel["robot"].center = (x, y)
            reach = float(run.params.robot_radius)
            panel["heading"].set_data([x, x + reach * math.cos(theta)], [y, y + reach * math.sin(theta)])
            rows = np.asarray(run.world.obstacles if run.trajectory.obstacles is None else run.trajectory.obstacles[k])
            for (disc, circle), row in zip(panel["discs"], rows[panel["valid"]]):
                disc.center = circle.center = row[:2]
                artists += [disc, circle]
            obstacle = int(run.trajectory.obstacle[k]) if k < run.steps else -1
            for patch in (panel["active"], panel["cycle"]):
                patch.set_visible(obstacle >= 0)
            if obstacle >= 0:
                cx, cy, ro = rows[obstacle]
                panel["active"].center = panel["cycle"].center = (cx, cy)
                panel["active"].set_radius(ro)
                panel["cycle"].set_radius(float(run.trajectory.rc[k]))
            panel["ax"].set_title(f"{panel['title']}\nt = {k * run.dt:.1f} s", fontsize=10)
            artists += [panel["path"], panel["robot"], panel["heading"], panel["active"], panel["cycle"]]
        return artists

    frames = frame_periods([r.steps for r in runs], max_frames)
    movie = FuncAnimation(fig, draw, frames=frames, blit=False)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handle, partial = tempfile.mkstemp(suffix=".gif", dir=folder)
    os.close(handle)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(partial, 0o666 & ~mask)  # as an ordinary new file would be, not mkstemp's 0600
    try:
        movie.save(partial, writer=PillowWriter(fps=fps))
        os.replace(partial, path)
    except BaseException:
        os.unlink(partial)
        raise
    return path


def animate_modes(world, base, modes: Sequence[str], path: str, max_frames: int = MAX_FRAMES) -> str:
    """The run of `world` under each of `modes` (survey modes over the params `base`), side by side,
    into the GIF `path`."""

    runs = simulate([(world, base.replace(**MODES[m]), planner_of(m)) for m in modes])
    titles = [f"{m}: {describe(r)}" for m, r in zip(modes, runs)]
    return animate(runs, titles, path, max_frames=max_frames)
