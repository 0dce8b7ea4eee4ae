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


def test_relay_mode_without_a_station_token_exits_1_with_a_message(
    tmp_path, monkeypatch, db_url
) -> None:
    monkeypatch.setenv("MYOREACH_DATABASE_URL", db_url)
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("MYOREACH_STATION", "relay")
    monkeypatch.delenv("MYOREACH_STATION_TOKEN", raising=False)
    result = CliRunner().invoke(app, ["dashboard", "serve"])
    assert result.exit_code == 1
    out = result.output.replace("\n", " ")
    assert "relay mode: no station token" in out and "Traceback" not in out


def test_relay_mode_app_drives_the_relay_station(tmp_path, db_url, monkeypatch) -> None:
    """``station = "relay"``: the app builds the RelayStation from LiveSettings, its runner
    mirrors the station's session service and synthesises no EMG of its own."""
    from pydantic import SecretStr

    from myoreach.live.settings import LiveSettings
    from myoreach_dashboard.app import DashboardApp
    from myoreach_dashboard.relay_station import RelayStation
    from myoreach_dashboard.settings import DashboardSettings
    from myoreach_dashboard.station_runner import StationSessionRunner

    from .conftest import free_port

    monkeypatch.setenv("MYOREACH_RELAY_PORT", str(free_port()))
    monkeypatch.setenv("MYOREACH_STATION_TOKEN", "tok")
    settings = DashboardSettings(data_dir=tmp_path, database_url=db_url, station="relay")
    app = DashboardApp(settings, grid=object())  # type: ignore[arg-type]
    try:
        assert isinstance(app.station, RelayStation) and app.relay is app.station
        assert app.station.url == LiveSettings(station_token=SecretStr("tok")).relay_url
        assert isinstance(app.runner, StationSessionRunner) and app.patient_emg is None
        assert "link to the station is down" in app.station_problem()  # no relay there
    finally:
        app.station.close()
