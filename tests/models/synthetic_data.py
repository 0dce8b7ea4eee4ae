"""Tiny class-dependent signals for fast classifier tests (not a physiological model)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from myoreach.recording import Recording, save_recording


def class_patterns(n_classes: int, n_channels: int, seed: int = 0) -> np.ndarray:
    """(n_classes, n_channels) channel amplitudes [V]; class 0 (rest) is small everywhere."""
    rng = np.random.default_rng(seed)
    pat = rng.uniform(0.2, 1.0, (n_classes, n_channels)) * 1e-4
    pat[0] = 1e-6
    return pat


def make_windows(
    n_per_class: int = 60,
    n_classes: int = 4,
    n_channels: int = 4,
    length: int = 64,
    seed: int = 0,
    gain_range: tuple[float, float] = (1.0, 1.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Windows (n, n_channels, length) float32 of white noise scaled by the class pattern."""
    rng = np.random.default_rng(seed + 1)
    pat = class_patterns(n_classes, n_channels)
    y = np.repeat(np.arange(n_classes), n_per_class)
    gain = rng.uniform(*gain_range, len(y))
    noise = rng.standard_normal((len(y), n_channels, length))
    w = noise * pat[y][:, :, None] * (1 + 0.1 * rng.standard_normal((len(y), n_channels, 1)))
    w *= gain[:, None, None]
    idx = rng.permutation(len(y))
    return w[idx].astype(np.float32), y[idx].astype(np.int64)


def write_protocol_recordings(
    out_dir: Path,
    n_groups: int = 3,
    n_classes: int = 4,
    n_channels: int = 4,
    fs: float = 1000.0,
    phase_s: float = 1.0,
    seed: int = 0,
    delay_s: float = 0.0,
) -> list[Path]:
    """One short recording per date group and region: phases 0, 1, 0, 2, ... of ``phase_s``;
    the signal follows the cue ``delay_s`` late (a reaction time)."""
    rng = np.random.default_rng(seed)
    pat = class_patterns(n_classes, n_channels)
    names = tuple(f"m{i}" for i in range(n_channels))
    seq = [c for k in range(1, n_classes) for c in (0, k)] + [0]
    n_phase = int(phase_s * fs)
    paths = []
    for g in range(1, n_groups + 1):
        for region in ("L", "M"):
            label = np.repeat(np.array(seq, np.int8), n_phase)
            lag = int(delay_s * fs)
            acted = np.concatenate([np.zeros(lag, np.int8), label[: len(label) - lag]])
            emg = rng.standard_normal((len(label), n_channels)) * pat[acted]
            rec = Recording(
                emg=emg.astype(np.float32),
                label=label,
                fs=fs,
                force_level=10.0,
                region=region,
                date_group=g,
                subject=1,
                channel_names=names,
            )
            p = out_dir / f"rec_g{g}_{region}.npz"
            save_recording(p, rec)
            paths.append(p)
    return paths
