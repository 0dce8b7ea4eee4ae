"""Live commands refuse bad input with a message and a non-zero exit, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def live(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("MYOREACH_")}
    return subprocess.run(
        [sys.executable, "-m", "myoreach.live", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**base, **(env or {})},
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("relay",), "no station token"),
        (("robot-process",), "no station token"),
        (("session", "--mode", "open-loop"), "only --virtual-patient"),
        (("session", "--virtual-patient", "--path", "square"), "--path must be one of"),
        (("session", "--virtual-patient", "--mode", "fast"), "--mode must be one of"),
        (("session", "--virtual-patient", "--duration", "0"), "--duration must be in"),
    ],
)
def test_bad_input(args, message, tmp_path):
    r = live(*args, env={"MYOREACH_DATA_DIR": str(tmp_path)})
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_relay_cannot_listen(tmp_path):
    r = live(
        "relay",
        "--host",
        "203.0.113.7",
        "--port",
        "1",
        env={"MYOREACH_STATION_TOKEN": "x", "MYOREACH_DATA_DIR": str(tmp_path)},
    )
    assert r.returncode == 1
    assert "cannot listen" in r.stderr and "Traceback" not in r.stderr


def test_replay_to_absent_relay(tmp_path):
    import numpy as np

    from myoreach.recording import Recording, save_recording

    path = tmp_path / "r.npz"
    save_recording(
        path, Recording(emg=np.zeros((500, 11), np.float32), label=np.zeros(500, np.int8))
    )
    r = live(
        "replay",
        str(path),
        env={
            "MYOREACH_STATION_TOKEN": "x",
            "MYOREACH_RELAY_PORT": "9",
            "MYOREACH_DATA_DIR": str(tmp_path),
        },
    )
    assert r.returncode == 1
    assert "not reachable" in r.stderr and "Traceback" not in r.stderr


def test_host_without_registered_model(tmp_path):
    from myoreach.storage import upgrade_database

    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade_database(url)
    r = live(
        "host-process",
        "--patient-id",
        "5",
        env={
            "MYOREACH_STATION_TOKEN": "x",
            "MYOREACH_DATABASE_URL": url,
            "MYOREACH_DATA_DIR": str(tmp_path),
        },
    )
    assert r.returncode == 1
    assert "no active model for patient 5" in r.stderr and "Traceback" not in r.stderr
