"""sEMG synthesis: amplitude, spectrum, crosstalk, noise, mains, gains, fatigue, streaming."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.patient.emg_synth import EmgSynthesizer, SynthesisError, emg_amplitude
from myoreach.patient.profiles import SessionProfile, SubjectProfile

FS = EMG_FS
M = {n: i for i, n in enumerate(CHANNEL_NAMES)}


def _quiet_session(date_group: int = 1, **changes: object) -> SessionProfile:
    sess = SessionProfile.from_seed(1, date_group, seed=3)
    quiet: dict[str, object] = {"artefact_rate": 0.0, "ecg_amp": np.zeros(11)}
    return dataclasses.replace(sess, **{**quiet, **changes})  # type: ignore[arg-type]


def _synth(sess: SessionProfile | None = None, mains_hz: float = 50.0) -> EmgSynthesizer:
    return EmgSynthesizer(
        SubjectProfile.from_seed(1, seed=3), sess or _quiet_session(), mains_hz=mains_hz, seed=5
    )


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x, dtype=np.float64) ** 2, axis=0))


def test_amplitude_relation_is_the_inverse_of_manal_buchanan() -> None:
    # hand-computed: A = -1, a = 0.5 -> u = -ln(1 - 0.5 (1 - e^-1)) = 0.37989
    assert emg_amplitude([[0.5]], [-1.0])[0, 0] == pytest.approx(0.379885, abs=1e-6)
    a = np.linspace(0, 1, 11)[:, None]
    u = emg_amplitude(a, [-1.0])[:, 0]
    assert u[0] == 0 and u[-1] == pytest.approx(1.0)
    assert np.all(u[1:-1] < a[1:-1, 0])  # curvilinear: below the straight line
    # and activation recovered by the forward relation (exp(A u) - 1) / (exp(A) - 1)
    np.testing.assert_allclose(np.expm1(-u) / np.expm1(-1.0), a[:, 0], atol=1e-12)


def test_chunked_generation_equals_whole() -> None:
    a = np.clip(np.random.default_rng(0).uniform(0, 0.6, (6000, 11)), 0, 1)
    sess = dataclasses.replace(SessionProfile.from_seed(1, 1, seed=3), artefact_rate=5.0)
    whole = _synth(sess).generate(a)
    s = _synth(sess)
    parts = np.concatenate([s.generate(a[:1234]), s.generate(a[1234:1300]), s.generate(a[1300:])])
    assert whole.dtype == np.float32 and whole.shape == (6000, 11)
    np.testing.assert_array_equal(parts, whole)


def test_rms_rises_with_activation_and_rest_sits_on_the_noise_floor() -> None:
    sess = _quiet_session()
    s = _synth(sess)
    levels = [0.0, 0.05, 0.1, 0.2, 0.4, 0.8]
    rms = np.array([_rms(s.generate(np.full((4000, 11), lv))) for lv in levels])
    assert np.all(np.diff(rms, axis=0) > 0)
    floor = np.sqrt(sess.noise_rms**2 + sess.mains_amp**2 * (1 + 0.3**2) / 2)
    np.testing.assert_allclose(rms[0], floor, rtol=0.1)
    assert np.all(rms[-1] > 20 * rms[0])


def test_spectrum_mostly_between_20_and_150_hz_with_mains_line() -> None:
    s = _synth(mains_hz=60.0)
    x = s.generate(np.full((20000, 11), 0.3)).astype(np.float64)
    f, p = signal.welch(x, fs=FS, nperseg=2048, axis=0)
    band = (f >= 20) & (f <= 150)
    assert np.all(p[band].sum(axis=0) / p.sum(axis=0) > 0.7)
    rest = s.generate(np.zeros((20000, 11))).astype(np.float64)
    f, p = signal.welch(rest, fs=FS, nperseg=2000, axis=0)
    assert np.all(f[np.argmax(p, axis=0)] == 60.0)


def test_crosstalk_reaches_neighbours_only() -> None:
    sess = _quiet_session(noise_rms=np.full(11, 1e-9), mains_amp=np.zeros(11))
    a = np.zeros((8000, 11))
    a[:, M["biceps_brachii"]] = 0.5
    r = _rms(_synth(sess).generate(a))
    assert r[M["brachialis"]] > 0.02 * r[M["biceps_brachii"]]
    assert r[M["brachialis"]] > 100 * r[M["latissimus_dorsi"]]


def test_sensor_replacement_changes_gains_between_date_groups() -> None:
    a = np.full((8000, 11), 0.3)
    s1, s2 = _quiet_session(1), _quiet_session(2)
    r1, r2 = _rms(_synth(s1).generate(a)), _rms(_synth(s2).generate(a))
    ratio = r2 / r1
    assert np.std(np.log(ratio)) > 0.1  # not a common factor
    np.testing.assert_allclose(ratio, s2.gain / s1.gain, rtol=0.35)


def test_fatigue_raises_amplitude_and_compresses_the_spectrum() -> None:
    s = _synth()
    fresh = s.generate(np.full((10000, 11), 0.6)).astype(np.float64)
    s.generate(np.full((int(60 * FS), 11), 0.6))
    tired = s.generate(np.full((10000, 11), 0.6)).astype(np.float64)
    assert np.all(_rms(tired) > 1.1 * _rms(fresh))

    def median_freq(x: np.ndarray) -> np.ndarray:
        f, p = signal.welch(x, fs=FS, nperseg=1024, axis=0)
        c = np.cumsum(p, axis=0) / p.sum(axis=0)
        return f[np.argmax(c >= 0.5, axis=0)]

    assert np.all(median_freq(tired) < 0.95 * median_freq(fresh))
    assert np.all(s.fatigue > 0.2)
    s.rest(600.0)
    assert np.all(s.fatigue < 0.01)


def test_motion_artefacts_are_occasional_low_frequency_transients() -> None:
    sess = dataclasses.replace(SessionProfile.from_seed(1, 1, seed=3), artefact_rate=1.0)
    x = _synth(sess).generate(np.zeros((int(20 * FS), 11))).astype(np.float64)
    quiet = _synth(_quiet_session()).generate(np.zeros((int(20 * FS), 11))).astype(np.float64)
    low = signal.butter(4, 10, fs=FS, output="sos")
    assert np.max(np.abs(signal.sosfilt(low, x, axis=0))) > 5 * np.max(
        np.abs(signal.sosfilt(low, quiet, axis=0))
    )


def test_ecg_crosstalk_beats_at_the_heart_rate_mostly_on_the_chest() -> None:
    subject = SubjectProfile.from_seed(1, seed=3)
    sess = _quiet_session(ecg_amp=SessionProfile.from_seed(1, 1, seed=3).ecg_amp)
    with_ecg = _synth(sess).generate(np.zeros((int(20 * FS), 11))).astype(np.float64)
    without = _synth().generate(np.zeros((int(20 * FS), 11))).astype(np.float64)
    qrs = with_ecg - without  # same seeds: the difference is the ECG alone
    pec = qrs[:, M["pectoralis_major"]]
    peaks, _ = signal.find_peaks(np.abs(pec), height=0.5 * np.abs(pec).max(), distance=0.4 * FS)
    rr = np.diff(peaks) / FS
    assert np.median(rr) == pytest.approx(60.0 / subject.heart_rate, rel=0.05)
    rms = np.sqrt(np.mean(qrs**2, axis=0))
    assert int(np.argmax(rms)) in (M["pectoralis_major"], M["latissimus_dorsi"])


def test_subjects_are_reproducible_and_differ() -> None:
    a, b = SubjectProfile.from_seed(1, 7), SubjectProfile.from_seed(1, 7)
    c = SubjectProfile.from_seed(2, 7)
    np.testing.assert_array_equal(a.mvc_rms, b.mvc_rms)
    assert not np.allclose(a.mvc_rms, c.mvc_rms)
    assert not np.allclose(a.spectral_centre, c.spectral_centre)


def test_bad_input_is_refused() -> None:
    s = _synth()
    with pytest.raises(SynthesisError):
        s.generate(np.zeros((10, 10)))
    with pytest.raises(SynthesisError):
        s.generate(np.full((10, 11), np.nan))
    with pytest.raises(SynthesisError):
        s.rest(-1.0)
    with pytest.raises(SynthesisError):
        EmgSynthesizer(SubjectProfile.from_seed(1), _quiet_session(), mains_hz=400.0)
