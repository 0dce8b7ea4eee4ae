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
            Safety does not rest on it (the robot treats an intent older than its 200 ms
            deadline as rest, and a closed connection is seen at once), so it is set to ride
            out a busy machine's scheduling delays without dropping healthy peers.
        max_peer_timeout_s: longest silence timeout a peer may ask for in its hello [s].
        hello_timeout_s: time a new connection has to authenticate [s].
        queue_size: frames held per subscriber queue (drop-oldest and urgent FIFOs).
        journal_frames: most frames the relay's journal holds (for the recorder's resume).
        journal_bytes: most frame bytes the relay's journal holds [bytes].
        journal_max_lag_s: a journal subscriber whose next frame is older than this is
            disconnected (it resumes from the journal when it comes back) [s].
        lsl_config: path of the ``lsl_api.cfg`` to use; empty = the machine-local one this
            package writes into ``data_dir``.
        station_id: name of this station in the sessions it records; a restarted recorder
            closes the sessions of its station that a crash left running.
        realtime_nice: nice value the time-critical processes (relay, robot, host, sensor)
            ask for at start-up (:mod:`myoreach.live.priority`; 0 = the normal priority).
        virtual_seed: which simulated person the virtual patient is (its profile, its
            noise, its behaviour): 0 is the station's ``VIRTUAL-1``; another seed is another
            person with a code and a trained model of its own (``VIRTUAL-1-S<seed>``), for
            measurements over several virtual patients.
    """

    relay_host: str = "127.0.0.1"
    relay_port: int = Field(default=8765, ge=0, le=65535)
    station_token: SecretStr = SecretStr("")
    max_frame_bytes: int = Field(default=1 << 20, gt=64)
    heartbeat_s: float = Field(default=0.2, gt=0.0, le=10.0)
    heartbeat_timeout_s: float = Field(default=2.0, gt=0.0, le=60.0)
    max_peer_timeout_s: float = Field(default=10.0, gt=0.0, le=600.0)
    hello_timeout_s: float = Field(default=2.0, gt=0.0)
    queue_size: int = Field(default=256, gt=0)
    journal_frames: int = Field(default=65_536, gt=0)
    journal_bytes: int = Field(default=64 << 20, gt=0)
    journal_max_lag_s: float = Field(default=60.0, gt=0.0)
    lsl_config: str = ""
    station_id: str = Field(default="main", min_length=1, max_length=64)
    realtime_nice: int = Field(default=-10, ge=-20, le=0)
    virtual_seed: int = Field(default=0, ge=0, le=9999)

    @property
    def relay_url(self) -> str:
        """WebSocket URL of the relay."""
        return f"ws://{self.relay_host}:{self.relay_port}"
