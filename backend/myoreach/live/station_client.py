"""The API's link to a live station: :class:`myoreach.api.station.StationClient` over the relay.

Each command opens a short connection to the relay (role ``api``), publishes the session
events (``session_start`` + ``trial_start``, ``trial_end`` + ``session_end``, or one
``trial_start`` / ``trial_end`` / ``session_end`` of a multi-pass session) or an
``estop`` (then, once the robot reports the stop or after :data:`ESTOP_CONFIRM_S`, an
``interrupted`` trial end and the session end), and closes; the robot, host, sensor and
station recorder act on them.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from typing import Any, Final

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live import protocol as p
from myoreach.live.settings import LiveSettings

#: Longest wait for the robot to report an emergency stop before the session is ended [s]
#: (so the recorder stores the stopped state; the stop itself does not wait for it).
ESTOP_CONFIRM_S: Final[float] = 0.5


async def _robot_estopped(ws: ClientConnection) -> None:
    """Return at the first ``robot.state`` with the emergency stop latched."""
    while True:
        frame = await ws.recv()
        if not isinstance(frame, bytes):
            continue
        with contextlib.suppress(p.ProtocolError):
            msg = p.decode(frame)
            if isinstance(msg, p.RobotState) and msg.estopped:
                return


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

    async def _send(self, messages: list[p.Message], then: list[p.Message] | None = None) -> None:
        """Send ``messages``; with ``then``, wait (at most :data:`ESTOP_CONFIRM_S`) for a
        robot state that reports the emergency stop before sending those."""
        subscribe = ["robot.state"] if then else []
        try:
            async with connect(self.url, open_timeout=self.timeout_s, ping_interval=None) as ws:
                hello = p.Hello(role="api", token=self._token, name="api", subscribe=subscribe)
                await ws.send(p.encode(self._stamp(hello)))
                reply = p.decode(await ws.recv())  # type: ignore[arg-type]
                if not isinstance(reply, p.Welcome):
                    detail = reply.detail if isinstance(reply, p.ErrorReply) else repr(reply)
                    raise StationUnavailableError(f"relay refused the API: {detail}")
                for msg in messages:
                    await ws.send(p.encode(self._stamp(msg)))
                if then:
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(ESTOP_CONFIRM_S):
                            await _robot_estopped(ws)
                    for msg in then:
                        await ws.send(p.encode(self._stamp(msg)))
        except (OSError, TimeoutError, ConnectionClosed, InvalidHandshake) as exc:
            raise StationUnavailableError(
                f"station relay at {self.url} unreachable: {exc}"
            ) from exc

    def _stamp(self, msg: p.Message) -> p.Message:
        msg.seq = self._seq
        msg.t_mono = p.now()
        self._seq += 1
        return msg

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Announce the session and start its first trial."""
        info = {"mode": command.mode, "path": command.path, "patient_id": command.patient_id}
        sid = command.session_id
        await self._send([
            p.SessionEvent(session_id=sid, kind="session_start", detail=json.dumps(info)),
            p.SessionEvent(session_id=sid, kind="trial_start", detail=f"0:{command.path}"),
        ])  # fmt: skip
        return {"relay": self.url, **info}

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
