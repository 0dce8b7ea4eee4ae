"""``myoreach api``: run the REST API server (uvicorn)."""

from __future__ import annotations

import logging
from typing import Annotated

import typer


def api(
    host: Annotated[str | None, typer.Option(help="Interface (default MYOREACH_API_HOST)")] = None,
    port: Annotated[int | None, typer.Option(help="Port (default MYOREACH_API_PORT)")] = None,
) -> None:
    """Serve the REST API (docs at /docs). Binds to 127.0.0.1 unless told otherwise.

    With a station token (``MYOREACH_STATION_TOKEN``, set by ``myoreach up``), session start,
    stop and emergency stop are forwarded to the station's relay (``MYOREACH_RELAY_*``).
    """
    import uvicorn
    from pydantic import ValidationError
    from rich.console import Console

    from myoreach.api import ApiSettings, create_app
    from myoreach.live.settings import LiveSettings
    from myoreach.live.station_client import station_from_settings

    try:
        settings = ApiSettings()
        updates = {k: v for k, v in (("api_host", host), ("api_port", port)) if v is not None}
        settings = ApiSettings.model_validate({**settings.model_dump(), **updates})
        station = station_from_settings(LiveSettings())
    except (ValidationError, ValueError) as exc:
        Console(stderr=True).print(f"[red]error:[/red] bad settings: {exc}")
        raise typer.Exit(code=1) from None
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    uvicorn.run(
        create_app(settings, station=station),
        host=settings.api_host,
        port=settings.api_port,
        access_log=False,
    )


def register(app: typer.Typer) -> None:
    """Add ``myoreach api`` to ``app``."""
    app.command("api")(api)
