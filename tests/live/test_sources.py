"""EMG sources: chunk validation, file replay, LSL end to end via ``myoreach replay --lsl``."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from myoreach.live.emg_source import ChunkError, EmgSource, validate_chunk
from myoreach.live.replay_source import ReplaySource
from myoreach.recording import Recording, save_recording

MYOREACH = str(Path(sys.executable).parent / "myoreach")


def make_recording(n: int = 3000, seed: int = 0, fs: float = 2000.0, ch: int = 11) -> Recording:
    rng = np.random.default_rng(seed)
    names = tuple(f"c{i}" for i in range(ch))
    return Recording(
        emg=rng.normal(0.0, 1e-4, size=(n, ch)).astype(np.float32),
        label=np.zeros(n, np.int8),
        fs=fs,
        channel_names=names,
    )


def test_validate_accepts_and_converts():
    out = validate_chunk(np.ones((5, 11), dtype=np.float64), 2000.0)
    assert out.dtype == np.float32 and out.flags.c_contiguous and out.shape == (5, 11)


@pytest.mark.parametrize(
    ("samples", "fs", "match"),
    [
        (np.ones((5, 8)), 2000.0, "8 channels, expected 11"),
        (np.ones(11), 2000.0, "must be"),
        (np.ones((5, 11)), 1000.0, "1000.0 Hz, expected 2000.0 Hz"),
        (np.where(np.eye(5, 11) > 0, np.nan, 0.0), 2000.0,
         r"NaN or inf \(first at sample 0, channel 0\)"),
        (np.full((2, 11), np.inf), 2000.0, "NaN or inf"),
        (np.zeros((0, 11)), 2000.0, "empty"),
        (np.full((2, 11), 1e39), 2000.0, "beyond float32's range"),
        (np.full((2, 11), "a"), 2000.0, "real numbers"),
    ],
)
def test_validate_refuses(samples, fs, match):
    with pytest.raises(ChunkError, match=match):
        validate_chunk(samples, fs)


def test_replay_chunks_reassemble_the_recording():
    rec = make_recording(1234)
    src = ReplaySource(rec)
    assert isinstance(src, EmgSource)
    chunks = []
    while (c := src.read(100)) is not None:
        chunks.append(c)
    assert src.exhausted
    assert [c.first_index for c in chunks] == list(range(0, 1234, 100))
    assert chunks[-1].n_samples == 34
    assert chunks[3].t_first == pytest.approx(300 / 2000.0)
    np.testing.assert_array_equal(np.concatenate([c.samples for c in chunks]), rec.emg)


def test_replay_refuses_wrong_recording(tmp_path):
    with pytest.raises(ChunkError, match="8 channels"):
        ReplaySource(make_recording(100, ch=8))
    with pytest.raises(ChunkError, match=r"1000\.0 Hz"):
        ReplaySource(make_recording(100, fs=1000.0))
    path = tmp_path / "r.npz"
    save_recording(path, make_recording(200))
    assert ReplaySource(path).n_samples == 200


def test_replay_cli_refuses_bad_file(tmp_path):
    path = tmp_path / "eight.npz"
    save_recording(path, make_recording(100, ch=8))
    r = subprocess.run(
        [MYOREACH, "replay", "--lsl", str(path)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert "8 channels, expected 11" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_lsl_replay_end_to_end(tmp_path):
    """``myoreach replay --lsl FILE`` in its own process; LslSource here gets every sample."""
    from myoreach.live.lsl import LslSource, use_local_lsl

    rec = make_recording(4000, seed=3)
    path = tmp_path / "rec.npz"
    save_recording(path, rec)
    cfg = use_local_lsl(tmp_path / "lsl_api.cfg")
    stream = f"test-{time.monotonic_ns()}"
    env = {
        "MYOREACH_DATA_DIR": str(tmp_path),
        "MYOREACH_LSL_CONFIG": str(cfg),
        "PATH": "/usr/bin:/bin",
        "HOME": str(tmp_path),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "myoreach.live",
            "replay",
            "--lsl",
            str(path),
            "--name",
            stream,
            "--no-realtime",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        src = LslSource(stream, resolve_timeout=20.0)
        got = []
        deadline = time.monotonic() + 30
        while not src.exhausted and time.monotonic() < deadline:
            c = src.read(500, 0.5)
            if c is not None:
                got.append(c)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "sent 4000 samples" in out
    x = np.concatenate([c.samples for c in got])
    np.testing.assert_array_equal(x, rec.emg)
    assert [c.first_index for c in got] == list(np.cumsum([0] + [c.n_samples for c in got])[:-1])
    assert src.fs == 2000.0


def test_lsl_source_refuses_wrong_stream(tmp_path):
    from myoreach.live.lsl import LslError, LslOutlet, LslSource, use_local_lsl

    use_local_lsl(tmp_path / "lsl_api.cfg")
    tag = time.monotonic_ns()
    eight = LslOutlet(name=f"eight-{tag}", fs=2000.0, n_channels=8, source_id=f"e{tag}")
    slow = LslOutlet(name=f"slow-{tag}", fs=1000.0, n_channels=11, source_id=f"s{tag}")
    try:
        with pytest.raises(ChunkError, match="8 channels, expected 11"):
            LslSource(f"eight-{tag}", resolve_timeout=10.0)
        with pytest.raises(ChunkError, match=r"1000\.0 Hz, expected 2000\.0 Hz"):
            LslSource(f"slow-{tag}", resolve_timeout=10.0)
        with pytest.raises(LslError, match="no LSL stream"):
            LslSource(f"absent-{tag}", resolve_timeout=0.3)
    finally:
        eight.close()
        slow.close()


def _unit_outlet(name: str, unit: str | None):  # type: ignore[no-untyped-def]
    """An 11-channel 2 kHz float32 outlet in this process whose channels declare ``unit``."""
    import pylsl

    info = pylsl.StreamInfo(name, "EMG", 11, 2000.0, pylsl.cf_float32, f"{name}-id")
    if unit is not None:
        channels = info.desc().append_child("channels")
        for _ in range(11):
            channels.append_child("channel").append_child_value("unit", unit)
    return pylsl.StreamOutlet(info)


def test_lsl_source_scales_to_volts(tmp_path):
    """A stream in millivolts comes out in volts; one without a unit needs it stated."""
    from myoreach.live.lsl import LslSource, use_local_lsl

    use_local_lsl(tmp_path / "lsl_api.cfg")
    tag = time.monotonic_ns()
    outlet = _unit_outlet(f"mv-{tag}", "mV")
    bare = _unit_outlet(f"bare-{tag}", None)
    try:
        src = LslSource(f"mv-{tag}", resolve_timeout=10.0)
        assert (src.check.unit, src.scale) == ("mV", 1e-3)
        assert outlet.wait_for_consumers(10.0)
        x = np.random.default_rng(1).normal(0.0, 0.05, (400, 11)).astype(np.float32)  # mV
        outlet.push_chunk(x)
        got = []
        deadline = time.monotonic() + 30
        while sum(c.n_samples for c in got) < 400 and time.monotonic() < deadline:
            c = src.read(500, 0.5)
            if c is not None:
                got.append(c)
        assert src.samples_read == 400
        np.testing.assert_allclose(np.concatenate([c.samples for c in got]), x * 1e-3,
                                   rtol=1e-6)  # fmt: skip
        src.close()
        with pytest.raises(ChunkError, match=f"'bare-{tag}' declares no channel unit"):
            LslSource(f"bare-{tag}", resolve_timeout=10.0)
        stated = LslSource(f"bare-{tag}", resolve_timeout=10.0, unit="uV")
        assert stated.scale == 1e-6 and stated.check.unit_stated
        stated.close()
    finally:
        del outlet, bare
