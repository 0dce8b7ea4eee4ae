"""Throughput of the signal chain (what ``myoreach bench signal`` prints).

Figures are multiples of real time (seconds of signal processed per second of wall time,
``time.perf_counter``), each beside a baseline measured in the same process. The process's
CPU time (``time.process_time``) is recorded too: on a shared machine wall time also counts
the time other processes held the core, CPU time does not.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

from myoreach.signal.config import PreprocessConfig
from myoreach.signal.features import extract_features
from myoreach.signal.filters import design_cleaning, design_envelope
from myoreach.signal.preprocess import StreamingPreprocessor, preprocess
from myoreach.signal.signal_features import extract_signal_features
from myoreach.signal.windows import WindowBuffer, sliding_windows


@dataclass(frozen=True)
class BenchResult:
    """One measured case.

    Attributes:
        name: what was measured.
        seconds_of_signal: duration of the processed signal [s].
        wall_seconds: wall time it took [s].
        cpu_seconds: CPU time of this process meanwhile [s].
        calls: how many units (chunks, windows, runs) were processed.
        unit: what one call is ("chunk", "window", "run").
        baseline: name of the baseline case this one is compared with, or None.
    """

    name: str
    seconds_of_signal: float
    wall_seconds: float
    cpu_seconds: float
    calls: int
    unit: str
    baseline: str | None = None

    @property
    def realtime_factor(self) -> float:
        """Seconds of signal per second of wall time."""
        return self.seconds_of_signal / self.wall_seconds

    @property
    def cpu_realtime_factor(self) -> float:
        """Seconds of signal per second of this process's CPU time."""
        return self.seconds_of_signal / max(self.cpu_seconds, 1e-9)

    @property
    def per_call_us(self) -> float:
        """Mean wall time per call [µs]."""
        return 1e6 * self.wall_seconds / max(self.calls, 1)


def synthetic_emg(
    seconds: float, n_channels: int, fs: float, seed: int = 0
) -> npt.NDArray[np.float64]:
    """(n_samples, n_channels) white noise at sEMG amplitude (100 µV) plus 50 Hz mains [V]."""
    rng = np.random.default_rng(seed)
    n = round(seconds * fs)
    t = np.arange(n) / fs
    mains = 2e-5 * np.sin(2 * np.pi * 50.0 * t)[:, None]
    return 1e-4 * rng.standard_normal((n, n_channels)) + mains


def _chunks(x: npt.NDArray[np.float64], size: int) -> Iterator[npt.NDArray[np.float64]]:
    for start in range(0, x.shape[0], size):
        yield x[start : start + size]


def _timed(fn: Callable[[], int]) -> tuple[float, float, int]:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    calls = fn()
    return time.perf_counter() - wall0, time.process_time() - cpu0, calls


def _naive_stream(
    cfg: PreprocessConfig, x: npt.NDArray[np.float64], size: int
) -> Callable[[], int]:
    """Baseline: the chain with the public ``scipy.signal.sosfilt(..., zi=...)`` per chunk."""
    sos_c, sos_e = design_cleaning(cfg), design_envelope(cfg)

    def run() -> int:
        zc = np.zeros((sos_c.shape[0], 2, x.shape[1]))
        ze = np.zeros((sos_e.shape[0], 2, x.shape[1]))
        calls = 0
        for chunk in _chunks(x, size):
            f, zc = sps.sosfilt(sos_c, chunk, axis=0, zi=zc)
            _, ze = sps.sosfilt(sos_e, np.abs(f), axis=0, zi=ze)
            calls += 1
        return calls

    return run


def _stream(cfg: PreprocessConfig, x: npt.NDArray[np.float64], size: int) -> Callable[[], int]:
    def run() -> int:
        sp = StreamingPreprocessor(cfg, x.shape[1])
        calls = 0
        for chunk in _chunks(x, size):
            sp.process(chunk)
            calls += 1
        return calls

    return run


def _live_features(
    cfg: PreprocessConfig, x: npt.NDArray[np.float64], size: int, length: int, increment: int
) -> Callable[[], int]:
    def run() -> int:
        sp = StreamingPreprocessor(cfg, x.shape[1])
        wb = WindowBuffer(x.shape[1], length, increment)
        calls = 0
        for chunk in _chunks(x, size):
            windows = wb.push(sp.process(chunk).filtered)
            if windows.shape[0]:
                extract_features(windows, "HTD")
            calls += 1
        return calls

    return run


def run_signal_benchmark(
    seconds: float = 60.0,
    n_channels: int = 11,
    fs: float = 2000.0,
    chunk_sizes: tuple[int, ...] = (50, 500),
    length: int = 450,
    increment: int = 50,
    progress: Callable[[str], None] | None = None,
) -> list[BenchResult]:
    """Measure the chain on ``seconds`` of synthetic ``n_channels`` sEMG at ``fs``.

    Args:
        seconds: signal duration per case [s].
        n_channels: channels.
        fs: sampling rate [Hz].
        chunk_sizes: streaming chunk sizes [samples].
        length: window length [samples].
        increment: window increment [samples].
        progress: called with each case's name before it runs.

    Returns:
        The measured cases, each with its baseline's name where it has one.
    """
    cfg = PreprocessConfig(fs=fs, band_hz=(20.0, min(450.0, 0.45 * fs)))
    x = synthetic_emg(seconds, n_channels, fs)
    results: list[BenchResult] = []

    def measure(name: str, fn: Callable[[], int], unit: str, baseline: str | None = None) -> None:
        if progress is not None:
            progress(name)
        fn()  # warm-up: first-touch memory, caches
        wall, cpu, calls = _timed(fn)
        results.append(BenchResult(name, seconds, wall, cpu, calls, unit, baseline))

    for size in chunk_sizes:
        base = f"scipy sosfilt(zi) per chunk, {size} samples"
        measure(base, _naive_stream(cfg, x, size), "chunk")
        measure(
            f"StreamingPreprocessor, {size}-sample chunks", _stream(cfg, x, size), "chunk", base
        )
    measure("preprocess() whole array", lambda: int(preprocess(x, cfg).n_samples > 0), "run")
    for size in chunk_sizes:
        measure(
            f"stream + WindowBuffer({length}, {increment}) + HTD, {size}-sample chunks",
            _live_features(cfg, x, size, length, increment),
            "chunk",
        )
    filtered = preprocess(x, cfg).filtered
    base = f"extract_features(sliding_windows({length}, {increment}), HTD)"
    measure(
        base,
        lambda: extract_features(sliding_windows(filtered, length, increment)).shape[0],
        "window",
    )
    measure(
        f"extract_signal_features(HTD, {length}, {increment})",
        lambda: extract_signal_features(filtered, "HTD", length, increment).shape[0],
        "window",
        base,
    )
    return results
