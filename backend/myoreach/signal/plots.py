"""Figures of the signal chain (matplotlib Agg canvas, written to files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from myoreach.signal.preprocess import Preprocessed


def plot_stages(
    raw: npt.NDArray[np.floating],
    out: Preprocessed,
    fs: float,
    channel: int,
    path: Path,
    title: str = "",
    unit: str = "V",
) -> Path:
    """The paper's Fig. 17 for one channel: raw, band-passed, rectified, envelope.

    Args:
        raw: (n_samples, n_channels) raw signal [V].
        out: :func:`~myoreach.signal.preprocess.preprocess` output of ``raw``.
        fs: sampling rate [Hz].
        channel: channel index to show.
        path: image file to write (format from the suffix, e.g. ``.png``).
        title: figure title.
        unit: unit of the signal ("V"; "a.u." for data in recorder units).

    Returns:
        ``path``.
    """
    t = np.arange(raw.shape[0]) / fs
    panels = (
        ("raw", raw[:, channel], unit),
        ("band-pass + notch", out.filtered[:, channel], unit),
        ("rectified", out.rectified[:, channel], unit),
        ("envelope", out.envelope[:, channel], unit),
    )
    fig = Figure(figsize=(9, 8), layout="constrained")
    FigureCanvasAgg(fig)  # Agg canvas: no GUI, no global pyplot state
    axes = fig.subplots(len(panels), 1, sharex=True)
    for ax, (label, y, unit) in zip(axes, panels, strict=True):
        ax.plot(t, y, lw=0.6, color="tab:blue" if label != "envelope" else "tab:red")
        ax.set_ylabel(f"{label}\n[{unit}]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
