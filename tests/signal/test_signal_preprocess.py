"""Offline and streaming preprocessing: equality over chunks, MVC, validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from myoreach.signal import (
    PreprocessConfig,
    SignalError,
    StreamingPreprocessor,
    design_cleaning,
    design_envelope,
    preprocess,
    sos_stream,
    validate_chunk,
)

N_CH = 11


@pytest.fixture(scope="module")
def raw() -> np.ndarray:
    """3 s of 11-channel noise plus 50 Hz mains at EMG amplitudes [V]."""
    rng = np.random.default_rng(42)
    t = np.arange(6000) / 2000.0
    x = 1e-4 * rng.standard_normal((t.size, N_CH)) + 5e-5 * np.sin(2 * np.pi * 50 * t)[:, None]
    return x.astype(np.float32)


def _stream(sp: StreamingPreprocessor, x: np.ndarray, sizes: list[int]) -> tuple[np.ndarray, ...]:
    filt, env, i = [], [], 0
    for n in sizes:
        out = sp.process(x[i : i + n])
        assert out.filtered.shape == out.envelope.shape == (min(n, len(x) - i), N_CH)
        filt.append(out.filtered)
        env.append(out.envelope)
        i += n
    assert i == len(x)
    return np.concatenate(filt), np.concatenate(env)


def _random_sizes(rng: np.random.Generator, total: int) -> list[int]:
    sizes: list[int] = [1, 1, 2, 1]
    while sum(sizes) < total:
        sizes.append(int(rng.choice([1, 3, 17, 50, 64, 450, 777])))
    sizes[-1] -= sum(sizes) - total
    if sizes[-1] == 0:
        sizes.pop()
    return sizes


def test_offline_equals_scipy_reference_chain(raw: np.ndarray) -> None:
    cfg = PreprocessConfig()
    x = raw.astype(np.float64)
    ref_f = sps.sosfilt(sps.butter(4, [20, 450], btype="band", fs=2000, output="sos"), x, axis=0)
    ref_f = sps.sosfilt(sps.tf2sos(*sps.iirnotch(50.0, 30.0, fs=2000)), ref_f, axis=0)
    ref_e = sps.sosfilt(sps.butter(2, 5.0, fs=2000, output="sos"), np.abs(ref_f), axis=0)
    out = preprocess(raw, cfg)
    np.testing.assert_allclose(out.filtered, ref_f, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out.envelope, ref_e, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out.rectified, np.abs(out.filtered))
    assert out.n_samples == 6000


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chunked_equals_whole(raw: np.ndarray, seed: int) -> None:
    cfg = PreprocessConfig(notch_harmonics=3)
    whole = preprocess(raw, cfg)
    sizes = _random_sizes(np.random.default_rng(seed), len(raw))
    filt, env = _stream(StreamingPreprocessor(cfg, N_CH), raw, sizes)
    scale = np.abs(whole.filtered).max()
    assert np.abs(filt - whole.filtered).max() <= 1e-9 * scale
    assert np.abs(env - whole.envelope).max() <= 1e-9 * np.abs(whole.envelope).max()


def test_chunks_of_one_sample_equal_whole(raw: np.ndarray) -> None:
    x = raw[:700]
    whole = preprocess(x)
    filt, env = _stream(StreamingPreprocessor(n_channels=N_CH), x, [1] * len(x))
    np.testing.assert_allclose(filt, whole.filtered, rtol=0, atol=1e-9 * 1e-4)
    np.testing.assert_allclose(env, whole.envelope, rtol=0, atol=1e-9 * 1e-4)


def test_public_sosfilt_fallback_equals_fast_kernel(
    raw: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert sos_stream.FAST_KERNEL  # the pinned scipy provides the compiled kernel
    sizes = _random_sizes(np.random.default_rng(7), len(raw))
    fast = _stream(StreamingPreprocessor(n_channels=N_CH), raw, sizes)
    monkeypatch.setattr(sos_stream, "_KERNEL", None)
    slow = _stream(StreamingPreprocessor(n_channels=N_CH), raw, sizes)
    np.testing.assert_allclose(slow[0], fast[0], rtol=0, atol=1e-18)
    np.testing.assert_allclose(slow[1], fast[1], rtol=0, atol=1e-18)


def test_reset_restarts_from_rest(raw: np.ndarray) -> None:
    sp = StreamingPreprocessor(n_channels=N_CH)
    first = sp.process(raw[:500])
    sp.process(raw[500:900])
    assert sp.n_seen == 900
    sp.reset()
    assert sp.n_seen == 0
    again = sp.process(raw[:500])
    np.testing.assert_array_equal(again.filtered, first.filtered)
    np.testing.assert_array_equal(again.envelope, first.envelope)


def test_mvc_divides_the_envelope_only(raw: np.ndarray) -> None:
    mvc = np.linspace(1e-4, 3e-4, N_CH)
    plain = preprocess(raw)
    norm = preprocess(raw, mvc=mvc)
    np.testing.assert_array_equal(norm.filtered, plain.filtered)
    np.testing.assert_allclose(norm.envelope, plain.envelope / mvc, rtol=1e-15)
    sp = StreamingPreprocessor(n_channels=N_CH, mvc=mvc)
    _, env = _stream(sp, raw, [1000] * 6)
    np.testing.assert_allclose(env, norm.envelope, rtol=1e-12, atol=1e-15)
    assert sp.mvc is not None
    np.testing.assert_array_equal(sp.mvc, mvc)


def test_filters_are_causal(raw: np.ndarray) -> None:
    """Changing a future sample never changes an earlier output."""
    x = raw.astype(np.float64)
    y = x.copy()
    y[3000:] += 1e-3
    a, b = preprocess(x), preprocess(y)
    np.testing.assert_array_equal(a.filtered[:3000], b.filtered[:3000])
    np.testing.assert_array_equal(a.envelope[:3000], b.envelope[:3000])
    assert not np.array_equal(a.filtered[3000:], b.filtered[3000:])


def test_design_functions_used_by_chain() -> None:
    sp = StreamingPreprocessor(PreprocessConfig(notch_hz=None), 2)
    np.testing.assert_array_equal(sp._clean.sos, design_cleaning(sp.cfg))
    np.testing.assert_array_equal(sp._env.sos, design_envelope(sp.cfg))


# --- validation -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("chunk", "message"),
    [
        (np.zeros((10, 10)), "10 channels, expected 11"),
        (np.zeros((0, 11)), "empty"),
        (np.zeros(11), r"must be \(n_samples, n_channels\)"),
        (np.zeros((2, 3, 11)), r"must be \(n_samples, n_channels\)"),
        (np.full((4, 11), np.nan), "NaN or inf"),
        (np.full((4, 11), np.inf), "NaN or inf"),
        (np.array([["a"] * 11]), "real numbers"),
        (np.ones((3, 11), dtype=complex), "real numbers"),
        (np.ones((3, 11), dtype=bool), "real numbers"),
        ([[1.0, 2.0], [3.0]], "not an array of numbers|real numbers"),
    ],
)
def test_bad_chunks_raise_and_leave_state_unchanged(
    raw: np.ndarray, chunk: object, message: str
) -> None:
    sp = StreamingPreprocessor(n_channels=N_CH)
    sp.process(raw[:300])
    with pytest.raises(SignalError, match=message):
        sp.process(chunk)  # type: ignore[arg-type]
    assert sp.n_seen == 300
    rest = sp.process(raw[300:600])
    np.testing.assert_allclose(rest.filtered, preprocess(raw[:600]).filtered[300:], atol=1e-18)


def test_nan_location_is_reported() -> None:
    x = np.zeros((5, 3))
    x[2, 1] = np.nan
    with pytest.raises(SignalError, match="sample 2, channel 1"):
        validate_chunk(x, 3)


def test_validate_chunk_returns_float64() -> None:
    out = validate_chunk(np.ones((2, 3), dtype=np.int16), 3)
    assert out.dtype == np.float64 and out.shape == (2, 3)


@pytest.mark.parametrize(
    "mvc", [np.ones(10), np.zeros(11), -np.ones(11), np.full(11, np.nan), np.ones((11, 1))]
)
def test_bad_mvc_raises(mvc: np.ndarray) -> None:
    with pytest.raises(SignalError, match="mvc"):
        StreamingPreprocessor(n_channels=N_CH, mvc=mvc)
    with pytest.raises(SignalError, match="mvc"):
        preprocess(np.zeros((5, N_CH)), mvc=mvc)


def test_bad_whole_array_raises() -> None:
    with pytest.raises(SignalError):
        preprocess(np.zeros(100))
    with pytest.raises(SignalError, match="empty"):
        preprocess(np.zeros((0, 4)))
    with pytest.raises(SignalError):
        StreamingPreprocessor(n_channels=0)


# --- initial state --------------------------------------------------------------------


def test_steady_initial_state_removes_the_dc_step_transient() -> None:
    offset = np.array([3e-2, -1e-2, 0.0])
    x = np.tile(offset, (2000, 1))
    rest = preprocess(x, PreprocessConfig(notch_harmonics=2))
    steady = preprocess(x, PreprocessConfig(notch_harmonics=2, initial_state="steady"))
    assert np.abs(rest.filtered[:, 0]).max() > 0.1 * 3e-2  # a step at t = 0 rings
    np.testing.assert_allclose(steady.filtered, 0.0, atol=1e-12 * 3e-2)
    # reference: scipy's steady state of the cascade, scaled by the first sample
    sos = design_cleaning(PreprocessConfig(notch_harmonics=2))
    ref, _ = sps.sosfilt(sos, x, axis=0, zi=sps.sosfilt_zi(sos)[:, :, None] * offset)
    np.testing.assert_array_equal(steady.filtered, ref)


@pytest.mark.parametrize("seed", [3, 4])
def test_steady_chunked_equals_whole(raw: np.ndarray, seed: int) -> None:
    cfg = PreprocessConfig(initial_state="steady")
    x = raw + np.float32(2e-2)
    whole = preprocess(x, cfg)
    sp = StreamingPreprocessor(cfg, N_CH)
    filt, env = _stream(sp, x, _random_sizes(np.random.default_rng(seed), len(x)))
    np.testing.assert_allclose(filt, whole.filtered, rtol=0, atol=1e-9 * 1e-4)
    np.testing.assert_allclose(env, whole.envelope, rtol=0, atol=1e-9 * 1e-4)
    sp.reset()  # after a reset the next first sample sets the state again
    again = sp.process(x[:100])
    np.testing.assert_allclose(again.filtered, whole.filtered[:100], rtol=0, atol=1e-15)


def test_bad_initial_state() -> None:
    with pytest.raises(SignalError, match="initial_state"):
        PreprocessConfig(initial_state="warm")  # type: ignore[arg-type]


def test_set_mvc_applies_from_the_next_chunk(raw: np.ndarray) -> None:
    mvc = np.full(N_CH, 2e-4)
    sp = StreamingPreprocessor(n_channels=N_CH)
    first = sp.process(raw[:1000])
    sp.set_mvc(mvc)
    second = sp.process(raw[1000:2000])
    whole = preprocess(raw[:2000])
    np.testing.assert_allclose(first.envelope, whole.envelope[:1000], atol=1e-18)
    np.testing.assert_allclose(second.envelope, whole.envelope[1000:] / mvc, rtol=1e-12)
    with pytest.raises(SignalError, match="mvc"):
        sp.set_mvc(np.zeros(N_CH))
    assert sp.mvc is not None and np.array_equal(sp.mvc, mvc)  # unchanged by the bad call
    sp.set_mvc(None)
    assert sp.mvc is None
