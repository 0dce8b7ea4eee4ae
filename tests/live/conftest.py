"""Fixtures of the live tests: relay settings on an ephemeral loopback port."""

from __future__ import annotations

import pytest
from pydantic import SecretStr

from myoreach.live.settings import LiveSettings

TOKEN = "station-secret"


@pytest.fixture
def live_settings(tmp_path) -> LiveSettings:
    """Relay on 127.0.0.1, port chosen by the OS, generous timeout for a loaded CI machine."""
    return LiveSettings(
        data_dir=tmp_path,
        relay_port=0,
        station_token=SecretStr(TOKEN),
        max_frame_bytes=64 * 1024,
        heartbeat_s=0.05,
        heartbeat_timeout_s=0.6,
        queue_size=64,
        realtime_nice=0,  # a process main run in the test runner leaves its priority alone
    )
