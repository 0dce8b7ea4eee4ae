"""``myoreach bench sim``: real-time factor of the station and the controller's step time.

Everything is measured in one process on one thread: the physics step alone (the baseline),
the controller step (sensing, controller, safety, inverse Jacobian) and the full station step,
while the ideal intent source drives the arm along a path.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from myoreach.tasks import get_path
from myoreach_sim.controller import Mode
from myoreach_sim.ideal_intents import IdealIntentSource
from myoreach_sim.station import CONTROL_DT, RobotStation, StationConfig


@dataclass(frozen=True)
class SimBenchmark:
    """Measured figures of one benchmark run."""

    mode: str
    simulated: float
    """Simulated time [s]."""
    real_time_factor: float
    """Simulated / wall time of the full loop (intents, controller, physics)."""
    cpu_time_factor: float
    """Simulated / CPU time of this process for the same loop (insensitive to other load)."""
    physics_only_factor: float
    """Same for ``mj_step`` alone on the same model (baseline)."""
    control_median_us: float
    """Median controller step time [us]."""
    control_p99_us: float
    """99th percentile controller step time [us]."""
    step_median_us: float
    """Median full station step time (controller + physics) [us]."""


def bench_station(mode: Mode, seconds: float = 10.0, path_name: str = "circle") -> SimBenchmark:
    """Drive the station along ``path_name`` for ``seconds`` of simulated time and time it."""
    path = get_path(path_name)
    start = path.start
    station = RobotStation(StationConfig(mode=mode, start_xy=(float(start[0]), float(start[1]))))
    source = IdealIntentSource(path)
    n = round(seconds / CONTROL_DT)
    control = np.empty(n)
    full = np.empty(n)
    perf = time.perf_counter
    cpu_begin = time.process_time()
    t_begin = perf()
    for k in range(n):
        t0 = perf()
        if k % 25 in (0, 13):  # every 25 ms on the 2 ms grid (12/13 steps)
            decision = source(station.position[:2])
            station.submit_intent(decision.cls, station.t)
            station.set_patient_direction(decision.direction)
        t1 = perf()
        station.control()
        t2 = perf()
        station.physics()
        t3 = perf()
        control[k] = t2 - t1
        full[k] = t3 - t0
    wall = perf() - t_begin
    cpu = time.process_time() - cpu_begin
    # Baseline: physics only, same model and state.
    data = mujoco.MjData(station.model)
    data.qpos[:] = station.data.qpos
    data.act[:] = station.data.act
    t0 = perf()
    for _ in range(n):
        mujoco.mj_step(station.model, data)
    physics = perf() - t0
    return SimBenchmark(
        mode=mode.value,
        simulated=n * CONTROL_DT,
        real_time_factor=n * CONTROL_DT / wall,
        cpu_time_factor=n * CONTROL_DT / cpu,
        physics_only_factor=n * CONTROL_DT / physics,
        control_median_us=float(np.median(control) * 1e6),
        control_p99_us=float(np.percentile(control, 99) * 1e6),
        step_median_us=float(np.median(full) * 1e6),
    )
