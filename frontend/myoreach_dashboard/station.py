"""What the dashboard shows of a station, and an in-process station for running without a relay.

:class:`StationView` is the dashboard's only view of the robot side: the latest
:class:`StationState` (handle position, joints, intent, class probabilities, the latest EMG
chunk, safety state) plus the commands the dashboard may send (intent, emergency stop, reset).
:class:`LocalStation` implements it in-process: the handle moves at a constant speed in the
direction of the intent, clipped to the workspace, and the UR5 joints follow by inverse
kinematics of :mod:`myoreach_sim`. In-process stations report no EMG of their own (an empty
chunk): the session runner fills in the virtual patient's.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import N_CHANNELS, N_CLASSES
from myoreach.tasks import DEFAULT_WORKSPACE, DIRECTIONS, WORKSPACE_CENTER, Workspace
from myoreach_sim.kinematics import HandleKinematics, IKError
from myoreach_sim.ur5_model import HANDLE_HEIGHT

SafetyState = Literal["ok", "paused", "emergency_stop"]

#: Handle orientation of the station: the handle hangs vertically (tool z axis down).
R_BASE_HANDLE: NDArray[np.float64] = np.diag([1.0, -1.0, -1.0])
_Q_SEED: NDArray[np.float64] = np.array(
    [-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0]
)


@dataclass(frozen=True)
class StationState:
    """A snapshot of the station.

    Attributes:
        t: station time [s].
        handle_xy: handle (cursor) position in the robot base frame [m], shape (2,).
        q: UR5 joint positions [rad], shape (6,).
        intent: applied intent class 0..8.
        probabilities: class probabilities of the last classification, shape (9,).
        emg: latest EMG chunk [V], shape (n_samples, 11).
        safety: ``ok``, ``paused`` (holding still) or ``emergency_stop`` (latched).
    """

    t: float
    handle_xy: NDArray[np.float64]
    q: NDArray[np.float64]
    intent: int
    probabilities: NDArray[np.float64]
    emg: NDArray[np.float32]
    safety: SafetyState


class StationView(Protocol):
    """The dashboard's interface to a station (in-process or behind the relay)."""

    def state(self) -> StationState:
        """The latest state."""
        ...

    def set_intent(self, intent: int, probabilities: NDArray[np.float64] | None = None) -> None:
        """Apply intent class 0..8 (with the classifier's probabilities, shape (9,))."""
        ...

    def step(self, dt: float) -> StationState:
        """Advance the station by ``dt`` [s] and return the new state."""
        ...

    def pause(self, paused: bool) -> None:
        """Hold still (``True``) or follow intents again."""
        ...

    def set_mode(self, mode: str) -> None:
        """Training mode for the next session: ``open-loop`` or ``closed-loop``."""
        ...

    def emergency_stop(self) -> None:
        """Latch the emergency stop: the arm stops and ignores intents until reset."""
        ...

    def reset(self, xy: NDArray[np.float64] | None = None) -> None:
        """Clear the emergency stop and move the handle to ``xy`` [m] (default: centre)."""
        ...


def one_hot_probabilities(intent: int, confidence: float = 0.9) -> NDArray[np.float64]:
    """Probabilities (9,) with ``confidence`` on ``intent`` and the rest spread evenly."""
    if not 0 <= intent < N_CLASSES:
        raise ValueError(f"intent must be a class 0..{N_CLASSES - 1}, got {intent}")
    p = np.full(N_CLASSES, (1.0 - confidence) / (N_CLASSES - 1))
    p[intent] = confidence
    return p


