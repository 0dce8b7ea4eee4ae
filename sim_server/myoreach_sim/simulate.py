"""Headless simulation of a training run with ideal intents (``myoreach simulate``).

The station starts with the handle at the path's start, an :class:`IdealIntentSource` sends an
intent every 25 ms of station time, the state is logged at 125 Hz. Results: the log arrays,
a CSV writer (``t,x,y,vx,vy,fx,fy,intent``) and a summary with the paper's metrics.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from myoreach.metrics import compute_metrics
from myoreach.tasks import DEFAULT_WORKSPACE, TaskPath, get_path
from myoreach_sim.controller import ControllerConfig, Mode
from myoreach_sim.ideal_intents import INTENT_PERIOD, IdealIntentSource
from myoreach_sim.state import STATE_HZ
from myoreach_sim.station import CONTROL_DT, RobotStation, StationConfig

STATE_PERIOD = 1.0 / STATE_HZ
"""Logging period [s] (125 Hz, the state publication rate; 4 control steps)."""
CSV_HEADER = ("t", "x", "y", "vx", "vy", "fx", "fy", "intent")
MIN_DURATION = 0.1
"""Shortest simulation [s] (the metrics need a few samples)."""


@dataclass(frozen=True)
class SimulationLog:
    """State log at 125 Hz.

    Attributes:
        t: time (n,) [s].
        xy: handle position (n, 2) [m].
        v_xy: handle velocity (n, 2) [m/s].
        f_xy: measured interaction force (n, 2) [N].
        intent: intent class (n,).
        protective_stops: number of protective stops that were triggered.
        limits: per sample, the safety limits that acted (n,) tuples.
        done_time: station time the ideal source reported the path finished [s], or None.
    """

    t: np.ndarray
    xy: np.ndarray
    v_xy: np.ndarray
    f_xy: np.ndarray
    intent: np.ndarray
    protective_stops: int
    limits: tuple[tuple[str, ...], ...]
    done_time: float | None = None

    def motion_samples(self, settle: float = 0.5) -> slice:
        """Samples of the movement: up to ``settle`` [s] after the path was done, or all."""
        if self.done_time is None:
            return slice(None)
        return slice(0, int(np.searchsorted(self.t, self.done_time + settle, side="right")))


def run_simulation(
    mode: Mode,
    path: TaskPath,
    duration: float,
    seed: int = 0,
    stop_intents_at: float | None = None,
    controller: ControllerConfig | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimulationLog:
    """Simulate ``duration`` [s] of training along ``path`` with ideal intents.

    Args:
        mode: open loop (isometric) or closed loop (isotonic, simulated hand).
        path: the task path; the handle starts at its first point.
        duration: simulated time [s].
        seed: seed of the F/T noise.
        stop_intents_at: station time [s] after which no more intents are sent.
        controller: controller settings (default: the paper's).
        progress: called with the simulated time [s] about every 0.5 s.

    Raises:
        ValueError: duration below :data:`MIN_DURATION` or non-finite, or a bad
            ``stop_intents_at``.
    """
    if not (math.isfinite(duration) and duration >= MIN_DURATION):
        raise ValueError(f"duration must be at least {MIN_DURATION} s, got {duration}")
    if stop_intents_at is not None and not (
        math.isfinite(stop_intents_at) and stop_intents_at >= 0.0
    ):
        raise ValueError(f"stop_intents_at must be >= 0 s, got {stop_intents_at}")
    start = path.start
    station = RobotStation(
        StationConfig(
            mode=mode,
            controller=controller or ControllerConfig(),
            start_xy=(float(start[0]), float(start[1])),
            seed=seed,
        )
    )
    source = _Source(IdealIntentSource(path), stop_intents_at)
    n_log = round(duration / STATE_PERIOD) + 1
    steps_per_log = round(STATE_PERIOD / CONTROL_DT)
    steps_per_intent = INTENT_PERIOD / CONTROL_DT  # 12.5: intents on the 2 ms grid
    t = np.empty(n_log)
    xy = np.empty((n_log, 2))
    v_xy = np.empty((n_log, 2))
    f_xy = np.empty((n_log, 2))
    intent = np.empty(n_log, dtype=np.int64)
    limits: list[tuple[str, ...]] = []
    stops = 0
    was_stopped = False
    next_intent_step = 0.0
    step = 0
    for i in range(n_log):
        if i > 0:
            for _ in range(steps_per_log):
                if step >= next_intent_step:
                    source.send(station)
                    next_intent_step += steps_per_intent
                station.step()
                step += 1
                if station.protective_stop and not was_stopped:
                    stops += 1
                was_stopped = station.protective_stop
        elif step >= next_intent_step:
            source.send(station)
            next_intent_step += steps_per_intent
        s = station.state()
        t[i] = s.t
        xy[i] = s.position[:2]
        v_xy[i] = s.velocity[:2]
        f_xy[i] = s.ft_force[:2]
        intent[i] = s.intent
        limits.append(s.limits)
        if progress is not None and i % 62 == 0:
            progress(s.t)
    return SimulationLog(t, xy, v_xy, f_xy, intent, stops, tuple(limits), source.done_time)


class _Source:
    """Sends the ideal intent (and the hand's direction) to the station until told to stop."""

    def __init__(self, ideal: IdealIntentSource, stop_at: float | None) -> None:
        self.ideal = ideal
        self.stop_at = stop_at
        self.done_time: float | None = None

    def send(self, station: RobotStation) -> None:
        if self.stop_at is not None and station.t >= self.stop_at:
            station.set_patient_direction(np.zeros(2))
            return
        decision = self.ideal(station.position[:2])
        if decision.done and self.done_time is None:
            self.done_time = station.t
        station.submit_intent(decision.cls, station.t)
        if station.config.mode is Mode.CLOSED_LOOP:
            station.set_patient_direction(decision.direction)


def write_csv(log: SimulationLog, out: Path) -> None:
    """Write the log as CSV with header ``t,x,y,vx,vy,fx,fy,intent`` (SI units)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_HEADER)
        for k in range(log.t.size):
            writer.writerow(
                [
                    f"{log.t[k]:.4f}",
                    f"{log.xy[k, 0]:.6f}",
                    f"{log.xy[k, 1]:.6f}",
                    f"{log.v_xy[k, 0]:.6f}",
                    f"{log.v_xy[k, 1]:.6f}",
                    f"{log.f_xy[k, 0]:.4f}",
                    f"{log.f_xy[k, 1]:.4f}",
                    int(log.intent[k]),
                ]
            )


def summarize(log: SimulationLog, path: TaskPath) -> dict[str, Any]:
    """Metrics of the run: the paper's λs, λd, λl plus safety figures.

    ``smoothness``, ``range_deviation``, ``normalized_path_length`` come from
    ``myoreach.metrics.compute_metrics`` over the movement (start until 0.5 s after the path
    was completed, or the whole run if it was not); ``max_tcp_speed`` [m/s] is the largest
    planar speed, ``workspace_violations`` the number of samples outside the workspace box,
    both over the whole run. Undefined metrics (a run that never moves) are None.
    """
    motion = log.motion_samples()
    metrics = compute_metrics(log.t[motion], log.xy[motion], path).as_dict()
    inside = DEFAULT_WORKSPACE.contains_points(log.xy)
    return {
        "smoothness": metrics["smoothness"],
        "range_deviation": metrics["range_deviation"],
        "normalized_path_length": metrics["normalized_path_length"],
        "max_tcp_speed": float(np.max(np.linalg.norm(log.v_xy, axis=1))),
        "workspace_violations": int(np.count_nonzero(~inside)),
        "protective_stops": int(log.protective_stops),
        "path_completed": log.done_time is not None,
        "completion_time": log.done_time,
        "rms_distance": metrics["rms_distance"],
        "max_distance": metrics["max_distance"],
    }


def simulate_path(
    mode: Mode,
    path_name: str,
    duration: float,
    seed: int = 0,
    stop_intents_at: float | None = None,
) -> tuple[SimulationLog, dict[str, Any]]:
    """Run :func:`run_simulation` on the named path and :func:`summarize` it."""
    path = get_path(path_name)
    log = run_simulation(Mode(mode), path, duration, seed, stop_intents_at)
    return log, summarize(log, path)
