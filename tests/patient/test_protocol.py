"""The isometric protocol: cue timing, labels, force levels, files, MVC trials, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.effort import EffortStyle, cued_force
from myoreach.patient.emg_synth import SynthesisError
from myoreach.patient.protocol import (
    PHASE_SEQUENCE,
    ProtocolSynthesizer,
    cue_labels,
    synth_protocol,
)
from myoreach.recording import load_recording
from myoreach.tasks import DIRECTIONS

FS = 2000.0


def test_paper_sequence_and_labels() -> None:
    assert PHASE_SEQUENCE == (0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0)
    lab = cue_labels(PHASE_SEQUENCE, 5.0, FS)
    assert lab.dtype == np.int8 and lab.size == 85 * 2000
    assert lab[0] == 0 and lab[5 * 2000] == 1 and lab[15 * 2000] == 2 and lab[-1] == 0


def test_cued_force_lags_the_cue_ramps_and_points_the_cued_way() -> None:
    rng = np.random.default_rng(0)
    fs = 200.0
    style = EffortStyle(wrong_direction_p=0.0)
    f = cued_force((0, 3, 0), 2.0, 20.0, rng, style, fs)
    mag = np.hypot(f[:, 0], f[:, 1])
    assert np.all(mag[: int(2.1 * fs)] == 0.0)  # reaction time > 0.1 s after the cue at 2 s
    hold = slice(int(3.0 * fs), int(4.0 * fs))
    assert 14.0 < mag[hold].mean() < 26.0
    cos = (f[hold] @ DIRECTIONS[3]) / mag[hold]
    assert np.all(cos > np.cos(np.deg2rad(35)))  # toward +x = class 3
    assert mag[int(4.05 * fs)] > 1.0  # still pushing just after the cue went back to rest
    assert np.all(mag[int(5.5 * fs) :] == 0.0)


@pytest.fixture(scope="module")
def synth(grid: ActivationGrid) -> ProtocolSynthesizer:
    return ProtocolSynthesizer(subject=3, seed=11, grid=grid)


def _phase_rms(rec_emg: np.ndarray, labels: np.ndarray, cls: int) -> np.ndarray:
    """RMS per channel over the second half of each phase cued ``cls`` (past the ramps)."""
    x = rec_emg.astype(np.float64)
    idx = np.flatnonzero(labels == cls)
    sel = idx[(idx - idx[0]) % 4000 >= 1000]
    return np.sqrt(np.mean(x[sel] ** 2, axis=0))


def test_contraction_rms_rises_with_force_level(synth: ProtocolSynthesizer) -> None:
    classes = (0, 1, 0, 5, 0)
    rms = []
    for level in (5.0, 15.0, 25.0):
        rec = synth.isometric(level, "M", 1, classes=classes, phase_duration=2.0)
        assert rec.emg.shape == (10 * 2000, 11) and rec.emg.dtype == np.float32
        assert rec.force_level == level and rec.region == "M"
        rms.append(
            _phase_rms(rec.emg, rec.label, 1).sum() + _phase_rms(rec.emg, rec.label, 5).sum()
        )
    assert rms[0] < rms[1] < rms[2]


def test_rest_is_near_the_noise_floor(synth: ProtocolSynthesizer) -> None:
    rec = synth.isometric(20.0, "R", 2, classes=(0, 3, 0), phase_duration=2.0)
    sess = synth.session(2).session
    floor = np.sqrt(sess.noise_rms**2 + sess.mains_amp**2 * 1.09 / 2)
    first_rest = rec.emg[: int(1.5 * FS)].astype(np.float64)
    rest_rms = np.sqrt(np.mean(first_rest**2, axis=0))
    assert np.median(rest_rms / floor) < 2.0
    active = _phase_rms(rec.emg, rec.label, 3)
    assert active.max() > 5 * rest_rms.max()


def test_date_groups_differ_by_sensor_gains(synth: ProtocolSynthesizer) -> None:
    g1 = synth.session(1).session.gain
    g4 = synth.session(4).session.gain
    assert not np.allclose(g1, g4)


def test_synth_protocol_writes_recordings_and_mvc_trials(
    tmp_path: Path, grid: ActivationGrid
) -> None:
    paths = synth_protocol(tmp_path, 2, dates=[3], levels=[10.0], regions=["L"], seed=1, grid=grid)
    main = tmp_path / "S02_D3_L_10N.npz"
    assert paths[0] == main and len(paths) == 1 + 11
    rec = load_recording(main)
    assert rec.n_samples == 85 * 2000 and rec.fs == 2000.0
    assert rec.channel_names == CHANNEL_NAMES
    assert (rec.subject, rec.date_group, rec.region, rec.force_level) == (2, 3, "L", 10.0)
    np.testing.assert_array_equal(rec.label, cue_labels(PHASE_SEQUENCE, 5.0, 2000.0))
    rms = np.array(
        [
            np.sqrt(np.mean(load_recording(tmp_path / "mvc" / f"S02_D3_mvc_{m}.npz").emg ** 2.0, 0))
            for m in CHANNEL_NAMES
        ]
    )  # (trial, channel)
    # each channel peaks in its own muscle's MVC trial (what calibration relies on) ...
    np.testing.assert_array_equal(np.argmax(rms, axis=0), np.arange(11))
    # ... well above the 10 N contractions
    ten_n = np.sqrt(np.mean(rec.emg.astype(np.float64) ** 2, axis=0))
    assert np.all(np.diag(rms) > 1.5 * ten_n)


def test_bad_protocol_arguments_write_nothing(tmp_path: Path, grid: ActivationGrid) -> None:
    out = tmp_path / "x"
    with pytest.raises(SynthesisError):
        synth_protocol(out, 1, regions=["Q"], grid=grid)
    with pytest.raises(SynthesisError):
        synth_protocol(out, 1, levels=[-5.0], grid=grid)
    with pytest.raises(SynthesisError):
        synth_protocol(out, 1, dates=[0], grid=grid)
    assert not out.exists()


def test_mvc_trial_holds_the_papers_five_repetitions(synth: ProtocolSynthesizer) -> None:
    from scipy.signal import butter, sosfiltfilt

    rec = synth.mvc("middle_deltoid", 2, repetitions=5, hold_s=None)
    # 5 x (1 s rest + 0.5 s rise + 3-5 s hold + 0.5 s fall + 1 s rest) = 30-40 s
    assert 30.0 * FS <= rec.n_samples <= 40.0 * FS
    assert np.all(rec.label == 0) and rec.force_level == 0.0
    ch = CHANNEL_NAMES.index("middle_deltoid")
    x = rec.emg[:, ch].astype(np.float64)
    env = sosfiltfilt(butter(2, 2.0, fs=FS, output="sos"), np.abs(x - x.mean()))
    on = env > 0.5 * env.max()
    starts = np.flatnonzero(on[1:] & ~on[:-1])
    stops = np.flatnonzero(~on[1:] & on[:-1])
    assert starts.size == stops.size == 5  # five separate contractions
    held = (stops - starts) / FS
    assert np.all((held > 2.8) & (held < 5.6))  # each held 3-5 s (plus half the ramps)
    with pytest.raises(SynthesisError):
        synth.mvc("middle_deltoid", 2, repetitions=0)
    # the default is the dashboard's single 6 s calibration trial
    assert synth.mvc("middle_deltoid", 3).n_samples == round(6.0 * FS)
