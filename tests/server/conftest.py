"""Fixtures of the server tests: an app on a temporary data dir, started by TestClient."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import Settings


def make_client(data_dir: Path, **settings) -> TestClient:
    """The app without the 3-D view and the plot worker unless asked (they take seconds)."""
    options = {"viewer": False, "plot_worker": False, **settings}
    return TestClient(create_app(Settings(data_dir=data_dir, **options)))


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with make_client(tmp_path) as test_client:
        yield test_client


@pytest.fixture
def new_session(client: TestClient) -> Callable[..., dict]:
    def create(world: str = "mountain-car", learner: str = "hedger", **parameters) -> dict:
        body = {"world": world, "learner": learner, "parameters": parameters or None}
        answer = client.post("/api/sessions", json=body)
        assert answer.status_code == 201, answer.text
        return answer.json()

    return create


def receive_until(ws, predicate: Callable[[dict], bool], limit: float = 10.0) -> dict:
    """The first server message that satisfies predicate (fails after limit seconds)."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        message = json.loads(ws.receive_text())
        if predicate(message):
            return message
    raise AssertionError("no such message within the limit")


def wait_job(client: TestClient, session_id: str, job_id: str, limit: float = 120) -> dict:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        job = client.get(f"/api/sessions/{session_id}/jobs/{job_id}").json()
        if job["state"] != "running":
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still running after {limit} s")
