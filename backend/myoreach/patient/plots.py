"""Figures of the virtual patient (matplotlib, Agg backend, written to files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.arm_model import JOINT_NAMES
from myoreach.patient.movements import MovementResult


def plot_movement(res: MovementResult, title: str, path: Path) -> Path:
    """Joint angles [deg] and muscle activations over time of a movement, saved to ``path``."""
    fig, (ax_q, ax_a) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for j, name in enumerate(JOINT_NAMES):
        ax_q.plot(res.t, np.rad2deg(res.q[:, j]), label=name)
    ax_q.set_ylabel("joint angle [deg]")
    ax_q.legend(fontsize=8, loc="upper right")
    ax_q.set_title(title)
    for i, name in enumerate(CHANNEL_NAMES):
        ax_a.plot(res.t, res.activation[:, i], label=name, ls="-" if i < 10 else "--")
    ax_a.set_ylabel("activation")
    ax_a.set_xlabel("time [s]")
    ax_a.set_ylim(0, 1.02)
    ax_a.legend(fontsize=7, ncol=2, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_polar(
    angles: npt.NDArray[np.float64],
    activation: npt.NDArray[np.float64],
    title: str,
    path: Path,
) -> Path:
    """Each muscle's activation (n_angles, 11) against force direction, one polar panel each.

    ``angles`` (n_angles,) [rad] are clockwise from +y (forward), drawn as seen from above
    (forward up, right to the right).
    """
    fig, axes = plt.subplots(3, 4, figsize=(13, 10), subplot_kw={"projection": "polar"})
    closed = np.concatenate([angles, angles[:1]])
    top = max(float(activation.max()), 1e-3)
    for i, ax in enumerate(axes.flat):
        if i >= len(CHANNEL_NAMES):
            ax.set_visible(False)
            continue
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.plot(closed, np.concatenate([activation[:, i], activation[:1, i]]))
        ax.fill(closed, np.concatenate([activation[:, i], activation[:1, i]]), alpha=0.25)
        ax.set_ylim(0, top)
        ax.set_xticks(np.deg2rad(np.arange(0, 360, 45)))
        ax.set_xticklabels([str(c) for c in range(1, 9)])  # intent classes 1..8
        ax.set_yticks(np.linspace(0, top, 3)[1:])
        ax.set_title(CHANNEL_NAMES[i].replace("_", " "), fontsize=9)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{title}\n(seen from above; direction labels = intent class, 1 = forward)")
    fig.subplots_adjust(hspace=0.45, wspace=0.35)
    fig.savefig(path, dpi=60)
    plt.close(fig)
    return path