def intent_probabilities(
    intent: int, probabilities: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """Validated probabilities (9,) for a ``set_intent`` call: the given ones, or one-hot-ish
    on ``intent`` when ``None``.

    Raises:
        ValueError: ``intent`` is not a class 0..8, or the probabilities are not shaped (9,).
    """
    if not 0 <= intent < N_CLASSES:
        raise ValueError(f"intent must be a class 0..{N_CLASSES - 1}, got {intent}")
    p = one_hot_probabilities(intent) if probabilities is None else np.asarray(probabilities)
    if p.shape != (N_CLASSES,):
        raise ValueError(f"probabilities must have shape ({N_CLASSES},), got {p.shape}")
    return p.astype(np.float64)


class LocalStation:
    """In-process kinematic station (see module docstring). Thread-safe.

    Args:
        speed: handle speed while an intent 1..8 is applied [m/s].
        workspace: the handle is kept inside this rectangle.
    """

    def __init__(self, speed: float = 0.08, workspace: Workspace = DEFAULT_WORKSPACE) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0 m/s, got {speed}")
        self.speed = speed
        self.workspace = workspace
        self._kin = HandleKinematics()
        self._lock = threading.Lock()
        self._t = 0.0
        self._xy = np.array(WORKSPACE_CENTER, dtype=np.float64)
        self._q = self._ik(self._xy, _Q_SEED)
        self._intent = 0
        self._proba = one_hot_probabilities(0)
        self._chunk = np.zeros((0, N_CHANNELS), dtype=np.float32)
        self._estop = False
        self._paused = False

    def _ik(self, xy: NDArray[np.float64], q0: NDArray[np.float64]) -> NDArray[np.float64]:
        p = np.array([xy[0], xy[1], HANDLE_HEIGHT])
        try:
            return self._kin.inverse(p, R_BASE_HANDLE, q0, tol=1e-7, max_iter=50)
        except IKError:
            return q0

    def state(self) -> StationState:
        """The latest state."""
        with self._lock:
            safety: SafetyState = (
                "emergency_stop" if self._estop else "paused" if self._paused else "ok"
            )
            return StationState(
                t=self._t,
                handle_xy=self._xy.copy(),
                q=self._q.copy(),
                intent=self._intent,
                probabilities=self._proba.copy(),
                emg=self._chunk.copy(),
                safety=safety,
            )

    def set_intent(self, intent: int, probabilities: NDArray[np.float64] | None = None) -> None:
        """Apply intent class 0..8 (ignored while the emergency stop is latched)."""
        p = intent_probabilities(intent, probabilities)
        with self._lock:
            self._intent = 0 if self._estop else intent
            self._proba = p

    def set_mode(self, mode: str) -> None:
        """No effect: the kinematic station moves the same way in both modes."""
        if mode not in ("open-loop", "closed-loop"):
            raise ValueError(f"mode must be open-loop or closed-loop, got {mode!r}")

    def pause(self, paused: bool) -> None:
        """Hold the handle still (``True``) or let intents move it again."""
        with self._lock:
            self._paused = paused

    def step(self, dt: float) -> StationState:
        """Advance by ``dt`` [s]: move the handle and solve the joints."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        with self._lock:
            moving = not (self._estop or self._paused)
            intent = self._intent if moving else 0
            if intent:
                xy = self._xy + self.speed * dt * DIRECTIONS[intent]
                xy = np.clip(xy, self.workspace.lower, self.workspace.upper)
                self._q = self._ik(xy, self._q)
                self._xy = xy
            self._t += dt
        return self.state()

    def emergency_stop(self) -> None:
        """Latch the emergency stop: intent forced to rest, the handle no longer moves."""
        with self._lock:
            self._estop = True
            self._intent = 0

    def reset(self, xy: NDArray[np.float64] | None = None) -> None:
        """Clear the emergency stop and pause; put the handle at ``xy`` [m] (default centre)."""
        target = np.array(WORKSPACE_CENTER if xy is None else xy, dtype=np.float64)
        if target.shape != (2,) or not self.workspace.contains(target):
            raise ValueError(f"reset position must be a point in the workspace, got {xy}")
        with self._lock:
            self._estop = False
            self._paused = False
            self._intent = 0
            self._q = self._ik(target, self._q)
            self._xy = target
