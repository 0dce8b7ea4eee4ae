"""Per-role station credentials: what each process may say it is on the relay.

The station has one secret (``LiveSettings.station_token``), held by the relay and by whoever
starts the station. Each process gets instead a credential derived from it for the roles it
plays (:func:`role_credential`): ``mr1:<roles>:<HMAC-SHA256(secret, roles)>``. The relay
accepts a hello only when its credential names the hello's role (:func:`credential_roles`),
so the sensor's credential cannot say hello as ``host`` and drive intents, and the relay then
lets each role publish only its own message types. The station secret itself stands for
every role (for ``myoreach session`` and tests run by the operator who holds it).
"""

from __future__ import annotations

import base64
import hashlib
import hmac
from collections.abc import Iterable
from typing import Final

from myoreach.protocol import ROLES

PREFIX: Final[str] = "mr1"

#: The roles each station process plays (the dashboard also records EMG for calibrations).
PROCESS_ROLES: Final[dict[str, tuple[str, ...]]] = {
    "robot": ("robot",),
    "host": ("host",),
    "sensor": ("sensor",),
    "recorder": ("recorder",),
    "api": ("api",),
    "dashboard": ("dashboard", "recorder"),
}


class CredentialError(ValueError):
    """A credential cannot be made as asked (no secret, an unknown role)."""


def _mac(secret: str, roles: str) -> str:
    digest = hmac.new(secret.encode(), f"myoreach relay roles {roles}".encode(), hashlib.sha256)
    return base64.urlsafe_b64encode(digest.digest()).rstrip(b"=").decode()


def role_credential(secret: str, roles: Iterable[str]) -> str:
    """The credential for ``roles`` derived from the station ``secret``.

    Raises:
        CredentialError: empty secret, no role, or a role the relay does not know.
    """
    names = sorted(set(roles))
    if not secret:
        raise CredentialError("no station secret (MYOREACH_STATION_TOKEN) to derive from")
    unknown = [r for r in names if r not in ROLES]
    if not names or unknown:
        raise CredentialError(f"roles must be among {', '.join(ROLES)}, got {names}")
    joined = ",".join(names)
    return f"{PREFIX}:{joined}:{_mac(secret, joined)}"


def credential_roles(secret: str, credential: str) -> frozenset[str]:
    """The roles ``credential`` stands for under the station ``secret``: every role for the
    secret itself, those it names when its MAC is right, none otherwise (compared in
    constant time)."""
    if secret and hmac.compare_digest(credential.encode(), secret.encode()):
        return frozenset(ROLES)
    parts = credential.split(":")
    if len(parts) != 3 or parts[0] != PREFIX or not secret:
        return frozenset()
    _, joined, mac = parts
    if not hmac.compare_digest(mac.encode(), _mac(secret, joined).encode()):
        return frozenset()
    return frozenset(r for r in joined.split(",") if r in ROLES)
