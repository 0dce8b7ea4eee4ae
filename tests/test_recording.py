from pathlib import Path

import numpy as np
import pytest

from myoreach.channels import CHANNEL_NAMES
from myoreach.recording import Recording, RecordingError, load_recording, save_recording


def test_round_trip(tmp_path: Path):
    rng = np.random.default_rng(0)
    emg = rng.normal(0, 1e-4, (1000, 11)).astype(np.float32)
    label = (np.arange(1000) // 100 % 9).astype(np.int8)
    rec = Recording(emg=emg, label=label, force_level=15.0, region="L", date_group=3, subject=2)
    save_recording(tmp_path / "r.npz", rec)
    back = load_recording(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.emg, emg)
    np.testing.assert_array_equal(back.label, label)
    assert (back.force_level, back.region, back.date_group, back.subject) == (15.0, "L", 3, 2)
    assert back.channel_names == CHANNEL_NAMES
    assert back.duration == pytest.approx(0.5)


def test_rejects_nan_and_shape_mismatch():
    emg = np.zeros((10, 11), np.float32)
    emg[3, 2] = np.nan
    with pytest.raises(RecordingError, match="NaN"):
        Recording(emg=emg, label=np.zeros(10, np.int8))
    with pytest.raises(RecordingError, match="channels"):
        Recording(emg=np.zeros((10, 5), np.float32), label=np.zeros(10, np.int8))


def test_missing_field_is_clear_error(tmp_path: Path):
    np.savez(tmp_path / "bad.npz", emg=np.zeros((3, 11), np.float32))
    with pytest.raises(RecordingError, match="missing field"):
        load_recording(tmp_path / "bad.npz")
