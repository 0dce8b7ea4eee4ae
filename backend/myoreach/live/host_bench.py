"""Benchmark of the host pipeline: per-stage latency and how many 2 kHz streams one process
keeps up with.

Every stream has its own :class:`~myoreach.live.host_pipeline.IntentPipeline` (filters,
windows, post-processing) sharing one classifier, as a host serving several stations would.
Chunks of 50 samples (25 ms, the classifier increment) are pushed round-robin through all
streams in one thread, as fast as possible; the real-time factor is data time × streams /
wall time, and the number of streams one core keeps up with is the single-stream real-time
factor (the work is linear in the number of streams).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from myoreach.live.host_pipeline import IntentModel, IntentPipeline

STAGES = ("received", "preprocessed", "windowed", "classified", "postprocessed")


@dataclass(frozen=True)
class StreamsResult:
    """One run with ``streams`` concurrent streams of ``seconds`` of EMG each."""

    streams: int
    seconds: float
    wall_s: float
    cpu_s: float
    stage_ms: dict[str, tuple[float, float]]

    @property
    def realtime_factor(self) -> float:
        """Data time / wall time (> 1: faster than real time)."""
        return self.streams * self.seconds / self.wall_s


def run_streams(
    model: IntentModel,
    emg: np.ndarray,
    streams: int,
    chunk: int = 50,
    on_chunk: Callable[[], None] | None = None,
) -> StreamsResult:
    """Push ``emg`` ``(n_samples, 11)`` through ``streams`` pipelines; time it."""
    pipes = [IntentPipeline({"*": model}) for _ in range(streams)]
    stamps: list[dict[str, float]] = []
    t0, c0 = time.perf_counter(), time.process_time()
    for start in range(0, emg.shape[0] - chunk + 1, chunk):
        block = emg[start : start + chunk]
        for pipe in pipes:
            for d in pipe.process(block, time.monotonic()):
                stamps.append(d.stamps)
        if on_chunk is not None:
            on_chunk()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stage_ms: dict[str, tuple[float, float]] = {}
    for a, b in itertools.pairwise(STAGES):
        v = np.array([(s[b] - s[a]) * 1e3 for s in stamps])
        stage_ms[f"{a}->{b}"] = (float(np.percentile(v, 50)), float(np.percentile(v, 99)))
    return StreamsResult(streams, emg.shape[0] / 2000.0, wall, cpu, stage_ms)
