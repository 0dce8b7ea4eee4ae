"""Figures of the signal chain (matplotlib Agg canvas, written to files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from myoreach.signal.config import PreprocessConfig
from myoreach.signal.preprocess import Preprocessed
from myoreach.signal.response import design_response_db, measured_gain_db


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


def plot_response(
    cfg: PreprocessConfig, path: Path, probe_hz: tuple[float, ...] = ()
) -> dict[float, float]:
    """Magnitude response of the band-pass + notch cascade, with gains measured on sinusoids
    through :func:`~myoreach.signal.preprocess.preprocess` marked on it.

    Args:
        cfg: the chain's parameters.
        path: image file to write.
        probe_hz: frequencies to measure [Hz], each in (0, fs/2).

    Returns:
        Measured gain [dB] of each probe frequency.
    """
    grid = np.geomspace(0.5, cfg.nyquist * 0.999, 4000)
    freqs = np.unique(np.concatenate((grid, cfg.notch_frequencies)))  # dips reach the floor
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.semilogx(freqs, design_response_db(cfg, freqs), lw=1.0, label="design (sosfreqz)")
    measured = {f: measured_gain_db(cfg, f) for f in probe_hz}
    floor = -80.0
    if measured:
        gains = np.array(list(measured.values()))
        label = f"measured on sinusoids (preprocess; below {floor:g} dB drawn at {floor:g})"
        ax.plot(list(measured), np.maximum(gains, floor), "o", color="tab:red", label=label)
    for f0 in cfg.notch_frequencies:
        ax.axvline(f0, color="0.7", lw=0.6, ls=":")
    ax.set_ylim(floor - 2.0, 5.0)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("gain [dB]")
    notch = "no notch" if cfg.notch_hz is None else f"notch {cfg.notch_frequencies} Hz"
    ax.set_title(
        f"band-pass {cfg.band_hz[0]:g}-{cfg.band_hz[1]:g} Hz (N={cfg.band_order}), {notch}, "
        f"fs {cfg.fs:g} Hz"
    )
    ax.grid(alpha=0.3, which="both")
    fig.legend(loc="outside lower center", ncols=2)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return measured
