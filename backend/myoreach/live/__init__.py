"""The live pipeline: wire protocol, relay, peers, EMG sources and the station processes."""

from myoreach.live.peer import Peer, PeerAuthError
from myoreach.live.relay import Relay, RelayConfigError
from myoreach.live.settings import LiveSettings
from myoreach.protocol import PROTOCOL_VERSION, ProtocolError, decode, encode

__all__ = [
    "PROTOCOL_VERSION",
    "LiveSettings",
    "Peer",
    "PeerAuthError",
    "ProtocolError",
    "Relay",
    "RelayConfigError",
    "decode",
    "encode",
]
