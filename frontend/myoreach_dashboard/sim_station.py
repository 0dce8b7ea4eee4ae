"""The dashboard's station on the robot side's real code: :class:`myoreach_sim.RobotStation`.

:class:`SimStation` gives the :class:`~myoreach_dashboard.station.StationView` interface over
the sim server's station (the paper's force controller at 500 Hz, safety limits, MuJoCo UR5),
run in-process: ``step(dt)`` advances it by ``dt`` in 2 ms control periods; every applied
intent is submitted with the current station time as its stamp, so the station's own
staleness rule stops the arm when the dashboard stops sending. In closed loop the simulated
hand pushes in the intent's direction. The station has no EMG of its own (an empty chunk):
the session runner fills in the virtual patient's.
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import N_CHANNELS
from myoreach.tasks import DIRECTIONS, WORKSPACE_CENTER
from myoreach_dashboard.station import (
    SafetyState,
    StationState,
    intent_probabilities,
    one_hot_probabilities,
)
from myoreach_sim.controller import Mode
from myoreach_sim.station import RobotStation, StationConfig


class SimStation:
    """In-process :class:`RobotStation` behind the dashboard's station interface. Thread-safe.

    Args:
        mode: ``"open-loop"`` or ``"closed-loop"`` (changeable with :meth:`set_mode`).
        seed: seed of the F/T noise.
    """

    def __init__(self, mode: str = "open-loop", seed: int = 0) -> None:
        self._seed = seed
        self._lock = threading.Lock()
        self._robot = RobotStation(StationConfig(mode=Mode(mode), seed=seed))
        self._intent = 0
        self._proba = one_hot_probabilities(0)
        self._chunk = np.zeros((0, N_CHANNELS), dtype=np.float32)
        self._paused = False
        self._target_t = 0.0  # accumulated requested time, so 1/60 s steps do not drift

    @property
    def mode(self) -> str:
        """The station's training mode."""
        return self._robot.config.mode.value

    def set_mode(self, mode: str) -> None:
        """Rebuild the station in ``mode`` (a new MuJoCo model) when it differs."""
        with self._lock:
            if Mode(mode) is not self._robot.config.mode:
                self._robot = RobotStation(StationConfig(mode=Mode(mode), seed=self._seed))
                self._target_t = 0.0

    def state(self) -> StationState:
        """The latest state."""
        with self._lock:
            s = self._robot.state()
            safety: SafetyState = (
                "emergency_stop"
                if s.estop or s.protective_stop
                else "paused"
                if self._paused
                else "ok"
            )
            return StationState(
                t=s.t,
                handle_xy=np.array(s.position[:2]),
                q=np.array(s.q),
                intent=s.intent,
                probabilities=self._proba.copy(),
                emg=self._chunk.copy(),
                safety=safety,
            )

    def set_intent(self, intent: int, probabilities: NDArray[np.float64] | None = None) -> None:
        """Apply intent class 0..8 from now on (ignored by the station while stopped)."""
        p = intent_probabilities(intent, probabilities)
        with self._lock:
            self._intent = intent
            self._proba = p

    def pause(self, paused: bool) -> None:
        """Hold still (rest intent) while paused."""
        with self._lock:
            self._paused = paused

    def step(self, dt: float) -> StationState:
        """Advance by ``dt`` [s] (whole 2 ms control periods), submitting the current intent."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        with self._lock:
            r = self._robot
            intent = 0 if self._paused else self._intent
            r.submit_intent(intent, r.t)
            r.set_patient_direction(DIRECTIONS[intent])
            self._target_t += dt
            r.step_until(self._target_t)
        return self.state()

    def emergency_stop(self) -> None:
        """Latch the station's emergency stop (it decelerates to rest)."""
        with self._lock:
            self._robot.estop()
            self._intent = 0

    def reset(self, xy: NDArray[np.float64] | None = None) -> None:
        """Start over with the arm at rest at ``xy`` [m] (default centre); clears the stops."""
        start = np.array(WORKSPACE_CENTER if xy is None else xy, dtype=np.float64)
        with self._lock:
            self._robot.reset((float(start[0]), float(start[1])))
            self._robot.reset_estop()
            self._target_t = 0.0
            self._intent = 0
            self._paused = False
