"""Settings of the dashboard process (env prefix ``MYOREACH_``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from myoreach.services.access_settings import AccessSettings


class DashboardSettings(AccessSettings):
    """Settings of ``myoreach dashboard``.

    It extends the access settings (:class:`~myoreach.services.access_settings.
    AccessSettings`), so log-in uses the API's password cost, throttling and Host check.

    Attributes:
        dashboard_host: Interface the clinician and patient screens bind to.
        dashboard_port: TCP port of the clinician dashboard.
        patient_screen_port: TCP port of the patient screen (a second browser view).
        idle_timeout_s: A logged-in clinician with no GUI activity for this long is logged
            out [s].
        trial_timeout_s: A trial that has not reached the end of its path after this long is
            stopped [s].
        station: Station behind the dashboard: ``sim`` = the sim server's ``RobotStation``
            in-process (force controller, safety limits, MuJoCo UR5); ``kinematic`` = the
            light kinematic stand-in (:class:`LocalStation`); ``relay`` = the live station
            behind its relay (``RelayStation``; relay URL and station token from
            ``myoreach.live.settings.LiveSettings``, i.e. ``MYOREACH_RELAY_*`` and
            ``MYOREACH_STATION_TOKEN``).
        follower_speed: Handle speed of the kinematic station when an intent is active [m/s].
        calibration_speedup: Protocol time per wall-clock time in the calibration wizard (1 in
            clinic; larger for demonstrations and tests).
    """

    dashboard_host: str = "127.0.0.1"
    dashboard_port: int = Field(default=8090, ge=1, le=65535)
    patient_screen_port: int = Field(default=8091, ge=1, le=65535)
    idle_timeout_s: float = Field(default=900.0, gt=0.0)
    trial_timeout_s: float = Field(default=120.0, gt=0.0)
    station: Literal["sim", "kinematic", "relay"] = "sim"
    follower_speed: float = Field(default=0.08, gt=0.0, le=0.5)
    calibration_speedup: float = Field(default=1.0, gt=0.0, le=100.0)
