"""The API's link to the training station (relay + robot + session service), as a protocol.

The live pipeline (``myoreach.live``) provides the real implementation; until one is
plugged in, :class:`NoStation` answers "no station connected". The station's session
service runs a started session's passes and ends it; the API plans sessions, asks the
station to start, stop, pause or resume them, and reads what the station stored.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable


class StationUnavailableError(RuntimeError):
    """No station is connected, or it did not accept the command."""


@dataclass(frozen=True)
class StartCommand:
    """What the station needs to start a session.

    Attributes:
        session_id: Row id in ``sessions`` (status ``planned``); the station marks it running
            and records under it.
        patient_id: Row id in ``patients`` (the host loads the patient's models).
        mode: ``"open-loop"`` or ``"closed-loop"``.
        path: Task path name (``"circle"``, ``"co-ptp"``, ``"sine1"``, ``"sine2"``...).
        passes: Number of passes over the path (1..20).
        by: Who asked (the audit log's actor).
        options: Free options passed through from the request.
    """

    session_id: int
    patient_id: int
    mode: str
    path: str
    passes: int = 1
    by: str = ""
    options: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class StationClient(Protocol):
    """Commands the API forwards to a station. Methods are coroutines run on the API's
    event loop; they return promptly (acknowledge, never wait for the session's end)."""

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Start ``command.session_id`` once the station's session service accepted it (it
        marks the session running); return station info.

        Raises:
            StationUnavailableError: the station is absent or refused the session.
        """
        ...

    async def stop_session(self, session_id: int, by: str) -> bool:
        """Stop the session: the running pass is stored ``stopped``, then the session.

        Returns:
            Whether the station ended the session (else the caller ends it).
        """
        ...

    async def emergency_stop(self, session_id: int, by: str) -> bool:
        """Emergency stop: the robot halts at once, whatever the session state.

        Returns:
            Whether the station ended the session (else the caller ends it).
        """
        ...

    async def pause(self, session_id: int, by: str) -> None:
        """Hold the arm still; the pass's clock stops."""
        ...

    async def resume(self, session_id: int, by: str) -> None:
        """Follow the classifier again after a pause."""
        ...

    async def reset_estop(self, by: str) -> bool:
        """Clear the robot's latched emergency or protective stop (a deliberate reset; it does
        not move the arm or start anything). ``by``: the user who asked.

        Returns:
            Whether the robot confirmed that no stop is latched any more.

        Raises:
            StationUnavailableError: the station is absent.
        """
        ...

    async def move_to(self, x: float, y: float, by: str) -> None:
        """Bring the handle to ``(x, y)`` [m] at the robot's homing speed (a deliberate move;
        the robot refuses it while a stop is latched or a pass runs).

        Raises:
            StationUnavailableError: the station is absent or refused the move.
        """
        ...


class NoStation:
    """Default station client: nothing is connected."""

    message = "no station connected: start the live pipeline (myoreach up) and retry"

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Always refuse."""
        raise StationUnavailableError(self.message)

    async def stop_session(self, session_id: int, by: str) -> bool:
        """Always refuse (the API still marks the session stopped)."""
        raise StationUnavailableError(self.message)

    async def emergency_stop(self, session_id: int, by: str) -> bool:
        """Always refuse (the API still marks the session emergency-stopped)."""
        raise StationUnavailableError(self.message)

    async def pause(self, session_id: int, by: str) -> None:
        """Always refuse."""
        raise StationUnavailableError(self.message)

    async def resume(self, session_id: int, by: str) -> None:
        """Always refuse."""
        raise StationUnavailableError(self.message)

    async def reset_estop(self, by: str) -> bool:
        """Always refuse."""
        raise StationUnavailableError(self.message)

    async def move_to(self, x: float, y: float, by: str) -> None:
        """Always refuse."""
        raise StationUnavailableError(self.message)
