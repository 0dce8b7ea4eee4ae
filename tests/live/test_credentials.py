"""Per-role station credentials, tried against the real relay: a process's credential lets
it say hello only as its own roles, a tampered or foreign one is refused, and ``myoreach up``
hands each child its own."""

from __future__ import annotations

import asyncio

import pytest

from myoreach import protocol as p
from myoreach.live.credentials import (
    PROCESS_ROLES,
    CredentialError,
    credential_roles,
    role_credential,
)
from myoreach.live.peer import Peer, PeerAuthError
from myoreach.live.relay import Relay

from .conftest import TOKEN


def test_a_credential_names_its_roles_and_only_the_secret_makes_one() -> None:
    sensor = role_credential(TOKEN, ["sensor"])
    assert sensor.startswith("mr1:sensor:") and TOKEN not in sensor
    assert credential_roles(TOKEN, sensor) == {"sensor"}
    assert credential_roles(TOKEN, role_credential(TOKEN, ("recorder", "dashboard"))) == {
        "dashboard", "recorder"}  # fmt: skip
    assert credential_roles(TOKEN, TOKEN) == set(p.ROLES)  # the secret: every role
    forged = sensor.replace("mr1:sensor:", "mr1:host,sensor:")  # another role, same MAC
    other_station = role_credential("another-station-secret", ["host"])
    for bad in (forged, other_station, "mr1:host:", "mr1:host", "", "host", TOKEN + "x"):
        assert credential_roles(TOKEN, bad) == frozenset(), bad
    with pytest.raises(CredentialError):
        role_credential(TOKEN, ["root"])
    with pytest.raises(CredentialError):
        role_credential("", ["host"])
    with pytest.raises(CredentialError):
        role_credential(TOKEN, [])
    assert set(PROCESS_ROLES) == {"robot", "host", "sensor", "recorder", "api", "dashboard"}


def test_the_relay_lets_a_credential_be_only_its_roles(live_settings) -> None:
    """The issue's reproduction: any holder of the station token could say hello as
    ``host`` and drive intents. The sensor's credential cannot."""

    async def hello(relay: Relay, role: str, token: str) -> str:
        peer = Peer(relay.url, role, token, timeout_s=0.6, reconnect=False)  # type: ignore[arg-type]
        task = asyncio.create_task(peer.run())
        welcome = asyncio.create_task(peer.wait_connected())
        try:
            done, _ = await asyncio.wait({task, welcome}, timeout=10,
                                         return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
            if welcome in done:
                return "welcome"
            if task in done and isinstance(task.exception(), PeerAuthError):
                return f"refused: {task.exception()}"
            return "no answer"
        finally:
            for t in (task, welcome):
                t.cancel()
            await asyncio.gather(task, welcome, return_exceptions=True)

    sensor = role_credential(TOKEN, PROCESS_ROLES["sensor"])
    dashboard = role_credential(TOKEN, PROCESS_ROLES["dashboard"])
    tries = {  # what is tried → (the hello's role, the credential presented)
        "sensor as sensor": ("sensor", sensor),
        "sensor as host": ("host", sensor),
        "sensor as robot": ("robot", sensor),
        "dashboard as dashboard": ("dashboard", dashboard),
        "dashboard as recorder": ("recorder", dashboard),
        "dashboard as host": ("host", dashboard),
        "the secret as host": ("host", TOKEN),
    }

    async def go() -> dict[str, str]:
        async with Relay(live_settings).running() as relay:
            return {what: await hello(relay, *hi) for what, hi in tries.items()}

    got = asyncio.run(go())
    for ok in ("sensor as sensor", "dashboard as dashboard", "dashboard as recorder",
               "the secret as host"):  # fmt: skip
        assert got[ok] == "welcome", got
    for refused in ("sensor as host", "sensor as robot", "dashboard as host"):
        assert got[refused].startswith("refused") and "not for role" in got[refused], got
