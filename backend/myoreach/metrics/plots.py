"""Figures: the four test paths (paper Fig. 24) and one trajectory against its path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from myoreach.metrics.kinematics import speeds
from myoreach.metrics.trajectory import TrajectoryMetrics
from myoreach.metrics.validation import as_trajectory
from myoreach.tasks import DEFAULT_WORKSPACE, PATH_NAMES, TARGETS, TaskPath, get_path

# matplotlib's object API (Figure, not pyplot) renders with Agg and needs no display.


def _workspace(ax: Axes) -> None:
    lo, hi = DEFAULT_WORKSPACE.lower, DEFAULT_WORKSPACE.upper
    ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], "k-", lw=1)
    third = DEFAULT_WORKSPACE.size[0] / 3
    for x in (lo[0] + third, hi[0] - third):
        ax.plot([x, x], [lo[1], hi[1]], "k:", lw=0.8)
    for i, name in enumerate("LMR"):
        ax.text(lo[0] + third * (i + 0.5), hi[1] - 0.02, name, ha="center", va="top", alpha=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_paths(out: Path) -> None:
    """Draw the four paths, the 9 targets and the workspace with its regions to ``out``."""
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    axes = fig.subplots(2, 2)
    for ax, name in zip(axes.ravel(), PATH_NAMES, strict=True):
        p = get_path(name)
        _workspace(ax)
        ax.plot(p.points[:, 0], p.points[:, 1], "r--", lw=1.5, label=name)
        ax.plot(*p.start, "go", ms=6, label="start")
        ax.plot(TARGETS[:, 0], TARGETS[:, 1], "k.", ms=5)
        for k, (x, y) in enumerate(TARGETS):
            ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7)
        ax.set_title(f"{name}: L = {p.length:.4f} m")
        ax.legend(loc="lower right", fontsize=7)
    fig.savefig(out, dpi=120)


def plot_trajectory(
    t: ArrayLike, xy: ArrayLike, path: TaskPath, metrics: TrajectoryMetrics, out: Path
) -> None:
    """Draw a trajectory over its standard path and its speed profile to ``out``."""
    tt, p = as_trajectory(t, xy)
    v = speeds(tt, p)
    fig = Figure(figsize=(12, 4.5), layout="constrained")
    ax0, ax1 = fig.subplots(1, 2)
    _workspace(ax0)
    ax0.plot(path.points[:, 0], path.points[:, 1], "r--", lw=1.5, label=f"{path.name} (standard)")
    ax0.plot(p[:, 0], p[:, 1], color="saddlebrown", lw=1, label="trajectory")
    ax0.legend(loc="lower right", fontsize=8)
    ax0.set_title(f"λd = {metrics.range_deviation:.3f}   λl = {metrics.normalized_path_length:.3f}")
    ax1.plot(tt, v, lw=1)
    ax1.axhline(float(np.mean(v)), color="gray", ls=":", label="mean speed")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("speed [m/s]")
    sp = "n/a" if np.isnan(metrics.sparc) else f"{metrics.sparc:.2f}"
    sm = "n/a" if np.isnan(metrics.smoothness) else f"{metrics.smoothness:.3f}"
    ax1.set_title(f"λs = {sm}   SPARC = {sp}   peaks = {metrics.n_speed_peaks}")
    ax1.legend(fontsize=8)
    fig.savefig(out, dpi=120)
