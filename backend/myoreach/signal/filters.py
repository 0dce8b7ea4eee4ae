"""Filter designs of the preprocessing chain, as second-order sections (scipy ``sos``)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

from myoreach.signal.config import PreprocessConfig

SOS = npt.NDArray[np.float64]
"""Second-order sections, shape (n_sections, 6), as ``scipy.signal.sosfilt`` takes them."""


def design_bandpass(cfg: PreprocessConfig) -> SOS:
    """Butterworth band-pass ``cfg.band_hz`` of order ``cfg.band_order`` at ``cfg.fs``.

    Returns:
        (band_order, 6) sections (2 * band_order poles).
    """
    sos = sps.butter(cfg.band_order, cfg.band_hz, btype="bandpass", fs=cfg.fs, output="sos")
    return np.asarray(sos, dtype=np.float64)


def design_notch(cfg: PreprocessConfig) -> SOS:
    """IIR notches (``scipy.signal.iirnotch``, quality ``cfg.notch_q``) at every frequency of
    ``cfg.notch_frequencies``, one section each.

    Returns:
        (n_notches, 6) sections; (0, 6) when ``cfg.notch_hz`` is None.
    """
    sections = [
        sps.tf2sos(*sps.iirnotch(f0, cfg.notch_q, fs=cfg.fs)) for f0 in cfg.notch_frequencies
    ]
    if not sections:
        return np.zeros((0, 6), dtype=np.float64)
    return np.asarray(np.concatenate(sections, axis=0), dtype=np.float64)


def design_envelope(cfg: PreprocessConfig) -> SOS:
    """Butterworth low-pass ``cfg.envelope_hz`` of order ``cfg.envelope_order`` (the envelope
    of the rectified signal).

    Returns:
        (ceil(envelope_order / 2), 6) sections.
    """
    sos = sps.butter(cfg.envelope_order, cfg.envelope_hz, btype="lowpass", fs=cfg.fs, output="sos")
    return np.asarray(sos, dtype=np.float64)


def design_cleaning(cfg: PreprocessConfig) -> SOS:
    """Band-pass followed by the notches, as one cascade (what :func:`preprocess` applies
    before rectification).

    Returns:
        (n_sections, 6) sections.
    """
    return np.concatenate((design_bandpass(cfg), design_notch(cfg)), axis=0)
