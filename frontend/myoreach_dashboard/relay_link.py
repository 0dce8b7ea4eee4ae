"""The dashboard's session events on the live relay, through the API's station client.

In relay mode the station's own processes do the work: the robot moves by the host's
intents, the station recorder stores robot samples, EMG, intents, trials and their metrics
for the session a ``session_start`` announces. :class:`RelayLink` tells them what the
dashboard's runner is doing, with :class:`myoreach.live.station_client.LiveStationClient`
(the same messages the REST API sends): ``session_start`` + ``trial_start``, ``trial_end``,
the next ``trial_start``, ``session_end``, and the emergency stop's ``estop`` followed by an
``interrupted`` trial end and the session end. Calls block until the messages are sent (one
short connection each, a few ms on the station's machine).
"""

from __future__ import annotations

import asyncio

from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live.settings import LiveSettings
from myoreach.live.station_client import LiveStationClient

__all__ = ["RelayLink", "StationUnavailableError"]


class RelayLink:
    """Synchronous session events for the runner (see module docstring).

    Args:
        url: relay URL.
        token: station token.
        timeout_s: longest time one command may take [s].

    Every method raises :class:`StationUnavailableError` when the relay cannot be reached.
    """

    def __init__(self, url: str, token: str, timeout_s: float = 2.0) -> None:
        self.client = LiveStationClient(url, token, timeout_s)

    @classmethod
    def from_settings(cls, settings: LiveSettings) -> RelayLink:
        """The link of ``settings`` (``MYOREACH_RELAY_*``, ``MYOREACH_STATION_TOKEN``).

        Raises:
            StationUnavailableError: no station token configured.
        """
        token = settings.station_token.get_secret_value()
        if not token:
            raise StationUnavailableError("no station token: set MYOREACH_STATION_TOKEN")
        return cls(settings.relay_url, token)

    def start_session(self, session_id: int, patient_id: int, mode: str, path: str) -> None:
        """``session_start`` (mode, path, patient) and the first ``trial_start``."""
        cmd = StartCommand(session_id=session_id, patient_id=patient_id, mode=mode, path=path)
        asyncio.run(self.client.start_session(cmd))

    def trial_end(self, session_id: int, status: str) -> None:
        """End the running pass (``interrupted`` makes the recorder store it so)."""
        asyncio.run(self.client.trial_end(session_id, status))

    def trial_start(self, session_id: int, index: int, path: str) -> None:
        """Start pass ``index`` on ``path``."""
        asyncio.run(self.client.trial_start(session_id, index, path))

    def session_end(self, session_id: int, status: str) -> None:
        """End the session (the recorder stops recording into it)."""
        asyncio.run(self.client.session_end(session_id, status))

    def emergency_stop(self, session_id: int) -> None:
        """``estop``, then (robot confirmed or 0.5 s) the interrupted trial and session end."""
        asyncio.run(self.client.emergency_stop(session_id))
