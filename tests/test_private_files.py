"""The data directory is owner-only: fixed when found looser, private for what comes later."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.lstat().st_mode)


def test_a_loose_data_directory_is_made_private_and_new_files_start_private(
    tmp_path: Path,
) -> None:
    """In a child process (the umask is per process): a 0755 directory with a 0644
    database, WAL and model, a 0775 sub-directory and a link; then SQLite writes anew."""
    root = tmp_path / "data"
    (root / "models").mkdir(parents=True)
    for name in ("myoreach.db", "myoreach.db-wal", "models/m1.npz"):
        (root / name).write_bytes(b"x")
        os.chmod(root / name, 0o644)
    os.chmod(root, 0o755)
    os.chmod(root / "models", 0o775)
    outside = tmp_path / "outside.txt"
    outside.write_text("not ours")
    os.chmod(outside, 0o644)
    (root / "link").symlink_to(outside)
    code = (
        "import sqlite3, sys; from pathlib import Path\n"
        "from myoreach.settings import Settings\n"
        "s = Settings(data_dir=Path(sys.argv[1]))\n"
        "s.ensure_data_dir()\n"
        "c = sqlite3.connect(Path(sys.argv[1]) / 'new.db'); c.execute('PRAGMA journal_mode=WAL')\n"
        "c.execute('create table t (x)'); c.execute('insert into t values (1)'); c.commit()\n"
        "logs = Path(sys.argv[1]) / 'logs'; logs.mkdir(); (logs / 'a.log').write_text('l')\n"
        "wal = Path(sys.argv[1]) / 'new.db-wal'\n"
        "print(oct(wal.stat().st_mode & 0o777))  # while open (SQLite removes it at close)"
    )
    out = subprocess.run([sys.executable, "-c", code, str(root)], capture_output=True,
                         text=True, timeout=60, check=True)  # fmt: skip
    assert out.stdout.strip() == "0o600"  # SQLite's WAL, written after the fix
    assert _mode(root) == 0o700 and _mode(root / "models") == 0o700
    for name in ("myoreach.db", "myoreach.db-wal", "models/m1.npz", "new.db", "logs/a.log"):
        assert _mode(root / name) == 0o600, name
    assert _mode(root / "logs") == 0o700
    assert _mode(outside) == 0o644  # a link is not followed out of the directory


def test_a_short_jwt_secret_is_refused_and_the_first_admin_file_is_0600(tmp_path: Path) -> None:
    from myoreach.api import ApiSettings
    from myoreach.api.accounts import FIRST_ADMIN_PASSWORD_FILE, ensure_first_admin
    from myoreach.services.access_settings import JWT_SECRET_FILE, resolve_jwt_secret
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    for short in ("x", "y" * 31):
        with pytest.raises(ValidationError, match="at least 32 bytes"):
            ApiSettings(data_dir=tmp_path, jwt_secret=short)
    (tmp_path / JWT_SECRET_FILE).write_text("short")
    with pytest.raises(ValueError, match="fewer than 32 bytes"):
        resolve_jwt_secret(ApiSettings(data_dir=tmp_path))
    # a password file left by an earlier install, readable by all, is rewritten 0600
    old = tmp_path / FIRST_ADMIN_PASSWORD_FILE
    old.write_text("old\n")
    os.chmod(old, 0o644)
    settings = ApiSettings(data_dir=tmp_path, jwt_secret="s" * 40, argon2_time_cost=1,
                           argon2_memory_kib=1024)  # fmt: skip
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    try:
        with make_session_factory(engine)() as db:
            password = ensure_first_admin(db, settings)
    finally:
        engine.dispose()
    assert password is not None and old.read_text().strip() == password
    assert _mode(old) == 0o600
