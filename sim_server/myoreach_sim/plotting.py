"""Plots of simulated runs and of the workspace conditioning (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from myoreach.tasks import DEFAULT_WORKSPACE, TaskPath
from myoreach_sim.simulate import SimulationLog
from myoreach_sim.workspace_check import WorkspaceReport


def _workspace_patch() -> Rectangle:
    lo = DEFAULT_WORKSPACE.lower
    sx, sy = DEFAULT_WORKSPACE.size
    return Rectangle((lo[0], lo[1]), sx, sy, fill=False, ls=":", color="0.4", label="workspace")


def plot_run(
    log: SimulationLog, path: TaskPath, mode: str, summary: dict[str, Any], out: Path
) -> Path:
    """Trajectory over the standard path (left) and speed / force over time (right)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax, ax_v) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    ax.add_patch(_workspace_patch())
    ax.plot(
        path.points[:, 0], path.points[:, 1], "r--", lw=1.2, label=f"standard path ({path.name})"
    )
    motion = log.motion_samples()
    ax.plot(log.xy[motion, 0], log.xy[motion, 1], color="saddlebrown", lw=1.5, label="handle")
    ax.plot(*log.xy[0], "ko", ms=4, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (patient's right)")
    ax.set_ylabel("y [m] (forward)")
    lo, hi = DEFAULT_WORKSPACE.lower, DEFAULT_WORKSPACE.upper
    ax.set_xlim(lo[0] - 0.02, hi[0] + 0.02)
    ax.set_ylim(lo[1] - 0.02, hi[1] + 0.02)
    ax.legend(loc="upper right", fontsize=7)

    def fmt(key: str) -> str:
        value = summary.get(key)
        return "n/a" if value is None else f"{value:.3f}"

    ax.set_title(
        f"{mode}, {path.name}: λs {fmt('smoothness')}, λd {fmt('range_deviation')}, "
        f"λl {fmt('normalized_path_length')}",
        fontsize=9,
    )
    speed = np.hypot(log.v_xy[:, 0], log.v_xy[:, 1])
    ax_v.plot(log.t, speed, lw=1.0, label="speed [m/s]")
    ax_v.axhline(0.25, color="r", ls=":", lw=1.0, label="TCP limit 0.25 m/s")
    ax_v.set_xlabel("t [s]")
    ax_v.set_ylabel("speed [m/s]")
    ax_f = ax_v.twinx()
    ax_f.plot(log.t, np.hypot(log.f_xy[:, 0], log.f_xy[:, 1]), color="g", lw=0.8, alpha=0.7)
    ax_f.set_ylabel("|F/T force| [N]", color="g")
    ax_v.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_workspace(report: WorkspaceReport, out: Path) -> Path:
    """Condition number of the handle Jacobian over the workspace grid."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    mesh = ax.pcolormesh(report.xs, report.ys, report.condition.T, shading="nearest")
    fig.colorbar(mesh, ax=ax, label="cond(J) (2-norm)")
    ax.plot(*report.worst_xy, "rx", ms=10, label=f"worst {report.worst_condition:.2f}")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"UR5 handle Jacobian conditioning, grip height {report.height:.3f} m")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
