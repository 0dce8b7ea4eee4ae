"""The dashboard's :class:`~myoreach_dashboard.station.StationView` over the live relay.

:class:`RelayStation` is a relay peer of role ``dashboard`` running in its own thread (an
asyncio loop holding one :class:`myoreach.live.peer.Peer`). It keeps the latest
``robot.state`` (handle xy, joints q, mode, emergency stop, pause), the latest ``intent``
(host classifier probabilities) and the latest ``emg`` chunk, and turns the dashboard's
commands into messages:

- ``set_intent(k)`` / ``set_manual(k, effort)``: a ``manual_input`` for the virtual patient
  ("be the patient"): its muscles push toward ``k``, its EMG goes through the host's
  classifiers to the robot. The dashboard never commands the robot directly;
  ``release_manual()`` gives the patient its own behaviour back (path following);
- ``pause`` / ``reset``: ``pause``, ``resume`` and ``reset`` session events (the robot
  process holds still / re-homes and clears its emergency stop);
- ``request_mvc(muscle, k)``: a ``manual_input`` asking the patient for the MVC of one muscle
  (calibration wizard); ``emg_recorder()`` opens a lossless capture of every EMG sample
  (:class:`~myoreach_dashboard.relay_emg.RelayEmgRecorder`) for the wizard's recordings;
- ``emergency_stop``: an ``estop`` (latched by the robot); shown at once, and until the robot
  reports it (then the robot's own flag is shown; a robot's protective stop is shown as an
  emergency stop too). Only ``reset`` (or the API's emergency-stop reset) clears it.

It also keeps the host's latest status (:meth:`RelayStation.host_status`: the session's
patient models loading, ready, or the error that keeps the host from classifying).

The station runs in real time on the robot process: ``step(dt)`` does not advance anything,
it returns the latest state.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import CHANNEL_NAMES, N_CHANNELS, N_CLASSES
from myoreach.live import protocol as p
from myoreach.live.host_status import HOST_STATUS_KIND, HostStatus, decode_status
from myoreach.live.peer import Peer
from myoreach.live.settings import LiveSettings
from myoreach.tasks import DEFAULT_WORKSPACE, WORKSPACE_CENTER, Workspace
from myoreach_dashboard.peer_thread import PeerThread, PeerThreadError
from myoreach_dashboard.relay_emg import RelayEmgRecorder
from myoreach_dashboard.station import SafetyState, StationState, one_hot_probabilities

#: Topics the dashboard receives.
SUBSCRIPTIONS: tuple[str, ...] = (
    "robot.state", "intent", "emg", "estop", "presence", "session.event",
)  # fmt: skip

#: A held manual direction is re-sent this often, so a restarted sensor picks it up [s].
MANUAL_REFRESH_S = 0.5

#: After :meth:`RelayStation.reset`, robot states older than the reset are ignored (the
#: view shows the reset point at time 0) until one newer arrives or this long has passed [s].
RESET_WAIT_S = 1.0

_MODES = ("open-loop", "closed-loop")


class RelayStationError(RuntimeError):
    """The relay station cannot do what was asked (not connected, wrong robot mode)."""


class RelayStation:
    """A :class:`~myoreach_dashboard.station.StationView` backed by the station's relay.

    Args:
        url: relay URL (``LiveSettings().relay_url``).
        token: station token.
        effort: effort of the person's manual input, fraction of the maximum hand force [0, 1].
        timeout_s: relay silence after which the link counts as lost [s].
        workspace: reset positions must lie inside it.
        session_id: session the dashboard's events belong to (-1: none).
    """

    def __init__(
        self,
        url: str,
        token: str,
        *,
        effort: float = 0.6,
        timeout_s: float = 0.6,
        workspace: Workspace = DEFAULT_WORKSPACE,
        session_id: int = -1,
    ) -> None:
        if not 0.0 <= effort <= 1.0:
            raise ValueError(f"effort must be in [0, 1], got {effort}")
        self.url = url
        self._token = token
        self.effort = effort
        self.workspace = workspace
        self.session_id = session_id
        self._lock = threading.Lock()
        self._robot: p.RobotState | None = None
        self._q = np.zeros(6)
        self._proba = one_hot_probabilities(0)
        self._classified = 0
        self._chunk = np.zeros((0, N_CHANNELS), dtype=np.float32)
        self._estop_latched = False
        self._paused = False
        self._manual: tuple[int, float] | None = None
        self._manual_sent = 0.0
        self._resetting: tuple[float, float] | None = None
        self._reset_xy = np.array(WORKSPACE_CENTER, dtype=np.float64)
        self.estops_seen = 0
        self._host_status: tuple[int, HostStatus] | None = None
        self._peer = Peer(
            url, "dashboard", token, name="dashboard", subscribe=SUBSCRIPTIONS,
            timeout_s=timeout_s,
        )  # fmt: skip
        self._link = PeerThread(self._peer, self._receive, name="relay-station")

    @classmethod
    def from_settings(cls, settings: LiveSettings, **kw: float | int) -> RelayStation:
        """The relay station of ``settings`` (``MYOREACH_RELAY_*``, ``MYOREACH_STATION_TOKEN``).

        Raises:
            RelayStationError: no station token configured.
        """
        token = settings.station_token.get_secret_value()
        if not token:
            raise RelayStationError("no station token: set MYOREACH_STATION_TOKEN")
        return cls(settings.relay_url, token, **kw)  # type: ignore[arg-type]

    # ------------------------------------------------------------ relay link

    async def _receive(self) -> None:
        while True:
            msg = await self._peer.recv()
            with self._lock:
                if isinstance(msg, p.RobotState):
                    if self._resetting is not None:
                        t_before, deadline = self._resetting
                        if msg.t_sim >= t_before and time.monotonic() < deadline:
                            continue  # published before the robot re-homed
                        self._resetting = None
                    self._robot = msg
                    if msg.estopped:  # confirmed: from now on the robot's own flag tells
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
                elif isinstance(msg, p.SessionEvent) and msg.kind == HOST_STATUS_KIND:
                    status = decode_status(msg.detail)
                    if status is not None:
                        self._host_status = (msg.session_id, status)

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

    def host_status(self) -> tuple[int, HostStatus] | None:
        """(session id, status) of the host's latest status event, ``None`` before the first
        (see :mod:`myoreach.live.host_status`)."""
        with self._lock:
            return self._host_status

    def close(self) -> None:
        """Leave the relay and stop the thread (idempotent)."""
        self._link.close()

    def __enter__(self) -> RelayStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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

    def state(self) -> StationState:
        """The latest state; ``intent`` is the class the robot's controller applies."""
        with self._lock:
            r = self._robot
            # a protective (force) stop holds the arm like the e-stop and needs the same reset;
            # while a reset is on its way the last robot state's flags are stale
            robot_stop = (
                r is not None and self._resetting is None and (r.estopped or r.protective_stop)
            )
            estop = self._estop_latched or robot_stop
            paused = self._paused or (r is not None and r.paused)
            safety: SafetyState = "emergency_stop" if estop else "paused" if paused else "ok"
            waiting = r is None or self._resetting is not None
            xy = self._reset_xy.copy() if waiting or r is None else np.array([r.x, r.y])
            return StationState(
                t=0.0 if waiting or r is None else r.t_sim,
                handle_xy=xy,
                q=self._q.copy(),
                intent=0 if r is None else r.intent_cls,
                probabilities=self._proba.copy(),
                emg=self._chunk.copy(),
                safety=safety,
            )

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
        """Ask the robot to hold still (``True``) or follow the classifier again."""
        with self._lock:
            self._paused = paused
        kind = "pause" if paused else "resume"
        self._publish(p.SessionEvent(session_id=self.session_id, kind=kind))

    def set_mode(self, mode: str) -> None:
        """Check ``mode``; the robot switches to it at the session's ``session_start`` (whose
        detail names the mode), provided the arm is at rest then.

        Raises:
            ValueError: not a training mode.
        """
        if mode not in _MODES:
            raise ValueError(f"mode must be open-loop or closed-loop, got {mode!r}")

    def emergency_stop(self) -> None:
        """Publish an ``estop`` (the robot latches it) and show the stop at once."""
        with self._lock:
            self._estop_latched = True
        self._publish(p.Estop(reason="dashboard emergency stop"))

    def reset(self, xy: NDArray[np.float64] | None = None) -> None:
        """Ask the robot to re-home at ``xy`` [m] (default centre) and clear its stops.

        Until the robot reports the reset (its clock restarts), :meth:`state` shows the handle
        at ``xy`` at time 0, so a runner starting a trial never sees the old position.
        """
        target = np.array(WORKSPACE_CENTER if xy is None else xy, dtype=np.float64)
        if target.shape != (2,) or not self.workspace.contains(target):
            raise ValueError(f"reset position must be a point in the workspace, got {xy}")
        with self._lock:
            self._estop_latched = False
            self._paused = False
            self._manual = None
            self._reset_xy = target
            t_before = 0.0 if self._robot is None else self._robot.t_sim
            self._resetting = (t_before, time.monotonic() + RESET_WAIT_S)
        detail = json.dumps({"x": float(target[0]), "y": float(target[1])})
        self._publish(p.SessionEvent(session_id=self.session_id, kind="reset", detail=detail))
