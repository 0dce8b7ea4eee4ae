"""The MyoReach REST API (FastAPI): accounts, patients, sessions, progress, exports."""

from myoreach.api.app import API_PREFIX, create_app
from myoreach.api.settings import ApiSettings
from myoreach.api.station import NoStation, StartCommand, StationClient, StationUnavailableError

__all__ = [
    "API_PREFIX",
    "ApiSettings",
    "NoStation",
    "StartCommand",
    "StationClient",
    "StationUnavailableError",
    "create_app",
]
