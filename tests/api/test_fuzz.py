"""Property-based fuzzing of the whole API from its OpenAPI schema (schemathesis), over a
real server: no 5xx, responses match the documented schemas, status codes and media types."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from myoreach.api import ApiSettings, create_app

from .conftest import LiveServer, start_server
from .seed import add_patient, add_session, add_time_series, metrics_row
from .test_sessions import RecordingStation


def _schema() -> dict:
    """The OpenAPI document of the app (built without serving it; the tests below call the
    live server, which runs the same code)."""
    with tempfile.TemporaryDirectory() as tmp:
        return create_app(ApiSettings(data_dir=Path(tmp), jwt_secret="x" * 40)).openapi()


schema = schemathesis.openapi.from_dict(_schema())
# Bounded: explicit examples + 12 generated cases per operation; the exhaustive coverage
# phase (hundreds of boundary cases per operation) is left to a manual `schemathesis run`.
schema.config.phases.coverage.enabled = False


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server of its own, with a station that accepts commands (start answers 200)."""
    srv, server, thread = start_server(tmp_path_factory.mktemp("fuzz"), station=RecordingStation())
    yield srv
    server.should_exit = True
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def seeded(live: LiveServer) -> str:
    """Some data for the fuzzer to find (ids from 1 exist); returns the server URL."""
    pid = add_patient(live.db, "FUZZ-1")
    sid = add_session(live.db, pid, trial_metrics=[metrics_row(0.5, 0.9, 1.1, -2.0, 0.9)])
    add_time_series(live.db, sid, seconds=0.5)
    return live.url


@pytest.mark.slow
@schema.parametrize()
@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_fuzz(case, seeded: str, admin_token: str) -> None:
    case.call_and_validate(
        base_url=seeded,
        headers={"Authorization": f"Bearer {admin_token}"},
        checks=[
            not_a_server_error,
            response_schema_conformance,
            status_code_conformance,
            content_type_conformance,
        ],
    )
