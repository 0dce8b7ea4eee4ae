"""The API's link to the training station (relay + robot), as a small protocol.

The live pipeline (``myoreach.live``) provides the real implementation; until one is
plugged in, :class:`NoStation` answers "no station connected". The API always records the
session row and a session event first, then forwards the command.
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
        session_id: Row id in ``sessions``; the station writes its samples under this id.
        patient_id: Row id in ``patients`` (the station may load the patient's models).
        mode: ``"open-loop"`` or ``"closed-loop"``.
        path: Task path name (``"circle"``, ``"co-ptp"``, ``"sine1"``, ``"sine2"``...).
        options: Free options passed through from the request.
    """

    session_id: int
    patient_id: int
    mode: str
    path: str
    options: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class StationClient(Protocol):
    """Commands the API forwards to a station. Methods are coroutines run on the API's
    event loop; they must return promptly (acknowledge, not wait for the session's end)."""

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Start ``command.session_id``; return station info stored in ``sessions.station``.

        Raises:
            StationUnavailableError: the station is absent or refused the command.
        """
        ...

    async def stop_session(self, session_id: int) -> None:
        """Stop the session normally (robot decelerates and holds)."""
        ...

    async def emergency_stop(self, session_id: int) -> None:
        """Emergency stop: the robot halts at once, whatever the session state."""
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


class NoStation:
    """Default station client: nothing is connected."""

    message = "no station connected: start the live pipeline (myoreach up) and retry"

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        """Always refuse."""
        raise StationUnavailableError(self.message)

    async def stop_session(self, session_id: int) -> None:
        """Always refuse (the API still marks the session stopped)."""
        raise StationUnavailableError(self.message)

    async def emergency_stop(self, session_id: int) -> None:
        """Always refuse (the API still marks the session emergency-stopped)."""
        raise StationUnavailableError(self.message)

    async def reset_estop(self, by: str) -> bool:
        """Always refuse."""
        raise StationUnavailableError(self.message)
