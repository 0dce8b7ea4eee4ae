"""Filter designs against scipy reference designs, and measured sinusoid attenuation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from myoreach.signal import (
    PreprocessConfig,
    SignalError,
    design_bandpass,
    design_cleaning,
    design_envelope,
    design_notch,
    preprocess,
)
from myoreach.signal.response import design_response_db, measured_gain_db


def test_bandpass_matches_scipy_butter() -> None:
    cfg = PreprocessConfig()
    ref = sps.butter(4, [20.0, 450.0], btype="bandpass", fs=2000.0, output="sos")
    sos = design_bandpass(cfg)
    assert sos.shape == (4, 6)
    np.testing.assert_allclose(sos, ref, rtol=0, atol=1e-15)


def test_bandpass_at_1000_hz_matches_scipy() -> None:
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0)
    ref = sps.butter(4, [20.0, 450.0], btype="bandpass", fs=1000.0, output="sos")
    np.testing.assert_allclose(design_bandpass(cfg), ref, rtol=0, atol=1e-15)


def test_notch_matches_scipy_iirnotch() -> None:
    cfg = PreprocessConfig()
    b, a = sps.iirnotch(50.0, 30.0, fs=2000.0)
    sos = design_notch(cfg)
    assert sos.shape == (1, 6)
    np.testing.assert_allclose(sos[0, :3] * a[0], b * sos[0, 3], rtol=1e-12)
    np.testing.assert_allclose(sos, sps.tf2sos(b, a), rtol=0, atol=1e-15)


def test_notch_harmonics_only_below_nyquist() -> None:
    # 60 Hz at 1000 Hz: 60, 120, ..., 480 lie below Nyquist 500; 540, 600 do not.
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0, notch_harmonics=10)
    assert cfg.notch_frequencies == (60.0, 120.0, 180.0, 240.0, 300.0, 360.0, 420.0, 480.0)
    sos = design_notch(cfg)
    assert sos.shape == (8, 6)
    for k, f0 in enumerate(cfg.notch_frequencies):
        np.testing.assert_allclose(
            sos[k], sps.tf2sos(*sps.iirnotch(f0, 30.0, fs=1000.0))[0], rtol=0, atol=1e-15
        )


def test_no_notch_gives_empty_sections() -> None:
    cfg = PreprocessConfig(notch_hz=None)
    assert design_notch(cfg).shape == (0, 6)
    assert cfg.notch_frequencies == ()
    np.testing.assert_array_equal(design_cleaning(cfg), design_bandpass(cfg))


def test_envelope_matches_scipy_butter() -> None:
    cfg = PreprocessConfig(envelope_hz=8.0, envelope_order=3)
    ref = sps.butter(3, 8.0, btype="lowpass", fs=2000.0, output="sos")
    np.testing.assert_allclose(design_envelope(cfg), ref, rtol=0, atol=1e-15)


def test_cleaning_is_bandpass_then_notch() -> None:
    cfg = PreprocessConfig(notch_harmonics=3)
    sos = design_cleaning(cfg)
    np.testing.assert_array_equal(sos[:4], design_bandpass(cfg))
    np.testing.assert_array_equal(sos[4:], design_notch(cfg))
    assert sos.shape == (7, 6)


def _steady_gain_db(cfg: PreprocessConfig, freq: float) -> float:
    """Gain of the band-pass + notch cascade measured on a sinusoid, after transients."""
    t = np.arange(int(4 * cfg.fs)) / cfg.fs
    x = np.sin(2 * np.pi * freq * t)[:, None]
    y = preprocess(x, cfg).filtered[:, 0]
    tail = slice(int(3 * cfg.fs), None)
    return float(20 * np.log10(np.std(y[tail]) / np.std(x[tail, 0])))


def _reference_gain_db(cfg: PreprocessConfig, freq: float) -> float:
    _, h = sps.sosfreqz(design_cleaning(cfg), worN=[freq], fs=cfg.fs)
    return float(20 * np.log10(np.abs(h[0])))


@pytest.mark.parametrize(
    ("freq", "check"),
    [
        (50.0, lambda g: g < -30.0),
        (100.0, lambda g: abs(g) < 0.5),
        (250.0, lambda g: abs(g) < 0.5),
        (5.0, lambda g: g < -40.0),
        (700.0, lambda g: g < -25.0),
    ],
)
def test_sinusoid_attenuation_at_2000_hz(freq: float, check: object) -> None:
    cfg = PreprocessConfig()
    gain = _steady_gain_db(cfg, freq)
    assert callable(check) and check(gain), f"{freq} Hz: {gain:.2f} dB"
    if freq != 50.0:  # at the notch centre the reference is -inf dB
        assert gain == pytest.approx(_reference_gain_db(cfg, freq), abs=0.2)


def test_sixty_hz_notch_and_harmonic_at_1000_hz() -> None:
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0, notch_harmonics=3)
    assert _steady_gain_db(cfg, 60.0) < -30.0
    assert _steady_gain_db(cfg, 180.0) < -30.0
    assert abs(_steady_gain_db(cfg, 90.0)) < 0.5
    # 450 Hz band edge below Nyquist (500 Hz): -3 dB there.
    assert _steady_gain_db(cfg, 450.0) == pytest.approx(-3.01, abs=0.2)


def test_envelope_of_a_sinusoid_is_its_mean_absolute_value() -> None:
    cfg = PreprocessConfig()
    t = np.arange(8000) / 2000.0
    amp = 3e-4
    x = amp * np.sin(2 * np.pi * 100.0 * t)[:, None]
    env = preprocess(x, cfg).envelope[6000:, 0]
    # mean |A sin| = 2A/pi; the 5 Hz low-pass leaves a small 200 Hz ripple.
    assert np.mean(env) == pytest.approx(2 * amp / np.pi, rel=0.01)
    assert np.ptp(env) < 0.01 * amp


@pytest.mark.parametrize(
    "kwargs",
    [
        {"fs": 800.0},  # 450 Hz edge >= Nyquist 400 Hz
        {"fs": 900.0},  # 450 Hz edge == Nyquist
        {"band_hz": (450.0, 20.0)},
        {"band_hz": (0.0, 450.0)},
        {"band_hz": (20.0, float("nan"))},
        {"fs": -1.0},
        {"fs": float("inf")},
        {"band_order": 0},
        {"notch_hz": 1200.0},
        {"notch_hz": 0.0},
        {"notch_harmonics": 0},
        {"notch_q": 0.0},
        {"envelope_hz": 1000.0},
        {"envelope_hz": -5.0},
        {"envelope_order": 0},
        {"unknown_field": 1},
    ],
)
def test_invalid_config_raises_signal_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(SignalError, match="invalid PreprocessConfig"):
        PreprocessConfig(**kwargs)  # type: ignore[arg-type]


def test_nyquist_error_message_names_the_edge() -> None:
    with pytest.raises(SignalError, match=r"450\.0 Hz must be below Nyquist 400\.0 Hz"):
        PreprocessConfig(fs=800.0)


def test_config_is_frozen() -> None:
    cfg = PreprocessConfig()
    with pytest.raises(ValueError, match="frozen"):
        cfg.fs = 1000.0  # type: ignore[misc]


def test_config_round_trips_and_validates_stored_copies() -> None:
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0, notch_harmonics=3, initial_state="steady")
    assert PreprocessConfig.model_validate(cfg.model_dump(mode="json")) == cfg
    assert PreprocessConfig.model_validate_json(cfg.model_dump_json()) == cfg
    with pytest.raises(SignalError, match="Nyquist"):
        PreprocessConfig.model_validate({"fs": 800.0})
    with pytest.raises(SignalError, match="invalid PreprocessConfig"):
        PreprocessConfig.model_validate_json('{"band_order": 0}')


def test_measured_gain_matches_design_response() -> None:
    cfg = PreprocessConfig(fs=1000.0, notch_hz=60.0, notch_harmonics=2)
    for f in (10.0, 30.0, 95.0, 300.0, 480.0):
        assert measured_gain_db(cfg, f) == pytest.approx(
            float(design_response_db(cfg, [f])[0]), abs=0.2
        )
    assert measured_gain_db(cfg, 120.0) < -60.0
    with pytest.raises(SignalError, match="freq must be in"):
        measured_gain_db(cfg, 500.0)
    with pytest.raises(SignalError, match="settle"):
        measured_gain_db(cfg, 100.0, seconds=1.0, settle=2.0)
