"""``myoreach user create`` and the settings of ``myoreach api``."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from sqlalchemy import select
from typer.testing import CliRunner

from myoreach.api import ApiSettings
from myoreach.cli.main import app
from myoreach.services.access_settings import resolve_jwt_secret
from myoreach.services.passwords import verify_password
from myoreach.storage import User, make_engine, make_session_factory


def _users(url: str) -> list[User]:
    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as db:
            return list(db.scalars(select(User)))
    finally:
        engine.dispose()


def test_user_create(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the CLI hashes with the API's configured argon2 cost; keep it cheap here
    monkeypatch.setenv("MYOREACH_ARGON2_TIME_COST", "1")
    monkeypatch.setenv("MYOREACH_ARGON2_MEMORY_KIB", "1024")
    monkeypatch.setenv("MYOREACH_ARGON2_PARALLELISM", "1")
    url = f"sqlite:///{tmp_path / 'u.db'}"
    runner = CliRunner()
    args = [
        "user",
        "create",
        "--username",
        "dr.lee",
        "--role",
        "admin",
        "--password-stdin",
        "--url",
        url,
    ]
    r = runner.invoke(app, args, input="a-long-secret-pw\n")
    assert r.exit_code == 0, r.output
    (user,) = _users(url)
    assert user.username == "dr.lee" and user.role == "admin" and user.active
    assert user.password_hash.startswith("$argon2id$v=19$m=1024,t=1,p=1$")
    assert "a-long-secret-pw" not in user.password_hash
    assert verify_password(user.password_hash, "a-long-secret-pw")
    assert not verify_password(user.password_hash, "a-long-secret-pX")
    # duplicate, bad role, short password, no --password-stdin: exit 1, nothing changes
    for bad_args, stdin in (
        (args, "another-long-pw\n"),
        (
            [
                "user",
                "create",
                "--username",
                "x.y.z",
                "--role",
                "root",
                "--password-stdin",
                "--url",
                url,
            ],
            "another-long-pw\n",
        ),
        (["user", "create", "--username", "short", "--password-stdin", "--url", url], "abc\n"),
        (["user", "create", "--username", "nostdin", "--url", url], ""),
    ):
        r = runner.invoke(app, bad_args, input=stdin)
        assert r.exit_code == 1, r.output
        assert "error" in r.output and "Traceback" not in r.output
    assert [u.username for u in _users(url)] == ["dr.lee"]


def test_user_list_set_role_deactivate_reset_and_revoke(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MYOREACH_ARGON2_TIME_COST", "1")
    monkeypatch.setenv("MYOREACH_ARGON2_MEMORY_KIB", "1024")
    monkeypatch.setenv("MYOREACH_ARGON2_PARALLELISM", "1")
    url = f"sqlite:///{tmp_path / 'u.db'}"
    runner = CliRunner()

    def run(*args: str, stdin: str = "") -> str:
        r = runner.invoke(app, ["user", *args, "--url", url], input=stdin)
        assert r.exit_code == 0, r.output
        return r.output

    run("create", "--username", "boss", "--role", "admin", "--password-stdin",
        stdin="a-long-secret-pw\n")  # fmt: skip
    run("create", "--username", "dr.lee", "--password-stdin", stdin="a-long-secret-pw\n")
    listing = run("list")
    assert "boss" in listing and "dr.lee" in listing and "clinician" in listing
    run("set-role", "--username", "dr.lee", "--role", "admin")
    run("deactivate", "--username", "dr.lee")
    run("reset-password", "--username", "dr.lee", "--password-stdin", stdin="another-secret\n")
    run("revoke", "--username", "dr.lee")
    users = {u.username: u for u in _users(url)}
    lee = users["dr.lee"]
    assert (lee.role, lee.active, lee.token_version) == ("admin", False, 4)
    assert verify_password(lee.password_hash, "another-secret")
    run("activate", "--username", "dr.lee")
    run("deactivate", "--username", "boss")  # dr.lee is an active admin now
    # refused, nothing changed: the last active admin, an unknown name, a bad role
    for bad in (["deactivate", "--username", "dr.lee"], ["revoke", "--username", "nobody"],
                ["set-role", "--username", "dr.lee", "--role", "root"]):  # fmt: skip
        r = runner.invoke(app, ["user", *bad, "--url", url])
        assert r.exit_code == 1 and "error" in r.output and "Traceback" not in r.output, r.output
    users = {u.username: u for u in _users(url)}
    assert (users["dr.lee"].role, users["dr.lee"].active) == ("admin", True)
    assert users["boss"].active is False


def test_jwt_secret_generated_once_with_mode_0600(tmp_path: Path) -> None:
    settings = ApiSettings(data_dir=tmp_path)
    secret = resolve_jwt_secret(settings)
    path = tmp_path / "jwt_secret"
    assert len(secret) >= 64 and path.read_text() == secret
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert resolve_jwt_secret(ApiSettings(data_dir=tmp_path)) == secret
    assert resolve_jwt_secret(ApiSettings(data_dir=tmp_path, jwt_secret="g" * 32)) == "g" * 32


def test_api_settings_defaults(tmp_path: Path) -> None:
    s = ApiSettings(data_dir=tmp_path)
    assert s.api_host == "127.0.0.1"
    assert s.token_lifetime_s == 900.0
    assert s.cors_origins == []


def test_bench_export_runs() -> None:
    r = CliRunner().invoke(app, ["bench", "export", "--minutes", "0.1", "--no-http"])
    assert r.exit_code == 0, r.output
    for name in ("csv", "json", "edf", "baseline: load all EMG", "× baseline"):
        assert name in r.output
    assert "12000 EMG samples" in r.output  # 6 s at 2 kHz
