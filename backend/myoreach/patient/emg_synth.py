"""sEMG synthesis at 2000 Hz from muscle activations, streaming (chunks join seamlessly).

Per muscle the signal is band-limited Gaussian noise whose standard deviation follows the
activation (the classic amplitude-modulated noise model of surface EMG, Hogan & Mann 1980):

    u   = log(1 + a (exp(A) - 1)) / A                 EMG amplitude from activation a
    s_m = mvc_rms * u * (1 + g F) * sum_k sqrt(p_k) H_k n_k

with n_k independent white noises shaped by three band-pass bases H_k (``SPECTRAL_BASES``,
unit output variance, all applied to the 11 channels in one call) and p_k the muscle's power
share in each (sum 1): a muscle's spectrum is the mix sum_k p_k |H_k|^2, most power 20-150 Hz,
its median frequency set by the subject's ``spectral_centre``. F is the fatigue state
(first-order low-pass of activation with the subject's time constant); fatigue raises the
amplitude (gain g) and moves power toward the low basis (spectral compression: lower
conduction velocity, lower median frequency). The channels then get crosstalk from
neighbouring muscles, the session's electrode gains, a white noise floor, power-line
interference (fundamental and 3rd harmonic, frequency configurable), ECG crosstalk (QRS
transients at the subject's heart rate, largest on pectoralis major and latissimus dorsi) and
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


def fresh_shares(centre: npt.ArrayLike) -> FloatArray:
    """Power shares (11, 3) in the (low, mid, high) bases of unfatigued muscles.

    ``centre`` (11,) in [0, 1]: 0 puts 40 % of the power in the low basis, 1 in the high one;
    the mid basis always holds 60 %.
    """
    c = np.clip(np.asarray(centre, dtype=np.float64), 0.0, 1.0)
    return np.column_stack([0.4 * (1 - c), np.full_like(c, 0.6), 0.4 * c])


#: Band-pass bases of the EMG spectrum (low, mid, high) [Hz], 2nd-order Butterworth each.
SPECTRAL_BASES: Final[tuple[tuple[float, float], ...]] = (
    (15.0, 70.0),
    (30.0, 140.0),
    (55.0, 220.0),
)

#: Power shares (low, mid, high) a fully fatigued muscle moves toward.
FATIGUED_SHARES: Final[tuple[float, float, float]] = (0.75, 0.25, 0.0)

#: Fatigue state at which the spectrum is fully the fatigued one.
FATIGUE_FULL: Final[float] = 0.5

#: Minimum block of noise generated at once [samples] (amortises per-call overhead).
NOISE_BLOCK: Final[int] = 2000

#: Band of the QRS-like ECG transients [Hz].
ECG_BAND_HZ: Final[tuple[float, float]] = (8.0, 35.0)

#: Beat-to-beat variability of the RR interval (relative standard deviation).
ECG_RR_SD: Final[float] = 0.04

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
        rngs = [np.random.default_rng(s) for s in ss.spawn(4 + len(SPECTRAL_BASES))]
        self._rng_floor, self._rng_art, self._rng_amp, _ = rngs[:4]
        self._rng_bases = rngs[4:]
        n = N_CHANNELS
        # float32 noise path: half the memory traffic, ample precision for a noise carrier
        self._sos = [_unit_band_sos(lo, hi, fs).astype(np.float32) for lo, hi in SPECTRAL_BASES]
        self._zi = [np.zeros((sos.shape[0], 2, n), dtype=np.float32) for sos in self._sos]
        self._shares = fresh_shares(subject.spectral_centre)
        mix = subject.crosstalk * session.crosstalk_scale
        self.mixing = np.eye(n) + mix  # channel c = sum_m mixing[c, m] * muscle m
        alpha = 1.0 / (subject.fatigue_tau * fs)
        self._fat_b = np.array([alpha])
        self._fat_a = np.array([1.0, alpha - 1.0])
        self._fat_zi = np.zeros((1, n))
        self._art_sos = signal.butter(2, ARTEFACT_CORNER_HZ, fs=fs, output="sos")
        self._art_zi = np.zeros((self._art_sos.shape[0], 2, n))
        self._ecg_sos = signal.butter(2, ECG_BAND_HZ, btype="bandpass", fs=fs, output="sos")
        self._ecg_zi = np.zeros((self._ecg_sos.shape[0], 2))
        # scale a unit impulse to a transient of unit peak
        imp = np.zeros(int(fs))
        imp[0] = 1.0
        self._ecg_scale = 1.0 / np.max(np.abs(signal.sosfilt(self._ecg_sos, imp)))
        self._rng_ecg = np.random.default_rng(ss.spawn(1)[0])
        self._next_beat = int(self._rng_ecg.uniform(0.0, 60.0 / subject.heart_rate) * fs)
        self._fat_state = np.zeros(n)
        self._noise_buf = np.zeros((0, 5, n), dtype=np.float32)
        self._noise_n = 0  # samples of noise stream produced so far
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
        phi = np.minimum(fat * (1.0 / FATIGUE_FULL), 1.0).astype(np.float32)
        noise = self._take_noise(n)  # (n, 5, 11): 3 shaped bases, floor, artefacts
        carrier = np.zeros((n, N_CHANNELS), dtype=np.float32)
        for k in range(len(self._sos)):
            fresh = self._shares[:, k].astype(np.float32)
            share = fresh + phi * (np.float32(FATIGUED_SHARES[k]) - fresh)
            carrier += np.sqrt(share) * noise[:, k]
        amp = subj.mvc_rms * emg_amplitude(a, subj.shape) * (1.0 + subj.fatigue_gain * fat)
        muscles = amp * carrier
        emg = (muscles @ self.mixing.T) * sess.gain
        emg += noise[:, 3] * sess.noise_rms
        t = (self._n + np.arange(n)) / self.fs
        w = 2 * np.pi * self.mains_hz * t
        p1, p3 = sess.mains_phase, 3 * sess.mains_phase
        # sin(w t + p) = sin(w t) cos(p) + cos(w t) sin(p): trigonometry on (n,) only
        emg += np.outer(np.sin(w), sess.mains_amp * np.cos(p1))
        emg += np.outer(np.cos(w), sess.mains_amp * np.sin(p1))
        emg += np.outer(np.sin(3 * w), 0.3 * sess.mains_amp * np.cos(p3))
        emg += np.outer(np.cos(3 * w), 0.3 * sess.mains_amp * np.sin(p3))
        emg += noise[:, 4]
        self._n += n
        return emg.astype(np.float32)

    def _take_noise(self, n: int) -> npt.NDArray[np.float32]:
        """The next n rows (n, 5, 11) of the activation-independent noise streams.

        They are produced in blocks of at least ``NOISE_BLOCK`` samples (fewer, larger calls
        for small live chunks); random draws and filter states run in sequence, so the
        stream does not depend on how it is cut into chunks.
        """
        if self._noise_buf.shape[0] < n:
            m = max(n - self._noise_buf.shape[0], NOISE_BLOCK)
            parts = []
            for k, sos in enumerate(self._sos):
                white = self._rng_bases[k].standard_normal((m, N_CHANNELS), dtype=np.float32)
                shaped, self._zi[k] = signal.sosfilt(sos, white, axis=0, zi=self._zi[k])
                parts.append(shaped.astype(np.float32, copy=False))
            parts.append(self._rng_floor.standard_normal((m, N_CHANNELS), dtype=np.float32))
            parts.append((self._artefacts(m) + self._ecg(m)).astype(np.float32))
            block = np.stack(parts, axis=1)
            if self._noise_buf.shape[0] == 0:
                if m == n:  # exactly what is asked (large offline chunks): no copy
                    return block
                self._noise_buf = block
            else:
                self._noise_buf = np.concatenate([self._noise_buf, block])
        out, self._noise_buf = self._noise_buf[:n], self._noise_buf[n:]
        return out

    def _ecg(self, n: int) -> FloatArray:
        """ECG crosstalk (n, 11) [V] for the next n samples of the noise stream."""
        start = self._noise_n
        self._noise_n += n
        imp = np.zeros(n)
        rr = 60.0 / self.subject.heart_rate * self.fs
        while self._next_beat < start + n:
            imp[self._next_beat - start] = self._ecg_scale
            self._next_beat += max(
                1, round(rr * (1.0 + ECG_RR_SD * self._rng_ecg.standard_normal()))
            )
        qrs, self._ecg_zi = signal.sosfilt(self._ecg_sos, imp, zi=self._ecg_zi)
        return np.outer(qrs, self.session.ecg_amp)

    def _artefacts(self, n: int) -> FloatArray:
        """Motion artefacts (n, 11) [V]: impulses at Poisson times, low-pass filtered."""
        events = self._rng_art.random(n) < self.session.artefact_rate / self.fs
        idx = np.flatnonzero(events)
        if idx.size == 0 and not np.any(np.abs(self._art_zi) > 1e-12):
            return np.zeros((n, N_CHANNELS))  # nothing ringing: skip the filter
        imp = np.zeros((n, N_CHANNELS))
        if idx.size:
            # each artefact hits a random subset of channels (cable / sensor bumped)
            z = self._rng_amp.standard_normal((idx.size, 2, N_CHANNELS))
            hit = z[:, 0] < -0.5244  # P = 0.3
            size = z[:, 1]
            # scale so that the filtered transient peaks near artefact_amp
            imp[idx] = hit * size * self.session.artefact_amp * self.fs / (4 * ARTEFACT_CORNER_HZ)
        out, self._art_zi = signal.sosfilt(self._art_sos, imp, axis=0, zi=self._art_zi)
        return np.asarray(out, dtype=np.float64)
