"""``myoreach dashboard serve`` refuses bad settings and an unmigrated database, cleanly."""

from __future__ import annotations

from typer.testing import CliRunner

from myoreach.cli.main import app


def test_bad_port_exits_1_with_a_message() -> None:
    result = CliRunner().invoke(app, ["dashboard", "serve", "--port", "70000"])
    assert result.exit_code == 1
    assert "dashboard_port" in result.output and "Traceback" not in result.output


def test_unmigrated_database_exits_1_with_a_message(tmp_path, monkeypatch) -> None:
    url = f"sqlite:///{tmp_path / 'empty.db'}"
    monkeypatch.setenv("MYOREACH_DATABASE_URL", url)
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    result = CliRunner().invoke(app, ["dashboard", "serve"])
    assert result.exit_code == 1
    assert "myoreach db upgrade" in result.output.replace("\n", " ")
