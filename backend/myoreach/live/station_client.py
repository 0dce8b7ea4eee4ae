"""The API's link to a live station: :class:`myoreach.api.station.StationClient` over the relay.

Each command opens a short connection to the relay (role ``api``), publishes the session
events (``session_start`` + ``trial_start``, ``trial_end`` + ``session_end``) or an
``estop``, and closes; the robot, host, sensor and station recorder act on them.
"""

from __future__ import annotations

import json
from typing import Any

from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live import protocol as p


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

    async def _send(self, messages: list[p.Message]) -> None:
        try:
            async with connect(self.url, open_timeout=self.timeout_s, ping_interval=None) as ws:
                await ws.send(p.encode(self._stamp(p.Hello(role="api", token=self._token,
                                                           name="api"))))  # fmt: skip
                reply = p.decode(await ws.recv())  # type: ignore[arg-type]
                if not isinstance(reply, p.Welcome):
                    detail = reply.detail if isinstance(reply, p.ErrorReply) else repr(reply)
                    raise StationUnavailableError(f"relay refused the API: {detail}")
                for msg in messages:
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

    async def stop_session(self, session_id: int) -> None:
        """End the trial and the session (the robot rests, the recorder finishes)."""
        await self._send([
            p.SessionEvent(session_id=session_id, kind="trial_end"),
            p.SessionEvent(session_id=session_id, kind="session_end"),
        ])  # fmt: skip

    async def emergency_stop(self, session_id: int) -> None:
        """Latch the robot's emergency stop."""
        await self._send([p.Estop(reason=f"API emergency stop, session {session_id}")])
