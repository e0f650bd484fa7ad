"""Property-based fuzz of the REST API from its own OpenAPI schema (schemathesis), against a
real `jaql serve` process."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import checks

from server.app import create_app
from server.settings import Settings
from tests.e2e.conftest import start_server

# The schema as the app documents it (building the app starts nothing).
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(viewer=False)).openapi())
OPERATIONS = {op.ok().label: op.ok() for op in SCHEMA.get_all_operations()}
EXAMPLES = 10  # per operation: bounded, so the suite stays quick
# No 5xx, and every answer as documented. Not "positive data acceptance": a request can fit
# the schema and still be refused for this world (a driver corridor does not have, say).
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_headers_conformance,
    checks.response_schema_conformance,
    checks.negative_data_rejection,
]


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    with start_server(tmp_path_factory.mktemp("fuzz"), viewer=False) as url:
        yield url


def call(url: str, method: str, path: str, body: dict | None = None) -> dict | None:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(
        f"{url}{path}", data=data, method=method, headers={"content-type": "application/json"}
    )
    try:
        with urllib.request.urlopen(request, timeout=30) as answer:
            text = answer.read()
    except urllib.error.HTTPError:
        return None
    return json.loads(text) if text else None


def live_session(url: str) -> str:
    """A line-car session for the fuzz to reach (random ids only ever find 404); made
    again when a fuzzed DELETE removed it."""
    for summary in call(url, "GET", "/api/sessions") or []:
        if summary["name"] == "fuzz target":
            return summary["id"]
    return call(url, "POST", "/api/sessions", {"world": "line-car", "name": "fuzz target"})["id"]


def quiesce(url: str, session_id: str) -> None:
    """Stop what a fuzzed call started: the real-time loop, a training job."""
    call(url, "POST", f"/api/sessions/{session_id}/stop", {})
    session = call(url, "GET", f"/api/sessions/{session_id}")
    job = session and session["job"]
    if job:
        call(url, "DELETE", f"/api/sessions/{session_id}/jobs/{job['id']}")
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (
            call(url, "GET", f"/api/sessions/{session_id}") or {}
        ).get("job"):
            time.sleep(0.05)


@pytest.mark.parametrize("label", sorted(OPERATIONS))
def test_no_server_error_and_no_schema_violation(label, studio):
    operation = OPERATIONS[label]
    target = live_session(studio)

    @given(case=operation.as_strategy())
    @settings(
        max_examples=EXAMPLES, deadline=None, database=None, suppress_health_check=list(HealthCheck)
    )
    def fuzz(case):
        if case.path_parameters and "session_id" in case.path_parameters:
            case.path_parameters["session_id"] = live_session(studio)
        try:
            case.call_and_validate(base_url=studio, checks=CHECKS, timeout=60)
        finally:
            quiesce(studio, live_session(studio))

    fuzz()
    assert target  # the fuzz reached a real session
