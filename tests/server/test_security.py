"""Nothing let in, nothing unsafe: the access token, CORS, ids, the action clamp, overruns."""

from __future__ import annotations

import base64
import time

import numpy as np
import pytest
from starlette.websockets import WebSocketDisconnect

from learner.jaql import Actor, Decision
from server.sessions import SAFE, _safe_action
from server.settings import Settings
from tests.server.conftest import make_client


@pytest.fixture
def guarded(tmp_path):
    with make_client(tmp_path, token="s3cret-token") as client:
        yield client


def test_without_the_token_every_route_is_401(guarded):
    for path in ("/api/worlds", "/api/sessions", "/", "/static/js/main.js", "/openapi.json"):
        answer = guarded.get(path)
        assert answer.status_code == 401, path
        assert "token" in answer.json()["detail"]
    assert guarded.get("/api/worlds", headers={"Authorization": "Bearer wrong"}).status_code == 401


def test_the_token_as_header_query_or_cookie(guarded):
    bearer = {"Authorization": "Bearer s3cret-token"}
    assert guarded.get("/api/worlds", headers=bearer).status_code == 200
    page = guarded.get("/?token=s3cret-token")
    assert page.status_code == 200 and "jaql_token=s3cret-token" in page.headers["set-cookie"]
    assert "HttpOnly" in page.headers["set-cookie"]
    assert guarded.get("/api/worlds").status_code == 200  # the cookie carries it now


def test_websockets_need_the_token_too(guarded):
    bearer = {"Authorization": "Bearer s3cret-token"}
    sid = guarded.post("/api/sessions", json={"world": "line-car"}, headers=bearer).json()["id"]
    guarded.cookies.clear()
    with pytest.raises(WebSocketDisconnect) as refused:
        with guarded.websocket_connect(f"/api/sessions/{sid}/ws"):
            pass
    assert refused.value.code == 4401
    with guarded.websocket_connect(f"/api/sessions/{sid}/ws?token=s3cret-token") as ws:
        assert ws.receive_json()["type"] == "scene"


def test_binding_beyond_loopback_needs_a_token():
    with pytest.raises(ValueError, match="token"):
        Settings(host="0.0.0.0")
    assert Settings(host="0.0.0.0", token="t").token == "t"
    assert Settings().host == "127.0.0.1"


def test_cors_is_closed(client):
    answer = client.get("/api/worlds", headers={"Origin": "http://elsewhere.example"})
    assert "access-control-allow-origin" not in answer.headers
    preflight = client.options(
        "/api/sessions",
        headers={"Origin": "http://elsewhere.example", "Access-Control-Request-Method": "POST"},
    )
    assert "access-control-allow-origin" not in preflight.headers


def test_session_ids_hold_at_least_122_random_bits(client, new_session):
    ids = {new_session("line-car")["id"] for _ in range(5)}
    assert len(ids) == 5
    for sid in ids:
        assert len(base64.urlsafe_b64decode(sid + "==")) * 8 >= 122


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 7.0, -1e300])
def test_no_action_leaves_its_bounds_and_no_nan_reaches_a_world(client, new_session, bad):
    sid = new_session("mountain-car")["id"]
    session = client.app.state.store.get(sid)
    assert np.all(np.isfinite(_safe_action(np.array([bad]), session.env)))
    session.set_phase(2, "learner")
    session.agent.decide = lambda observation: Decision(np.array([bad]), Actor.LEARNER)
    with session.lock:
        action, actor = session.choose(time.monotonic())
        session.advance(action, actor, synchronous=True)
    taken = session.last_action[0]
    assert np.isfinite(taken) and -1.0 <= taken <= 1.0
    assert taken == (0.0 if not np.isfinite(bad) else np.clip(bad, -1, 1))


@pytest.mark.parametrize(("world", "safe"), [("mountain-car", "zero"), ("corridor", "policy")])
def test_a_decision_that_overruns_the_period_gets_the_safe_action(client, new_session, world, safe):
    sid = new_session(world)["id"]
    session = client.app.state.store.get(sid)
    session.set_phase(2, "learner")
    session.running = True

    def slow(observation):
        time.sleep(0.05)
        return Decision(np.array([1.0]), Actor.LEARNER)

    session.agent.decide = slow
    expected = session.safe_action()
    frames = session.tick(time.monotonic(), deadline=time.monotonic() + 0.01, with_q=False)
    session.running = False
    frame = frames[-1]
    assert frame.actor == SAFE and session.overruns == 1
    if safe == "zero":
        assert frame.action == [0.0]
    else:  # the corridor's example policy: a proportional steer, not the learner's 1.0
        assert frame.action != [1.0] and frame.action == pytest.approx(expected.tolist())
