"""Figures of the evaluations (matplotlib, Agg backend, written to files)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from sklearn.metrics import ConfusionMatrixDisplay


def plot_confusion(
    matrix: Sequence[Sequence[int]] | np.ndarray,
    labels: Sequence[str],
    title: str,
    path: Path,
) -> Path:
    """Row-normalised confusion matrix (true class in rows) as a PNG at ``path``."""
    m = np.asarray(matrix, dtype=np.float64)
    norm = m / np.maximum(m.sum(axis=1, keepdims=True), 1.0)
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * len(labels), 0.6 + 0.7 * len(labels)))
    ConfusionMatrixDisplay(norm, display_labels=list(labels)).plot(
        ax=ax, cmap="Blues", values_format=".2f", colorbar=False, xticks_rotation=45
    )
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_accuracy_bars(
    per_unit: dict[str, float], title: str, path: Path, reference: dict[str, float] | None = None
) -> Path:
    """Bar chart of accuracies per subject/group (and optional reference bars)."""
    keys = list(per_unit)
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(1.5 + 0.8 * len(keys), 3.2))
    width = 0.4 if reference else 0.7
    ax.bar(x - (width / 2 if reference else 0), [per_unit[k] for k in keys], width, label="ours")
    if reference:
        ax.bar(x + width / 2, [reference.get(k, np.nan) for k in keys], width, label="reference")
        ax.legend()
    ax.set_xticks(x, keys)
    ax.set_ylim(0, 1)
    ax.set_ylabel("accuracy")
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_decision_timeline(
    t: np.ndarray,
    cue: np.ndarray,
    decisions: dict[str, np.ndarray],
    title: str,
    path: Path,
) -> Path:
    """Cue and decided class of every window over time as a PNG at ``path``.

    Args:
        t: ``(n,)`` time of each window's last sample [s].
        cue: ``(n,)`` cued class 0..8 at that sample.
        decisions: name → ``(n,)`` decided class (drawn offset slightly, so equal decisions
            stay visible side by side).
        title: figure title.
        path: PNG file to write.
    """
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.step(t, cue, where="post", color="black", linewidth=2.0, label="cue")
    for i, (name, d) in enumerate(decisions.items()):
        ax.plot(t, np.asarray(d) + 0.12 * (i + 1), ".", markersize=2, label=name)
    ax.set_yticks(range(9), ["rest", *(str(c) for c in range(1, 9))])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("class")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8, markerscale=4)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
