"""sEMG synthesis at 2000 Hz from muscle activations, streaming (chunks join seamlessly).

Per muscle the signal is band-limited Gaussian noise whose standard deviation follows the
activation (the classic amplitude-modulated noise model of surface EMG, Hogan & Mann 1980):

    u   = log(1 + a (exp(A) - 1)) / A                 EMG amplitude from activation a
    s_m = mvc_rms * u * (1 + g F) * [sqrt(1-w) H0 n0 + sqrt(w) H1 n1]

with H0 the fresh spectrum (2nd-order Butterworth band-pass, corners per muscle, most power
20-150 Hz), H1 the same band compressed by ``FATIGUE_COMPRESSION`` (fatigue lowers the
conduction velocity and the spectrum's median frequency), F the fatigue state (first-order
low-pass of activation with the subject's time constant) and w = min(1, k F). The channels
then get crosstalk from neighbouring muscles, the session's electrode gains, a white noise
floor, power-line interference (fundamental and 3rd harmonic, frequency configurable) and
occasional motion artefacts (low-frequency transients on a few channels).

Every random stream has its own generator and every filter keeps its state, so
``generate(a[:k]); generate(a[k:])`` equals ``generate(a)`` sample for sample.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt
from scipy import signal

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.patient.profiles import SessionProfile, SubjectProfile

FloatArray = npt.NDArray[np.float64]

#: Spectral compression of fully fatigued muscle (frequency scale factor).
FATIGUE_COMPRESSION: Final[float] = 0.65

#: Fatigue state at which the spectrum is fully the fatigued one.
FATIGUE_FULL: Final[float] = 0.5

#: Low-pass corner of motion artefacts [Hz].
ARTEFACT_CORNER_HZ: Final[float] = 6.0


class SynthesisError(ValueError):
    """Bad input to the EMG synthesiser."""


def emg_amplitude(activation: npt.ArrayLike, shape: npt.ArrayLike) -> FloatArray:
    """EMG amplitude u in [0, 1] from activation a in [0, 1] (inverse of Manal & Buchanan).

    Args:
        activation: (n, 11) activations.
        shape: (11,) non-linearity A < 0 (A -> 0 is linear).
    """
    a = np.clip(np.asarray(activation, dtype=np.float64), 0.0, 1.0)
    s = np.asarray(shape, dtype=np.float64)
    return np.asarray(np.log1p(a * np.expm1(s)) / s, dtype=np.float64)


def _unit_band_sos(lo: float, hi: float, fs: float) -> FloatArray:
    """2nd-order band-pass (4 poles) scaled to unit output variance for unit white input."""
    sos = signal.butter(2, [lo, hi], btype="bandpass", fs=fs, output="sos")
    imp = np.zeros(int(fs * 2))
    imp[0] = 1.0
    h = signal.sosfilt(sos, imp)
    sos = sos.copy()
    sos[0, :3] /= np.sqrt(np.sum(h**2))
    return np.asarray(sos, dtype=np.float64)


class EmgSynthesizer:
    """Streaming 11-channel sEMG generator for one subject in one session.

    Args:
        subject: The person (amplitudes, spectra, crosstalk, fatigability).
        session: The sensor placement of the day (gains, noise, mains pick-up, artefacts).
        fs: Sampling rate [Hz].
        mains_hz: Power-line frequency [Hz].
        seed: Seed of the sample-level noise of this stream.
    """

    def __init__(
        self,
        subject: SubjectProfile,
        session: SessionProfile,
        fs: float = EMG_FS,
        mains_hz: float = 50.0,
        seed: int = 0,
    ) -> None:
        if not fs > 0 or not mains_hz > 0 or mains_hz * 3 >= fs / 2:
            raise SynthesisError(f"need fs > 6 * mains_hz > 0, got fs={fs}, mains={mains_hz}")
        self.subject = subject
        self.session = session
        self.fs = float(fs)
        self.mains_hz = float(mains_hz)
        ss = np.random.SeedSequence([seed, subject.subject, session.date_group, 0xE3])
        self._rng_fresh, self._rng_fat, self._rng_floor, self._rng_art, self._rng_amp = (
            np.random.default_rng(s) for s in ss.spawn(5)
        )
        n = N_CHANNELS
        self._sos_fresh = [
            _unit_band_sos(subject.band[i, 0], subject.band[i, 1], fs) for i in range(n)
        ]
        self._sos_fat = [
            _unit_band_sos(
                subject.band[i, 0] * FATIGUE_COMPRESSION,
                subject.band[i, 1] * FATIGUE_COMPRESSION,
                fs,
            )
            for i in range(n)
        ]
        self._zi_fresh = [np.zeros((s.shape[0], 2)) for s in self._sos_fresh]
        self._zi_fat = [np.zeros((s.shape[0], 2)) for s in self._sos_fat]
        mix = subject.crosstalk * session.crosstalk_scale
        self.mixing = np.eye(n) + mix  # channel c = sum_m mixing[c, m] * muscle m
        alpha = 1.0 / (subject.fatigue_tau * fs)
        self._fat_b = np.array([alpha])
        self._fat_a = np.array([1.0, alpha - 1.0])
        self._fat_zi = np.zeros((1, n))
        self._art_sos = signal.butter(2, ARTEFACT_CORNER_HZ, fs=fs, output="sos")
        self._art_zi = np.zeros((self._art_sos.shape[0], 2, n))
        self._fat_state = np.zeros(n)
        self._n = 0

    @property
    def fatigue(self) -> FloatArray:
        """Current fatigue state of each muscle (11,), 0 fresh, grows with sustained effort."""
        return self._fat_state.copy()

    def rest(self, seconds: float) -> None:
        """Recover from fatigue during ``seconds`` [s] of rest (no samples produced)."""
        if seconds < 0:
            raise SynthesisError(f"rest must be >= 0 s, got {seconds}")
        k = np.exp(-seconds / self.subject.fatigue_tau)
        self._fat_zi = self._fat_zi * k
        self._fat_state = self._fat_state * k

    def generate(self, activation: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """EMG (n, 11) float32 [V] for activations (n, 11) in [0, 1] at ``fs``."""
        a = np.asarray(activation, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != N_CHANNELS:
            raise SynthesisError(f"activation must be (n, {N_CHANNELS}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SynthesisError("activation contains NaN or inf")
        n = a.shape[0]
        if n == 0:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        subj, sess = self.subject, self.session
        a = np.clip(a / subj.strength[None, :], 0.0, 1.0)
        fat, self._fat_zi = signal.lfilter(self._fat_b, self._fat_a, a, axis=0, zi=self._fat_zi)
        self._fat_state = fat[-1].copy()
        w = np.clip(fat / FATIGUE_FULL, 0.0, 1.0)
        n0 = self._rng_fresh.standard_normal((n, N_CHANNELS))
        n1 = self._rng_fat.standard_normal((n, N_CHANNELS))
        for i in range(N_CHANNELS):
            n0[:, i], self._zi_fresh[i] = signal.sosfilt(
                self._sos_fresh[i], n0[:, i], zi=self._zi_fresh[i]
            )
            n1[:, i], self._zi_fat[i] = signal.sosfilt(
                self._sos_fat[i], n1[:, i], zi=self._zi_fat[i]
            )
        carrier = np.sqrt(1.0 - w) * n0 + np.sqrt(w) * n1
        amp = subj.mvc_rms * emg_amplitude(a, subj.shape) * (1.0 + subj.fatigue_gain * fat)
        muscles = amp * carrier
        emg = (muscles @ self.mixing.T) * sess.gain
        emg += self._rng_floor.standard_normal((n, N_CHANNELS)) * sess.noise_rms
        t = (self._n + np.arange(n)) / self.fs
        ph = 2 * np.pi * self.mains_hz * t[:, None] + sess.mains_phase
        emg += sess.mains_amp * (np.sin(ph) + 0.3 * np.sin(3 * ph))
        emg += self._artefacts(n)
        self._n += n
        return emg.astype(np.float32)

    def _artefacts(self, n: int) -> FloatArray:
        """Motion artefacts (n, 11) [V]: impulses at Poisson times, low-pass filtered."""
        events = self._rng_art.random(n) < self.session.artefact_rate / self.fs
        imp = np.zeros((n, N_CHANNELS))
        idx = np.flatnonzero(events)
        if idx.size:
            # each artefact hits a random subset of channels (cable / sensor bumped)
            hit = self._rng_amp.random((idx.size, N_CHANNELS)) < 0.3
            size = self._rng_amp.normal(0.0, 1.0, (idx.size, N_CHANNELS))
            # scale so that the filtered transient peaks near artefact_amp
            imp[idx] = hit * size * self.session.artefact_amp * self.fs / (4 * ARTEFACT_CORNER_HZ)
        out, self._art_zi = signal.sosfilt(self._art_sos, imp, axis=0, zi=self._art_zi)
        return np.asarray(out, dtype=np.float64)
