from pathlib import Path

import pytest
from pydantic import ValidationError

from myoreach.settings import Settings


def test_default_database_is_sqlite_under_data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path / "d"))
    s = Settings()
    assert s.data_dir == (tmp_path / "d").resolve()
    assert s.database_url == f"sqlite:///{(tmp_path / 'd' / 'myoreach.db').resolve()}"


def test_database_url_from_env(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("MYOREACH_DATABASE_URL", "postgresql+psycopg://u@h/db")
    assert Settings().database_url == "postgresql+psycopg://u@h/db"


def test_invalid_mains_rejected(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("MYOREACH_MAINS_HZ", "-5")
    with pytest.raises(ValidationError):
        Settings()
