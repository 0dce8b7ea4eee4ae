"""The API's link to a live station: :class:`myoreach.api.station.StationClient` over the relay.

Each command opens a short connection to the relay (role ``api``), publishes the session
events (``session_start`` + ``trial_start``, ``trial_end`` + ``session_end``, or one
``trial_start`` / ``trial_end`` / ``session_end`` of a multi-pass session) or an
``estop`` (then, once the robot reports the stop or after :data:`ESTOP_CONFIRM_S`, an
``interrupted`` trial end and the session end), and closes; the robot, host, sensor and
station recorder act on them.

Before a session starts, the client reads the robot's state: while the robot reports a
latched emergency or protective stop, the start is refused (the API answers 503 and the
session stays planned). :meth:`LiveStationClient.reset_estop` sends ``estop_reset``, the
deliberate reset that clears it (the robot itself also refuses a ``session_start`` while a
stop is latched; see :mod:`myoreach.live.robot_service`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Callable
from typing import Any, Final

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live import protocol as p
from myoreach.live.settings import LiveSettings

#: Longest wait for the robot to report an emergency stop before the session is ended [s]
#: (so the recorder stores the stopped state; the stop itself does not wait for it).
ESTOP_CONFIRM_S: Final[float] = 0.5
#: How long a session start reads the robot's states for a latched stop [s]. The robot
#: publishes at 60 Hz; a start refuses only if every state in this time reports the stop, so
#: a reset sent just before is not undone by a state published before the robot applied it.
STOP_CHECK_S: Final[float] = 0.3
#: Why a session start is refused while the robot reports a latched stop.
STOP_LATCHED: Final[str] = (
    "the robot's emergency or protective stop is latched: reset it (POST "
    "/api/v1/station/estop-reset, or Reset emergency stop on the dashboard), then start again"
)


def _stopped(msg: p.RobotState) -> bool:
    """The robot reports a latched emergency or protective stop."""
    return msg.estopped or msg.protective_stop


async def _watch_robot(
    ws: ClientConnection, wait_s: float, until: Callable[[p.RobotState], bool]
) -> tuple[p.RobotState | None, int]:
    """Read ``robot.state`` for at most ``wait_s`` [s], stopping at the first one ``until``
    accepts; returns it (``None`` if none did) and how many states were read."""
    seen = 0
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(wait_s):
            while True:
                frame = await ws.recv()
                if not isinstance(frame, bytes):
                    continue
                with contextlib.suppress(p.ProtocolError):
                    msg = p.decode(frame)
                    if isinstance(msg, p.RobotState):
                        seen += 1
                        if until(msg):
                            return msg, seen
    return None, seen


class LiveStationClient:
    """Forwards the API's commands to the station's relay.

    Args:
        url: relay URL.
        token: station token.
        timeout_s: longest time one command may take [s].
    """

    def __init__(self, url: str, token: str, timeout_s: float = 2.0) -> None:
        self.url = url
        self._token = token
        self.timeout_s = timeout_s
        self._seq = 0

    @contextlib.asynccontextmanager
    async def _connect(self, subscribe: list[str]) -> AsyncIterator[ClientConnection]:
        """One connection to the relay as role ``api``, subscribed to ``subscribe``.

        Raises:
            StationUnavailableError: the relay cannot be reached or refuses the token.
        """
        try:
            async with connect(self.url, open_timeout=self.timeout_s, ping_interval=None) as ws:
                hello = p.Hello(role="api", token=self._token, name="api", subscribe=subscribe)
                await ws.send(p.encode(self._stamp(hello)))
                reply = p.decode(await ws.recv())  # type: ignore[arg-type]
                if not isinstance(reply, p.Welcome):
                    detail = reply.detail if isinstance(reply, p.ErrorReply) else repr(reply)
                    raise StationUnavailableError(f"relay refused the API: {detail}")
                yield ws
        except (OSError, TimeoutError, ConnectionClosed, InvalidHandshake) as exc:
            raise StationUnavailableError(
                f"station relay at {self.url} unreachable: {exc}"
            ) from exc

    async def _publish(self, ws: ClientConnection, messages: list[p.Message]) -> None:
        for msg in messages:
            await ws.send(p.encode(self._stamp(msg)))

    async def _send(self, messages: list[p.Message], then: list[p.Message] | None = None) -> None:
        """Send ``messages``; with ``then``, wait (at most :data:`ESTOP_CONFIRM_S`) for a
        robot state that reports the emergency stop before sending those."""
        async with self._connect(["robot.state"] if then else []) as ws:
            await self._publish(ws, messages)
            if then:
                await _watch_robot(ws, ESTOP_CONFIRM_S, lambda m: m.estopped)
                await self._publish(ws, then)

    def _stamp(self, msg: p.Message) -> p.Message:
        msg.seq = self._seq
        msg.t_mono = p.now()
        self._seq += 1
        return msg

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Announce the session and start its first trial, unless the robot reports a latched
        stop for :data:`STOP_CHECK_S` (no robot state at all: not checked here; a latched
        robot refuses the ``session_start`` itself).

        Raises:
            StationUnavailableError: relay unreachable, or :data:`STOP_LATCHED`.
        """
        info = {"mode": command.mode, "path": command.path, "patient_id": command.patient_id}
        sid = command.session_id
        async with self._connect(["robot.state"]) as ws:
            clear, seen = await _watch_robot(ws, STOP_CHECK_S, lambda m: not _stopped(m))
            if clear is None and seen:
                raise StationUnavailableError(STOP_LATCHED)
            await self._publish(ws, [
                p.SessionEvent(session_id=sid, kind="session_start", detail=json.dumps(info)),
                p.SessionEvent(session_id=sid, kind="trial_start", detail=f"0:{command.path}"),
            ])  # fmt: skip
        return {"relay": self.url, **info}

    async def reset_estop(self, by: str) -> bool:
        """Send ``estop_reset`` (clears the robot's latched emergency and protective stops
        without moving the arm); ``True`` once a robot state reports no stop within
        :data:`ESTOP_CONFIRM_S`, ``False`` if none did (no robot, or it is still stopping)."""
        reset = p.SessionEvent(session_id=0, kind="estop_reset", detail=json.dumps({"by": by}))
        async with self._connect(["robot.state"]) as ws:
            await self._publish(ws, [reset])
            clear, _ = await _watch_robot(ws, ESTOP_CONFIRM_S, lambda m: not _stopped(m))
        return clear is not None

    async def trial_start(self, session_id: int, index: int, path: str) -> None:
        """Start pass ``index`` (0-based) of a multi-pass session on ``path``."""
        await self._send([
            p.SessionEvent(session_id=session_id, kind="trial_start", detail=f"{index}:{path}")
        ])  # fmt: skip

    async def trial_end(self, session_id: int, status: str = "") -> None:
        """End the running pass (``interrupted`` makes the recorder store it so)."""
        await self._send([p.SessionEvent(session_id=session_id, kind="trial_end", detail=status)])

    async def session_end(self, session_id: int, status: str = "") -> None:
        """End the session (the recorder stops recording into it)."""
        await self._send([p.SessionEvent(session_id=session_id, kind="session_end", detail=status)])

    async def stop_session(self, session_id: int) -> None:
        """End the trial and the session (the robot rests, the recorder finishes)."""
        await self._send([
            p.SessionEvent(session_id=session_id, kind="trial_end"),
            p.SessionEvent(session_id=session_id, kind="session_end"),
        ])  # fmt: skip

    async def emergency_stop(self, session_id: int) -> None:
        """Latch the robot's emergency stop, then end the running trial as ``interrupted``
        and the session (so the station recorder stops recording into it)."""
        await self._send(
            [p.Estop(reason=f"API emergency stop, session {session_id}")],
            then=[
                p.SessionEvent(session_id=session_id, kind="trial_end", detail="interrupted"),
                p.SessionEvent(session_id=session_id, kind="session_end", detail="emergency_stop"),
            ],
        )


def station_from_settings(settings: LiveSettings) -> LiveStationClient | None:
    """The API's station link for the relay of ``settings``; ``None`` without a station token
    (then the API answers 503 to session start)."""
    token = settings.station_token.get_secret_value()
    return LiveStationClient(settings.relay_url, token) if token else None
