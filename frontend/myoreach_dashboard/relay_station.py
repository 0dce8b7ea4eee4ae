"""The dashboard's view of the live station, and its commands, over the relay.

:class:`RelayStation` is a relay peer of role ``dashboard`` running in its own thread (an
asyncio loop holding one :class:`myoreach.live.peer.Peer`). It keeps what the station
reports: the latest ``robot.state`` (handle xy, joints q, mode, stops, pause, pass), the
latest ``intent`` (host classifier probabilities), the latest ``emg`` chunk, the session
service's :class:`~myoreach.protocol.SessionState` and stored pass results, the host's
status, refusals and data gaps, and who is connected (presence). It turns the dashboard's
commands into messages, all on that one link (so they reach the station in the order
they were given):

- ``start_session(...)``, ``stop_session``, ``pause`` / ``resume``: the station's session
  service runs the session (passes, their ends, storing them);
- ``emergency_stop``: an ``estop``, handed to the link's loop at once (no lock, no network
  round trip); shown at once, and until the robot reports it. A robot's protective stop is
  shown as an emergency stop too. Only ``reset_estop`` (or the API's reset) clears it, and
  it moves nothing;
- ``move_to(xy)``: the robot brings the handle there (a separate, deliberate motion);
- ``set_intent(k)`` / ``set_manual(k, effort)``: a ``manual_input`` for the virtual patient
  ("be the patient"): its muscles push toward ``k``, its EMG goes through the host's
  classifiers to the robot. The dashboard never commands the robot's motion directly;
  ``release_manual()`` gives the patient its own behaviour back (path following);
- ``request_mvc(muscle, k)``: a ``manual_input`` asking the patient for the MVC of one muscle
  (calibration wizard); ``emg_recorder()`` opens a lossless capture of every EMG sample
  (:class:`~myoreach_dashboard.relay_emg.RelayEmgRecorder`) for the wizard's recordings.

The station runs in real time on the robot process: ``step(dt)`` does not advance anything,
it returns the latest state.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from myoreach import protocol as p
from myoreach.channels import CHANNEL_NAMES, N_CHANNELS, N_CLASSES
from myoreach.live.peer import Peer
from myoreach.live.settings import LiveSettings
from myoreach.tasks import DEFAULT_WORKSPACE, WORKSPACE_CENTER, Workspace
from myoreach_dashboard.peer_thread import PeerThread, PeerThreadError
from myoreach_dashboard.relay_emg import RelayEmgRecorder
from myoreach_dashboard.station import SafetyState, StationState, one_hot_probabilities

#: Topics the dashboard receives.
SUBSCRIPTIONS: tuple[str, ...] = (
    "robot.state", "intent", "emg", "estop", "presence", "session.event", "trial.result",
)  # fmt: skip

#: A held manual direction is re-sent this often, so a restarted sensor picks it up [s].
MANUAL_REFRESH_S = 0.5
#: The station processes the dashboard needs; one missing makes the station "degraded".
STATION_ROLES: tuple[str, ...] = ("robot", "host", "sensor", "recorder")
#: A handle within this distance of a target counts as there [m].
ARRIVED_TOLERANCE = 0.003

_MODES = ("open-loop", "closed-loop")


class RelayStationError(RuntimeError):
    """The relay station cannot do what was asked (not connected, wrong robot mode)."""


@dataclass(frozen=True)
class Refusal:
    """A command a station process refused: what, why, for which session."""

    session_id: int
    command: str
    reason: str


class RelayStation:
    """A :class:`~myoreach_dashboard.station.StationView` backed by the station's relay.

    Args:
        url: relay URL (``LiveSettings().relay_url``).
        token: station token.
        effort: effort of the person's manual input, fraction of the maximum hand force [0, 1].
        timeout_s: relay silence after which the link counts as lost [s].
        workspace: move targets must lie inside it.
    """

    def __init__(
        self,
        url: str,
        token: str,
        *,
        effort: float = 0.6,
        timeout_s: float = 2.0,
        workspace: Workspace = DEFAULT_WORKSPACE,
    ) -> None:
        if not 0.0 <= effort <= 1.0:
            raise ValueError(f"effort must be in [0, 1], got {effort}")
        self.url = url
        self._token = token
        self.effort = effort
        self.workspace = workspace
        self.session_id = -1
        """Session the dashboard's pause and resume belong to (-1: none)."""
        self._lock = threading.Lock()
        self._robot: p.RobotState | None = None
        self._q = np.zeros(6)
        self._proba = one_hot_probabilities(0)
        self._classified = 0
        self._chunk = np.zeros((0, N_CHANNELS), dtype=np.float32)
        self._estop_latched = False
        self._rearming_until = 0.0
        self._manual: tuple[int, float] | None = None
        self._manual_sent = 0.0
        self.estops_seen = 0
        self._host_status: p.HostStatus | None = None
        self._session: p.SessionState | None = None
        self._session_end: p.SessionEnd | None = None
        self._results: dict[int, list[p.TrialResult]] = {}
        self.refusals: deque[Refusal] = deque(maxlen=32)
        self.gaps: deque[p.DataGap] = deque(maxlen=64)
        self._peer = Peer(
            url, "dashboard", token, name="dashboard", subscribe=SUBSCRIPTIONS,
            timeout_s=timeout_s,
        )  # fmt: skip
        self._link = PeerThread(self._peer, self._receive, name="relay-station")

    @classmethod
    def from_settings(cls, settings: LiveSettings, effort: float = 0.6) -> RelayStation:
        """The relay station of ``settings`` (``MYOREACH_RELAY_*``, ``MYOREACH_STATION_TOKEN``).

        Raises:
            RelayStationError: no station token configured.
        """
        token = settings.station_token.get_secret_value()
        if not token:
            raise RelayStationError("no station token: set MYOREACH_STATION_TOKEN")
        return cls(
            settings.relay_url, token, effort=effort, timeout_s=settings.heartbeat_timeout_s
        )

    # ------------------------------------------------------------ relay link

    async def _receive(self) -> None:
        while True:
            msg = await self._peer.recv()
            with self._lock:
                self._take(msg)

    def _take(self, msg: p.Message) -> None:
        """Keep what ``msg`` says (under the lock)."""
        if isinstance(msg, p.RobotState):
            self._robot = msg
            if msg.estopped or msg.protective_stop:  # confirmed: the robot's flag tells now
                self._estop_latched = False
            if len(msg.q) == 6:
                self._q = np.asarray(msg.q, dtype=np.float64)
        elif isinstance(msg, p.Intent) and len(msg.probabilities) == N_CLASSES:
            self._proba = np.asarray(msg.probabilities, dtype=np.float64)
            self._classified = msg.cls
        elif isinstance(msg, p.EmgChunk) and msg.n_channels == N_CHANNELS:
            with contextlib.suppress(p.ProtocolError):
                self._chunk = msg.samples().copy()
        elif isinstance(msg, p.Estop):
            self.estops_seen += 1
            self._estop_latched = True
        elif isinstance(msg, p.HostStatus):
            self._host_status = msg
        elif isinstance(msg, p.SessionState):
            self._session = msg
        elif isinstance(msg, p.SessionEnd):
            self._session_end = msg
        elif isinstance(msg, p.TrialResult):
            results = self._results.setdefault(msg.session_id, [])
            if all(r.trial != msg.trial for r in results):
                results.append(msg)
        elif isinstance(msg, p.CommandRefused):
            self.refusals.append(Refusal(msg.session_id, msg.command, msg.reason))
        elif isinstance(msg, p.DataGap):
            self.gaps.append(msg)

    @property
    def failure(self) -> str:
        """Why the link ended for good (the relay refused the hello), else empty."""
        return self._link.failure

    def _publish(self, msg: p.Message) -> None:
        if not self._link.alive:
            raise RelayStationError("the relay station is closed")
        self._link.publish(msg)

    def wait_connected(self, timeout: float = 5.0) -> None:
        """Block until the link to the relay is up.

        Raises:
            RelayStationError: not connected within ``timeout`` [s].
        """
        try:
            self._link.wait_connected(timeout, f"relay at {self.url}")
        except PeerThreadError as exc:
            raise RelayStationError(str(exc)) from None

    @property
    def connected(self) -> bool:
        """The link to the relay is up."""
        return self._peer.connected

    def peer_alive(self, role: str) -> bool:
        """A peer of ``role`` (``robot``, ``host``, ``sensor``...) is connected, from the
        relay's presence notices."""
        return self._peer.alive(role)

    def missing_roles(self) -> list[str]:
        """Station processes not connected now (all of them while the link is down)."""
        if not self.connected:
            return list(STATION_ROLES)
        return [r for r in STATION_ROLES if not self._peer.alive(r)]

    def host_status(self) -> tuple[int, p.HostStatus] | None:
        """(session id, status) of the host's latest status, ``None`` before the first."""
        with self._lock:
            st = self._host_status
        return None if st is None else (st.session_id, st)

    def session_state(self) -> p.SessionState | None:
        """The session service's latest state (``None`` before the first)."""
        with self._lock:
            return self._session

    def session_end(self) -> p.SessionEnd | None:
        """The latest session end the station announced."""
        with self._lock:
            return self._session_end

    def results(self, session_id: int) -> list[p.TrialResult]:
        """The stored passes of ``session_id`` the station announced, in order."""
        with self._lock:
            return list(self._results.get(session_id, []))

    def refusal_for(self, session_id: int, since: int = 0) -> Refusal | None:
        """The first refusal for ``session_id`` among those after the first ``since``."""
        for r in list(self.refusals)[since:]:
            if r.session_id == session_id:
                return r
        return None

    def close(self) -> None:
        """Leave the relay and stop the thread (idempotent)."""
        self._link.close()

    def __enter__(self) -> RelayStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ the session service

    def start_session(
        self,
        session_id: int,
        patient_id: int,
        mode: p.Mode,
        path: str,
        passes: int,
        by: str,
        pass_timeout_s: float = 120.0,
    ) -> None:
        """Ask the station to run the planned session (it answers with its state); a pass
        that has not reached the path's end after ``pass_timeout_s`` of running time ends
        ``stopped`` [s]."""
        if mode not in _MODES:
            raise ValueError(f"mode must be open-loop or closed-loop, got {mode!r}")
        with self._lock:
            self._session_end = None
        self._publish(p.StartSession(
            session_id=session_id, patient_id=patient_id, mode=mode,
            path=path, passes=passes, by=by[:64], pass_timeout_s=pass_timeout_s,
        ))  # fmt: skip

    def stop_session(self, session_id: int, by: str) -> None:
        """The clinician's Stop (the running pass is stored ``stopped``)."""
        self._publish(p.SessionStop(session_id=session_id, by=by[:64]))

    # ------------------------------------------------------------ StationView

    @property
    def mode(self) -> str | None:
        """The robot's mode as it reports it (``None`` before its first state)."""
        with self._lock:
            return None if self._robot is None else self._robot.mode

    @property
    def classified(self) -> int:
        """Class of the host's latest intent (what the classifier decided)."""
        with self._lock:
            return self._classified

    def robot(self) -> p.RobotState | None:
        """The latest robot state."""
        with self._lock:
            return self._robot

    def state(self) -> StationState:
        """The latest state; ``intent`` is the class the robot's controller applies."""
        with self._lock:
            r = self._robot
            rearming = time.monotonic() < self._rearming_until
            robot_stop = r is not None and not rearming and (r.estopped or r.protective_stop)
            estop = self._estop_latched or robot_stop
            paused = r is not None and (r.paused or bool(r.held))
            safety: SafetyState = "emergency_stop" if estop else "paused" if paused else "ok"
            xy = np.array(WORKSPACE_CENTER if r is None else (r.x, r.y), dtype=np.float64)
            return StationState(
                t=0.0 if r is None else r.t_sim,
                handle_xy=xy,
                q=self._q.copy(),
                intent=0 if r is None else r.intent_cls,
                probabilities=self._proba.copy(),
                emg=self._chunk.copy(),
                safety=safety,
            )

    def arrived(self, xy: NDArray[np.float64], tolerance: float = ARRIVED_TOLERANCE) -> bool:
        """The robot reports the handle at rest within ``tolerance`` [m] of ``xy``."""
        with self._lock:
            r = self._robot
        if r is None or r.moving_to_start:
            return False
        return bool(np.hypot(r.x - xy[0], r.y - xy[1]) <= tolerance)

    def set_manual(self, direction: int, effort: float | None = None) -> None:
        """The person steering the virtual patient wants ``direction`` 0..8 with ``effort``
        (default :attr:`effort`, fraction of the maximum hand force)."""
        if isinstance(direction, bool) or not 0 <= int(direction) < N_CLASSES:
            raise ValueError(f"direction must be a class 0..{N_CLASSES - 1}, got {direction}")
        eff = self.effort if effort is None else float(effort)
        if not 0.0 <= eff <= 1.0:
            raise ValueError(f"effort must be in [0, 1], got {effort}")
        cmd = (int(direction), eff)
        now = time.monotonic()
        with self._lock:
            if cmd == self._manual and now - self._manual_sent < MANUAL_REFRESH_S:
                return
            self._manual, self._manual_sent = cmd, now
        self._publish(p.ManualInput(direction=cmd[0], effort=cmd[1]))

    def request_mvc(self, muscle: str, direction: int) -> None:
        """The calibration wizard asks the virtual patient for a maximal voluntary contraction
        of ``muscle``: a ``manual_input`` naming it, with the maximal push (effort 1) toward
        ``direction`` 1..8 that loads it most (what a sensor without an MVC synthesis of one
        muscle performs). Re-sent like :meth:`set_manual` when held."""
        if muscle not in CHANNEL_NAMES:
            raise ValueError(f"unknown muscle {muscle!r}")
        if isinstance(direction, bool) or not 1 <= int(direction) < N_CLASSES:
            raise ValueError(f"direction must be 1..{N_CLASSES - 1}, got {direction}")
        cmd = (int(direction), 1.0)
        now = time.monotonic()
        with self._lock:
            if cmd == self._manual and now - self._manual_sent < MANUAL_REFRESH_S:
                return
            self._manual, self._manual_sent = cmd, now
        self._publish(p.ManualInput(direction=cmd[0], effort=1.0, mvc_muscle=muscle))

    def emg_recorder(self, name: str = "calibration") -> RelayEmgRecorder:
        """A lossless EMG capture on this station's relay (:class:`RelayEmgRecorder`; the
        caller closes it)."""
        return RelayEmgRecorder(self.url, self._token, name=name)

    def release_manual(self) -> None:
        """Give the virtual patient its own behaviour back (it follows its path)."""
        with self._lock:
            self._manual = None
        self._publish(p.ManualInput(enabled=False))

    def set_intent(self, intent: int, probabilities: NDArray[np.float64] | None = None) -> None:
        """The intended class 0..8 becomes the person's manual input (see :meth:`set_manual`);
        ``probabilities`` are ignored (the host's classifier provides them)."""
        if probabilities is not None and np.shape(probabilities) != (N_CLASSES,):
            raise ValueError(
                f"probabilities must have shape ({N_CLASSES},), got {np.shape(probabilities)}"
            )
        self.set_manual(intent)

    def step(self, dt: float) -> StationState:
        """The latest state (the robot process runs in real time; nothing is advanced)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        return self.state()

    def pause(self, paused: bool) -> None:
        """Ask the robot (and the session service) to hold still, or to go on."""
        sid = self.session_id
        self._publish(p.Pause(session_id=sid, reason="paused from the dashboard") if paused
                      else p.Resume(session_id=sid))  # fmt: skip

    def set_mode(self, mode: str) -> None:
        """Check ``mode``; the robot switches to it when the session starts (at rest).

        Raises:
            ValueError: not a training mode.
        """
        if mode not in _MODES:
            raise ValueError(f"mode must be open-loop or closed-loop, got {mode!r}")

    def emergency_stop(self) -> None:
        """Publish an ``estop`` (the robot latches it) and show the stop at once. Never waits
        for a lock held by anything else than a state read, nor for the network."""
        self._estop_latched = True  # a plain attribute write: no lock on the e-stop path
        try:
            self._link.publish(p.Estop(reason="dashboard emergency stop"))
        except PeerThreadError as exc:
            raise RelayStationError(f"the relay station is {exc}") from None

    def reset_estop(self) -> None:
        """Clear the robot's latched emergency or protective stop; the arm stays where it is.
        Until the robot's next state, its stale stop flags are not shown."""
        with self._lock:
            self._estop_latched = False
            self._rearming_until = time.monotonic() + 0.5
        self._publish(p.EstopReset(by="dashboard"))

    def move_to(self, xy: NDArray[np.float64] | None = None) -> None:
        """Ask the robot to bring the handle to ``xy`` [m] (default: the workspace centre)
        at its homing speed; it refuses while a stop is latched or a pass runs.

        Raises:
            ValueError: ``xy`` is not a point of the workspace.
        """
        target = np.array(WORKSPACE_CENTER if xy is None else xy, dtype=np.float64)
        if target.shape != (2,) or not self.workspace.contains(target):
            raise ValueError(f"the target must be a point in the workspace, got {xy}")
        self._publish(p.MoveTo(x=float(target[0]), y=float(target[1]), by="dashboard"))
