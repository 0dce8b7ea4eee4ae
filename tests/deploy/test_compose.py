"""docker-compose.yml stays true to the CLI: every service runs a real ``myoreach`` command.

There is no Docker engine on the test machines, so the file is checked statically and each
service's command line is run with ``--help`` through the real console script.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[2]

COMPOSE = REPO_ROOT / "docker-compose.yml"
MYOREACH = Path(sys.executable).parent / "myoreach"
EXPECTED = {"relay", "robot", "host", "virtual-patient", "recorder", "api", "dashboard"}


def _services() -> dict[str, dict]:
    return yaml.safe_load(COMPOSE.read_text())["services"]


def _interpolate(arg: str) -> str:
    """Resolve compose's ``${VAR:-default}`` with the default, as an unset variable would."""
    return re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", arg)


def test_every_station_process_is_a_service():
    assert set(_services()) >= EXPECTED


def test_services_share_one_image_and_the_data_volume():
    services = _services()
    images = {s.get("image") for s in services.values()}
    assert images == {"myoreach:latest"}
    for name, svc in services.items():
        assert "myoreach-data:/data" in svc["volumes"], name
        assert svc["environment"]["MYOREACH_DATA_DIR"] == "/data", name


def test_published_ports_are_loopback_only():
    for name, svc in _services().items():
        for port in svc.get("ports", []):
            assert str(port).startswith("127.0.0.1:"), f"{name} publishes {port} beyond loopback"


@pytest.mark.parametrize("name", sorted(EXPECTED | {"migrate"}))
def test_service_command_is_a_real_cli_command(name: str):
    command = [_interpolate(a) for a in _services()[name]["command"]]
    env = {k: v for k, v in os.environ.items() if not k.startswith("MYOREACH_")}
    proc = subprocess.run(
        [str(MYOREACH), *command, "--help"], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "Usage:" in proc.stdout


def test_only_the_relay_holds_the_station_secret_each_service_its_own_credential():
    """A service's credential names its process, and ``myoreach station-credentials``
    prints exactly the variables the file asks for, each for that process's roles."""
    from myoreach.live.credentials import PROCESS_ROLES, credential_roles

    services = _services()
    wanted = {}
    for name in EXPECTED:
        token = services[name]["environment"].get("MYOREACH_STATION_TOKEN", "")
        m = re.fullmatch(r"\$\{([A-Z_]+):\?[^}]*\}", token)
        assert m, (name, token)
        wanted[name] = m.group(1)
    assert wanted.pop("relay") == "MYOREACH_STATION_TOKEN"
    assert "MYOREACH_STATION_TOKEN" not in services["migrate"].get("environment", {})
    secret = "a-station-secret-of-enough-length-0123456789"
    out = subprocess.run(
        [str(MYOREACH), "station-credentials"],
        env={**os.environ, "MYOREACH_STATION_TOKEN": secret},
        capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    printed = dict(line.split("=", 1) for line in out.stdout.splitlines())
    assert set(wanted.values()) == set(printed), (wanted, printed)
    process_of = {"virtual-patient": "sensor"}
    for service, var in wanted.items():
        process = process_of.get(service, service)
        assert credential_roles(secret, printed[var]) == set(PROCESS_ROLES[process]), service
    no_secret = subprocess.run(
        [str(MYOREACH), "station-credentials"],
        env={**os.environ, "MYOREACH_STATION_TOKEN": ""},
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert no_secret.returncode == 2 and "no station secret" in no_secret.stderr
