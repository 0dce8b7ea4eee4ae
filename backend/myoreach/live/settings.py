"""Settings of the live processes (relay and its peers), env prefix ``MYOREACH_``."""

from __future__ import annotations

from pydantic import Field, SecretStr

from myoreach.settings import Settings


class LiveSettings(Settings):
    """Settings shared by the relay and every peer of one station.

    Attributes:
        relay_host: address the relay binds to / peers connect to (loopback by default).
        relay_port: TCP port of the relay (0 = pick a free one, for tests).
        station_token: shared secret every peer presents in its hello; empty = not configured.
        max_frame_bytes: largest frame the relay accepts; larger ones are refused [bytes].
        heartbeat_s: application heartbeat interval [s].
        heartbeat_timeout_s: silence after which a peer (or the relay) counts as lost [s].
        hello_timeout_s: time a new connection has to authenticate [s].
        queue_size: frames held per subscriber queue (drop-oldest and lossless queues).
        lsl_config: path of the ``lsl_api.cfg`` to use; empty = the machine-local one this
            package writes into ``data_dir``.
    """

    relay_host: str = "127.0.0.1"
    relay_port: int = Field(default=8765, ge=0, le=65535)
    station_token: SecretStr = SecretStr("")
    max_frame_bytes: int = Field(default=1 << 20, gt=64)
    heartbeat_s: float = Field(default=0.05, gt=0.0)
    heartbeat_timeout_s: float = Field(default=0.15, gt=0.0)
    hello_timeout_s: float = Field(default=2.0, gt=0.0)
    queue_size: int = Field(default=256, gt=0)
    lsl_config: str = ""

    @property
    def relay_url(self) -> str:
        """WebSocket URL of the relay."""
        return f"ws://{self.relay_host}:{self.relay_port}"
