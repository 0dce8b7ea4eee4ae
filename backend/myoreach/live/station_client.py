"""The API's link to a live station: :class:`myoreach.api.station.StationClient` over the relay.

Each command opens a short connection to the relay (role ``api``), publishes its message and
closes; the station's processes act on it. A start waits for the station's session service
to accept the session (its ``session_start``, after it marked the row running) or refuse it.

Before a session starts, the client reads the robot's state: while the robot reports a
latched emergency or protective stop, the start is refused (the API answers 503 and the
session stays planned). :meth:`LiveStationClient.reset_estop` sends ``estop_reset``, the
deliberate reset that clears it (the robot itself also refuses a session while a stop is
latched; see :mod:`myoreach.live.robot_service`).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any, Final

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from myoreach import protocol as p
from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live.settings import LiveSettings
from myoreach.protocol.session import MAX_PASS_S

#: Longest wait for the robot to confirm an emergency-stop reset [s].
ESTOP_CONFIRM_S: Final[float] = 0.5
#: How long a session start reads the robot's states for a latched stop [s]. The robot
#: publishes at 60 Hz; a start refuses only if every state in this time reports the stop, so
#: a reset sent just before is not undone by a state published before the robot applied it.
STOP_CHECK_S: Final[float] = 0.3
#: Longest wait for the session service to accept or refuse a start [s].
ACCEPT_WAIT_S: Final[float] = 5.0
#: Longest wait for the session service to end a stopped session [s].
END_WAIT_S: Final[float] = 3.0
#: Why a session start is refused while the robot reports a latched stop.
STOP_LATCHED: Final[str] = (
    "the robot's emergency or protective stop is latched: reset it (POST "
    "/api/v1/station/estop-reset, or Reset emergency stop on the dashboard), then start again"
)


def timing_of(options: dict[str, Any]) -> dict[str, Any]:
    """The pass timing of a session's options (``pass_duration_s``, ``pass_timeout_s`` [s],
    checked by the API when the session was planned), as :class:`StartSession` fields; a
    value that is not a number in [1, ``MAX_PASS_S``] is left out (the station's default)."""
    out: dict[str, Any] = {}
    for name in ("pass_duration_s", "pass_timeout_s"):
        v = options.get(name)
        if isinstance(v, int | float) and not isinstance(v, bool) and 1.0 <= v <= MAX_PASS_S:
            out[name] = float(v)
    return out


def _stopped(msg: p.RobotState) -> bool:
    """The robot reports a latched emergency or protective stop."""
    return msg.estopped or msg.protective_stop


async def _watch(
    ws: ClientConnection, wait_s: float, until: Callable[[p.Message], bool]
) -> tuple[p.Message | None, int]:
    """Read messages for at most ``wait_s`` [s], stopping at the first one ``until`` accepts;
    returns it (``None`` if none did) and how many robot states were read."""
    states = 0
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(wait_s):
            while True:
                frame = await ws.recv()
                if not isinstance(frame, bytes):
                    continue
                with contextlib.suppress(p.ProtocolError):
                    msg = p.decode(frame)
                    states += isinstance(msg, p.RobotState)
                    if until(msg):
                        return msg, states
    return None, states


class LiveStationClient:
    """Forwards the API's commands to the station's relay.

    Args:
        url: relay URL.
        token: station token.
        timeout_s: longest time connecting may take [s].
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
                # a short link that sends no heartbeats: ask for a timeout longer than its
                # longest wait
                hello = p.Hello(role="api", token=self._token, name="api", subscribe=subscribe,
                                timeout_s=ACCEPT_WAIT_S + 5.0)  # fmt: skip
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

    async def _publish(self, ws: ClientConnection, *messages: p.Message) -> None:
        for msg in messages:
            await ws.send(p.encode(self._stamp(msg)))

    async def _send(self, *messages: p.Message) -> None:
        async with self._connect([]) as ws:
            await self._publish(ws, *messages)

    def _stamp(self, msg: p.Message) -> p.Message:
        msg.seq = self._seq
        msg.t_mono = p.now()
        self._seq += 1
        return msg

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Ask the station to run the session; return once its session service accepted it
        (and marked it running). Refused while the robot reports a latched stop for
        :data:`STOP_CHECK_S` (no robot state at all: not checked here; a latched robot
        refuses the session itself).

        Raises:
            StationUnavailableError: relay unreachable, :data:`STOP_LATCHED`, the station
                refused the session or did not answer within :data:`ACCEPT_WAIT_S`.
        """
        sid = command.session_id
        async with self._connect(["robot.state", "session.event"]) as ws:
            clear, states = await _watch(
                ws, STOP_CHECK_S, lambda m: isinstance(m, p.RobotState) and not _stopped(m)
            )
            if clear is None and states:
                raise StationUnavailableError(STOP_LATCHED)
            await self._publish(ws, p.StartSession(
                session_id=sid, patient_id=command.patient_id, mode=command.mode,  # type: ignore[arg-type]
                path=command.path, passes=command.passes, by=command.by[:64],
                **timing_of(command.options),
            ))  # fmt: skip
            answer, _ = await _watch(ws, ACCEPT_WAIT_S, lambda m: _answers_start(m, sid))
        if answer is None:
            raise StationUnavailableError(
                f"the station's session service did not accept session {sid} within "
                f"{ACCEPT_WAIT_S:g} s (is the recorder running?)"
            )
        if isinstance(answer, p.CommandRefused):
            raise StationUnavailableError(f"the station refused the session: {answer.reason}")
        return {"relay": self.url}

    async def _send_until_end(self, msg: p.Message, session_id: int) -> bool:
        async with self._connect(["session.event"]) as ws:
            await self._publish(ws, msg)
            end, _ = await _watch(
                ws, END_WAIT_S,
                lambda m: isinstance(m, p.SessionEnd) and m.session_id == session_id,
            )  # fmt: skip
        return end is not None

    async def stop_session(self, session_id: int, by: str) -> bool:
        """Stop the session; ``True`` once the station ended it (the running pass stored
        ``stopped``) within :data:`END_WAIT_S`."""
        return await self._send_until_end(p.SessionStop(session_id=session_id, by=by[:64]),
                                          session_id)  # fmt: skip

    async def pause(self, session_id: int, by: str) -> None:
        """Hold the arm still (the pass's clock stops)."""
        await self._send(p.Pause(session_id=session_id, reason=f"paused by {by}"[:2000]))

    async def resume(self, session_id: int, by: str) -> None:
        """Follow the classifier again."""
        await self._send(p.Resume(session_id=session_id))

    async def emergency_stop(self, session_id: int, by: str) -> bool:
        """Latch the robot's emergency stop (sent first, waits for nothing); ``True`` once
        the session service ended the session (the running pass stored ``interrupted``, the
        session ``emergency_stopped``) within :data:`END_WAIT_S`."""
        reason = f"emergency stop by {by}, session {session_id}"[:2000]
        return await self._send_until_end(p.Estop(reason=reason), session_id)

    async def reset_estop(self, by: str) -> bool:
        """Send ``estop_reset`` (clears the robot's latched emergency and protective stops
        without moving the arm); ``True`` once a robot state reports no stop within
        :data:`ESTOP_CONFIRM_S`, ``False`` if none did (no robot, or it is still stopping)."""
        async with self._connect(["robot.state"]) as ws:
            await self._publish(ws, p.EstopReset(by=by[:64]))
            clear, _ = await _watch(
                ws, ESTOP_CONFIRM_S, lambda m: isinstance(m, p.RobotState) and not _stopped(m)
            )
        return clear is not None

    async def move_to(self, x: float, y: float, by: str) -> None:
        """Ask the robot to bring the handle to ``(x, y)`` [m].

        Raises:
            StationUnavailableError: relay unreachable, or the robot refused the move
                within :data:`STOP_CHECK_S`.
        """
        async with self._connect(["session.event"]) as ws:
            await self._publish(ws, p.MoveTo(x=x, y=y, by=by[:64]))
            refused, _ = await _watch(
                ws, STOP_CHECK_S,
                lambda m: isinstance(m, p.CommandRefused) and m.command == "move_to",
            )  # fmt: skip
        if isinstance(refused, p.CommandRefused):
            raise StationUnavailableError(f"the robot refused the move: {refused.reason}")


def _answers_start(msg: p.Message, session_id: int) -> bool:
    """The session service's acceptance of ``session_id`` or a refusal of it."""
    if isinstance(msg, p.SessionStart):
        return msg.session_id == session_id
    return (
        isinstance(msg, p.CommandRefused)
        and msg.session_id == session_id
        and msg.command in ("start_session", "session_start", "mode")
    )


def station_from_settings(settings: LiveSettings) -> LiveStationClient | None:
    """The API's station link for the relay of ``settings``; ``None`` without a station token
    (then the API answers 503 to session start)."""
    token = settings.station_token.get_secret_value()
    return LiveStationClient(settings.relay_url, token) if token else None
