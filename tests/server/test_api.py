"""REST routes of the studio against oracles: the dynamics, fresh learners, the log itself."""

from __future__ import annotations

import io
import itertools
import json
import threading
import time
import zipfile
from collections.abc import Callable

import numpy as np
import pytest

from learner.experiments.mountain_car import LEARNERS as MOUNTAIN_CAR_LEARNERS
from learner.experiments.runner import evaluate_greedy
from server.catalog import UNRECORDED_HEDGER, WORLDS, build_value_function, resolve_parameters
from server.sessions import STATE_META
from sim.mountain_car import MountainCarParams, step_dynamics
from tests.server.conftest import make_client, receive_until, wait_job


def store_of(client):
    return client.app.state.store


def read_zip_log(data: bytes) -> list[dict]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return [json.loads(line) for line in archive.read("log.jsonl").splitlines()]


# ---- catalogue and session lifecycle ------------------------------------------------------
def test_catalogue_lists_every_world_and_learner(client):
    worlds = {w["id"]: w for w in client.get("/api/worlds").json()}
    assert sorted(worlds) == ["corridor", "line-car", "mountain-car", "obstacles"]
    assert worlds["corridor"]["period"] == pytest.approx(1 / 3)
    assert worlds["mountain-car"]["period"] == pytest.approx(0.05)
    learners = {item["id"]: item for item in client.get("/api/learners").json()}
    assert sorted(learners) == ["cmac", "hedger", "lwa", "tabular"]
    switches = {p["name"] for p in learners["hedger"]["parameters"] if p["kind"] == "bool"}
    assert switches == {
        "use_hull",
        "use_lwa",
        "smoothing",
        "auto_bandwidth",
        "prefer_confident",
        "lwa_ranks_unknown",
        "reverse_cache",
        "fallback",
    }


def test_sessions_take_the_protocol_defaults_and_the_persons_choices(new_session):
    car = new_session("mountain-car")["parameters"]
    figures = ("epsilon", "sigma", "gamma", "k", "prefer_confident")
    assert tuple(car[name] for name in figures) == (0.3, 1.0, 0.99, 30, True)
    robot = new_session("obstacles", n_obstacles=2, alpha=0.3)["parameters"]
    assert (robot["gamma"], robot["n_obstacles"], robot["alpha"]) == (0.9, 2, 0.3)
    assert robot["prefer_confident"]
    line = new_session("line-car")["parameters"]
    assert (line["k"], line["prefer_confident"], line["epsilon"]) == (30, True, 0.1)
    assert not new_session("corridor", prefer_confident=False)["parameters"]["prefer_confident"]


def test_homing_takes_its_own_learner_unless_the_person_chose(client, new_session):
    # No obstacle is homing (7.4.1), whose bench learner is hedger-default-k30-h5-ranked;
    # with obstacles the world keeps LWA and k = 10 (hedger-confident-h5), and a person's
    # choice always wins. Every heading's distance counts 5 times, with or without obstacles.
    homing = new_session("obstacles", n_obstacles=0)
    assert (homing["parameters"]["k"], homing["parameters"]["use_lwa"]) == (30, False)
    assert homing["parameters"]["prefer_confident"] and homing["parameters"]["lwa_ranks_unknown"]
    session = store_of(client).get(homing["id"])
    params = session.value_function.params
    assert (params.k, params.use_lwa, params.prefer_confident) == (30, False, True)
    assert params.lwa_ranks_unknown
    # (goal distance, goal heading, turn rate): the heading's distance counts 5 times
    assert params.input_weights == (1.0, 5.0, 1.0)
    assert session.hedger["heading_weight"] == 5.0  # recorded, so a replay rebuilds it
    one = new_session("obstacles", n_obstacles=1)["parameters"]
    assert (one["k"], one["use_lwa"], one["lwa_ranks_unknown"]) == (10, True, False)
    one_params = store_of(client).get(new_session("obstacles", n_obstacles=1)["id"])
    # (goal distance, goal heading, obstacle distance, obstacle heading, turn rate)
    assert one_params.value_function.params.input_weights == (1.0, 5.0, 1.0, 5.0, 1.0)
    corridor = store_of(client).get(new_session("corridor")["id"])
    assert corridor.value_function.params.input_weights is None  # the bearing: weight 1
    chosen = new_session("obstacles", n_obstacles=0, k=12, use_lwa=True)["parameters"]
    assert (chosen["k"], chosen["use_lwa"]) == (12, True)
    # lwa_ranks_unknown needs prefer_confident: turning the one off turns the other off too
    plain = new_session("obstacles", n_obstacles=0, prefer_confident=False)["parameters"]
    assert (plain["prefer_confident"], plain["lwa_ranks_unknown"]) == (False, False)


def test_lambda_returns_reach_the_sessions_agent_and_need_the_reverse_cache(client, new_session):
    car = new_session("mountain-car", trace_decay=0.9)
    assert car["parameters"]["trace_decay"] == 0.9
    assert store_of(client).get(car["id"]).agent.params.trace_decay == 0.9
    assert new_session("line-car")["parameters"]["trace_decay"] == 0.0  # the dissertation's
    body = {"world": "line-car", "parameters": {"trace_decay": 0.5, "reverse_cache": False}}
    refused = client.post("/api/sessions", json=body)
    assert refused.status_code == 422
    assert "turn reverse_cache on, or set trace_decay to 0" in refused.json()["detail"]
    url = f"/api/sessions/{car['id']}/parameters"
    changed = client.put(url, json={"parameters": {"trace_decay": 0.5}})
    assert changed.status_code == 200
    assert store_of(client).get(car["id"]).agent.params.trace_decay == 0.5
    assert client.put(url, json={"parameters": {"trace_decay": 1.5}}).status_code == 422


def test_held_exploration_applies_at_once_without_a_rebuild(client, new_session):
    car = new_session("mountain-car", explore_hold=5)
    session = store_of(client).get(car["id"])
    assert car["parameters"]["explore_hold"] == 5 and session.agent.params.explore_hold == 5
    assert new_session("line-car")["parameters"]["explore_hold"] == 1  # the dissertation's
    learner = session.value_function
    url = f"/api/sessions/{car['id']}/parameters"
    assert client.put(url, json={"parameters": {"explore_hold": 10}}).status_code == 200
    assert store_of(client).get(car["id"]).agent.params.explore_hold == 10
    assert store_of(client).get(car["id"]).value_function is learner  # acting only: no rebuild
    for bad in (0, 101, 2.5):
        refused = client.put(url, json={"parameters": {"explore_hold": bad}})
        assert refused.status_code == 422 and "explore_hold" in refused.text


def test_lwa_ranks_unknown_without_prefer_confident_is_refused_naming_the_fix(client, new_session):
    body = {
        "world": "obstacles",
        "parameters": {"n_obstacles": 0, "prefer_confident": False, "lwa_ranks_unknown": True},
    }
    answer = client.post("/api/sessions", json=body)
    assert answer.status_code == 422
    assert "turn prefer_confident on, or lwa_ranks_unknown off" in answer.json()["detail"]
    homing = new_session("obstacles", n_obstacles=0)
    before = client.get(f"/api/sessions/{homing['id']}").json()["parameters"]
    url = f"/api/sessions/{homing['id']}/parameters"
    refused = client.put(url, json={"parameters": {"prefer_confident": False}})
    assert refused.status_code == 422 and "lwa_ranks_unknown" in refused.json()["detail"]
    assert client.get(f"/api/sessions/{homing['id']}").json()["parameters"] == before
    both = client.put(
        url, json={"parameters": {"prefer_confident": False, "lwa_ranks_unknown": False}}
    )
    assert both.status_code == 200, both.text
    params = store_of(client).get(homing["id"]).value_function.params
    assert (params.prefer_confident, params.lwa_ranks_unknown) == (False, False)


@pytest.mark.parametrize(
    "body",
    [
        {"world": "moon"},
        {"world": "corridor", "learner": "neural"},
        {"world": "corridor", "colour": "red"},
        {"world": "corridor", "parameters": {"alpha": 2}},
        {"world": "corridor", "parameters": {"k": "many"}},
        {"world": "corridor", "parameters": {"n_obstacles": 3}},
    ],
)
def test_bad_session_bodies_are_refused_with_the_reason(client, body):
    answer = client.post("/api/sessions", json=body)
    assert answer.status_code == 422
    assert answer.json()["detail"]


def test_non_finite_parameters_are_refused(client):
    body = '{"world": "line-car", "parameters": {"sigma": NaN}}'
    answer = client.post(
        "/api/sessions", content=body, headers={"content-type": "application/json"}
    )
    assert answer.status_code == 422


def test_list_get_delete(client, new_session):
    first, second = new_session("line-car"), new_session("corridor")
    listed = {s["id"] for s in client.get("/api/sessions").json()}
    assert listed == {first["id"], second["id"]}
    assert len(first["id"]) >= 21  # 128 random bits, URL-safe
    directory = store_of(client).get(first["id"]).directory
    assert client.delete(f"/api/sessions/{first['id']}").status_code == 204
    assert not directory.exists()
    assert client.get(f"/api/sessions/{first['id']}").status_code == 404
    assert client.post(f"/api/sessions/{first['id']}/start").status_code == 404


def test_unknown_ids_are_404(client, new_session):
    session = new_session("line-car")
    sid = session["id"]
    assert client.get("/api/sessions/nope").status_code == 404
    assert client.delete(f"/api/sessions/{sid}/marks/99").status_code == 404
    assert client.get(f"/api/sessions/{sid}/jobs/nope").status_code == 404
    assert client.get(f"/api/sessions/{sid}/episodes/5").status_code == 404
    assert client.post(f"/api/sessions/{sid}/episodes/0/discard").status_code == 404


def test_openapi_documents_every_route(client):
    paths = client.get("/openapi.json").json()["paths"]
    expected = [
        "/api/worlds",
        "/api/learners",
        "/api/sessions",
        "/api/sessions/import",
        "/api/sessions/{session_id}",
        "/api/sessions/{session_id}/start",
        "/api/sessions/{session_id}/stop",
        "/api/sessions/{session_id}/phase",
        "/api/sessions/{session_id}/reset",
        "/api/sessions/{session_id}/parameters",
        "/api/sessions/{session_id}/world",
        "/api/sessions/{session_id}/train",
        "/api/sessions/{session_id}/jobs/{job_id}",
        "/api/sessions/{session_id}/evaluate",
        "/api/sessions/{session_id}/evaluations",
        "/api/sessions/{session_id}/marks",
        "/api/sessions/{session_id}/marks/{mark_id}",
        "/api/sessions/{session_id}/reward",
        "/api/sessions/{session_id}/value",
        "/api/sessions/{session_id}/episodes/{episode}",
        "/api/sessions/{session_id}/episodes/{episode}/discard",
        "/api/sessions/{session_id}/log",
    ]
    assert sorted(set(expected) - set(paths)) == []


def test_the_page_and_its_modules_are_served_locally(client):
    page = client.get("/")
    assert page.status_code == 200 and "<html" in page.text.lower()
    assert "http://" not in page.text and "https://" not in page.text  # nothing fetched
    assert client.get("/static/js/main.js").status_code == 200


# ---- driving, the log, the deadman ---------------------------------------------------------
def test_a_driven_episode_is_logged_line_by_line(client, new_session):
    """Every step the person drove is in the download, and each line is the dynamics'
    transition for the action the stick gave."""
    session = new_session("mountain-car", deadman=5.0)
    sid = session["id"]
    sent = []
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        receive_until(ws, lambda m: m["type"] == "state")
        client.post(f"/api/sessions/{sid}/start")
        for seq, x in enumerate([1.0] * 8 + [-0.5] * 8):
            ws.send_text(json.dumps({"type": "command", "v": 1, "seq": seq, "x": x}))
            sent.append(x)
            receive_until(ws, lambda m, s=seq: m["type"] == "state" and m["command_seq"] >= s)
        client.post(f"/api/sessions/{sid}/stop")
    steps = [
        r
        for r in read_zip_log(client.get(f"/api/sessions/{sid}/log").content)
        if r["kind"] == "step"
    ]
    assert len(steps) >= len(sent)
    params = MountainCarParams()
    for previous, record in itertools.pairwise(steps):
        if record["episode"] == previous["episode"]:
            assert record["observation"] == previous["next_observation"]
    for record in steps:
        assert record["actor"] in ("human", "idle") and record["phase"] == 1
        # before the first command nobody drives: zero force, and nothing learned
        assert record["learned"] == (record["actor"] == "human")
        assert record["action"][0] in (*sent, 0.0)  # stick x times the force bound; 0 before
        expected = step_dynamics(params, np.array(record["observation"]), record["action"][0])
        assert record["next_observation"] == pytest.approx(expected.state.tolist())
        assert record["reward"] == pytest.approx(expected.reward)
    assert [r["t"] for r in steps] == list(range(len(steps)))
    pushed = [r["action"][0] for r in steps if r["action"][0] != 0.0]
    assert pushed[0] == 1.0 and pushed[-1] == -0.5 and pushed == sorted(pushed, reverse=True)


def test_supplied_policy_drives_phase_one(client, new_session):
    sid = new_session("line-car")["id"]
    client.post(f"/api/sessions/{sid}/phase", json={"phase": 1, "driver": "optimal"})
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        client.post(f"/api/sessions/{sid}/start")
        frame = receive_until(ws, lambda m: m["type"] == "state" and m["step"] >= 3)
        client.post(f"/api/sessions/{sid}/stop")
    assert frame["actor"] == "supplied policy"
    p, v = frame["observation"]
    assert frame["q"] is None or len(frame["q"]["values"]) == 31
    session = client.get(f"/api/sessions/{sid}").json()
    assert session["counters"]["backups"] + session["counters"]["pending"] >= 3
    assert (p, v) != (1.0, 0.0)


def test_unknown_driver_is_refused(client, new_session):
    sid = new_session("corridor")["id"]
    answer = client.post(f"/api/sessions/{sid}/phase", json={"phase": 1, "driver": "ghost"})
    assert answer.status_code == 422 and "example policy" in answer.json()["detail"]


def test_deadman_zeroes_the_car_and_holds_the_robot(client, new_session):
    # A deadman long enough that a loaded machine still delivers the live frame in time.
    car = new_session("mountain-car", deadman=0.6, speed=4.0)["id"]
    with client.websocket_connect(f"/api/sessions/{car}/ws") as ws:
        client.post(f"/api/sessions/{car}/start")
        ws.send_text(json.dumps({"type": "command", "v": 1, "seq": 1, "x": 1.0}))
        live = receive_until(ws, lambda m: m["type"] == "state" and m["command_seq"] == 1)
        assert live["action"] == [1.0] and not live["deadman"]
        time.sleep(0.7)
        held = receive_until(ws, lambda m: m["type"] == "state" and m["deadman"])
        assert held["action"] == [0.0]
        client.post(f"/api/sessions/{car}/stop")
    robot = new_session("corridor", deadman=0.2, speed=8.0)["id"]
    with client.websocket_connect(f"/api/sessions/{robot}/ws") as ws:
        client.post(f"/api/sessions/{robot}/start")
        idle = [
            receive_until(ws, lambda m: m["type"] == "state" and m["running"]) for _ in range(3)
        ]
        client.post(f"/api/sessions/{robot}/stop")
    assert all(f["deadman"] and f["actor"] == "idle" for f in idle)
    assert {f["counters"]["steps"] for f in idle} == {0}  # no command: the robot stands still


def test_closing_the_socket_releases_the_stick_at_once(client, new_session):
    sid = new_session("mountain-car", deadman=10.0)["id"]
    session = store_of(client).get(sid)
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        ws.send_text(json.dumps({"type": "command", "v": 1, "seq": 3, "x": 0.7}))
        ws.send_text(json.dumps({"type": "ping", "v": 1, "seq": 9}))
        receive_until(ws, lambda m: m["type"] == "event" and m["kind"] == "pong")
        assert session.command.x == 0.7
    assert session.choose(time.monotonic())[0].tolist() == [0.0]


# ---- websocket protocol ------------------------------------------------------------------
@pytest.mark.parametrize(
    "text",
    [
        "{bad json",
        '{"type": "dance"}',
        '{"type": "command", "v": 1, "seq": 1, "x": 2.0}',
        '{"type": "command", "v": 1, "seq": 1, "x": NaN}',
        '{"type": "command", "v": 2, "seq": 1, "x": 0.1}',
        '{"type": "command", "v": 1, "seq": -1, "x": 0.1}',
        '{"type": "command", "v": 1, "x": 0.1}',
        '{"type": "command", "v": 1, "seq": 1, "x": 0.1, "extra": 1}',
        "x" * 5000,
    ],
)
def test_bad_messages_get_an_error_and_the_socket_stays_open(client, new_session, text):
    sid = new_session("line-car")["id"]
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        ws.send_text(text)
        error = receive_until(ws, lambda m: m["type"] == "error")
        assert error["detail"] and error["v"] == 1
        ws.send_text(json.dumps({"type": "ping", "v": 1, "seq": 4}))
        pong = receive_until(ws, lambda m: m["type"] == "event")
        assert pong["kind"] == "pong" and pong["data"]["seq"] == 4
    assert store_of(client).get(sid).command.seq == -1  # nothing bad was taken as a command


def test_socket_of_an_unknown_session_says_so(client):
    with client.websocket_connect("/api/sessions/nope/ws") as ws:
        message = json.loads(ws.receive_text())
    assert message["type"] == "error" and "no session" in message["detail"]


def test_connecting_sends_the_scene_then_a_frame(client, new_session):
    sid = new_session("obstacles", n_obstacles=2)["id"]
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        scene, frame = json.loads(ws.receive_text()), json.loads(ws.receive_text())
    assert scene["type"] == "scene" and len(scene["circles"]) == 2
    assert frame["type"] == "state" and len(frame["place"]) == 3
    assert frame["sight"]["points"] and frame["q"]["actions"][0] == -1.0


# ---- show-and-tell and human rewards ---------------------------------------------------------
def test_marks_add_points_and_removing_one_rebuilds_without_it(client, new_session):
    sid = new_session("mountain-car")["id"]
    first = client.post(f"/api/sessions/{sid}/marks", json={"reward": 1.0, "place": [0.4, 0.01]})
    assert first.status_code == 201 and first.json()["observation"] == [0.4, 0.01]
    client.post(f"/api/sessions/{sid}/marks", json={"reward": -1.0})
    assert client.get(f"/api/sessions/{sid}").json()["counters"]["points"] == 20
    assert [m["reward"] for m in client.get(f"/api/sessions/{sid}/marks").json()] == [1.0, -1.0]
    assert client.delete(f"/api/sessions/{sid}/marks/{first.json()['id']}").status_code == 204
    marks = client.get(f"/api/sessions/{sid}/marks").json()
    assert [m["reward"] for m in marks] == [-1.0]
    assert client.get(f"/api/sessions/{sid}").json()["counters"]["points"] == 10


def test_a_robot_mark_is_what_the_laser_would_see_there(client, new_session):
    sid = new_session("corridor")["id"]
    mark = client.post(f"/api/sessions/{sid}/marks", json={"reward": 10, "place": [8.5, 1.0, 0]})
    assert mark.status_code == 201
    distance, across, bearing = mark.json()["observation"]
    assert distance == pytest.approx(1.5, abs=0.15) and across == pytest.approx(1.0, abs=0.1)
    assert abs(bearing) < 0.1
    inside = client.post(f"/api/sessions/{sid}/marks", json={"reward": 1, "place": [5, 0.05, 0]})
    assert inside.status_code == 422 and "wall" in inside.json()["detail"]
    wrong = client.post(f"/api/sessions/{sid}/marks", json={"reward": 1, "place": [1, 1]})
    assert wrong.status_code == 422


def test_human_reward_goes_to_the_next_step_and_can_end_the_episode(client, new_session):
    sid = new_session("line-car", human_rewards_only=True, deadman=5.0)["id"]
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        client.post(f"/api/sessions/{sid}/start")
        # the car starts at the box's edge (p = 1): push it back in
        ws.send_text(json.dumps({"type": "command", "v": 1, "seq": 1, "x": -0.5}))
        receive_until(ws, lambda m: m["type"] == "state" and m["step"] >= 2)
        client.post(f"/api/sessions/{sid}/reward", json={"reward": 5.0, "end_episode": True})
        end = receive_until(ws, lambda m: m["type"] == "event" and m["kind"] == "episode")
        ending = receive_until(ws, lambda m: m["type"] == "state")  # sent with the event
        client.post(f"/api/sessions/{sid}/stop")
    assert ending["done"]  # the frame of the step that ended the episode says so
    assert end["data"]["return"] == pytest.approx(5.0)  # world rewards are off
    steps = [
        r
        for r in read_zip_log(client.get(f"/api/sessions/{sid}/log").content)
        if r["kind"] == "step" and r["episode"] == 0
    ]
    assert [s["reward"] for s in steps][-1] == 5.0 and steps[-1]["terminated"]
    assert all(s["reward"] == 0.0 for s in steps[:-1])
    assert all(s["world_reward"] < 0 for s in steps)  # the world's own, kept on record


# ---- training, evaluation, value grid, replay ---------------------------------------------------
@pytest.fixture
def trained(client, new_session):
    """A line-car session after two fast phase-two runs."""
    sid = new_session("line-car")["id"]
    job = client.post(f"/api/sessions/{sid}/train", json={"runs": 2})
    assert job.status_code == 202
    assert wait_job(client, sid, job.json()["id"])["state"] == "finished"
    return sid


def test_training_runs_the_requested_episodes_in_phase_two(client, trained):
    session = client.get(f"/api/sessions/{trained}").json()
    assert session["counters"]["episodes"] == 2 and session["phase"] == 2
    assert session["counters"]["backups"] == session["counters"]["steps"]
    trace = client.get(f"/api/sessions/{trained}/episodes/0").json()
    assert set(trace["actors"]) <= {"learner", "exploration"}
    listed = client.get(f"/api/sessions/{trained}/episodes").json()
    assert [e["episode"] for e in listed] == [0, 1] and listed[0]["phase"] == 2
    assert listed[0]["steps"] == len(trace["places"])
    assert listed[0]["return"] == pytest.approx(sum(trace["rewards"]))
    assert len(trace["places"]) == len(trace["actions"]) == len(trace["rewards"])


def test_a_training_job_can_be_cancelled_and_blocks_other_changes(client, new_session):
    sid = new_session("mountain-car")["id"]
    job = client.post(f"/api/sessions/{sid}/train", json={"runs": 500}).json()
    assert client.post(f"/api/sessions/{sid}/start").status_code == 409
    assert client.post(f"/api/sessions/{sid}/evaluate").status_code == 409
    assert client.delete(f"/api/sessions/{sid}/jobs/{job['id']}").json()["id"] == job["id"]
    ended = wait_job(client, sid, job["id"], limit=20)
    assert ended["state"] == "cancelled" and ended["done"] < 500
    assert client.post(f"/api/sessions/{sid}/start").status_code == 200
    client.post(f"/api/sessions/{sid}/stop")


def test_closing_a_session_mid_training_stops_the_job_cleanly(client, new_session, monkeypatch):
    # The server closes sessions on shutdown; a training thread must not then write to
    # the closed log (it used to raise in its thread on the final sync).
    raised = []
    monkeypatch.setattr(threading, "excepthook", raised.append)
    sid = new_session("mountain-car")["id"]
    job = client.post(f"/api/sessions/{sid}/train", json={"runs": 500}).json()
    session = store_of(client).get(sid)
    time.sleep(0.3)  # let it train a few steps
    session.close()
    thread = next(t for t in threading.enumerate() if t.name == f"train-{job['id'][:6]}")
    thread.join(timeout=20)
    assert not thread.is_alive() and raised == []
    assert session.last_job.state == "cancelled" and session.last_job.error is None


def test_train_runs_must_be_positive(client, new_session):
    sid = new_session("line-car")["id"]
    assert client.post(f"/api/sessions/{sid}/train", json={"runs": 0}).status_code == 422


def test_evaluation_matches_a_direct_greedy_run(client, trained):
    answer = client.post(f"/api/sessions/{trained}/evaluate").json()
    session = store_of(client).get(trained)
    spec = WORLDS["line-car"]
    direct = evaluate_greedy(
        lambda: spec.build(session.parameters),
        session.value_function,
        spec.evaluation(session.env),
        200,
    )
    assert answer["starts"] == 1
    assert answer["mean_reward"] == pytest.approx(float(direct.result.total_reward[0]))
    assert answer["non_default"] == pytest.approx(100 * direct.non_default_share)
    listed = client.get(f"/api/sessions/{trained}/evaluations").json()
    assert listed == [answer]


def test_value_grid_is_the_learners_greedy_value(client, trained):
    grid = client.get(f"/api/sessions/{trained}/value?dims=0,1&resolution=8").json()
    assert len(grid["value"]) == 8 and len(grid["value"][0]) == 8
    session = store_of(client).get(trained)
    state = np.array([grid["x"][3], grid["y"][5]])
    found = session.value_function.greedy_many(state[None, :])
    assert grid["value"][5][3] == pytest.approx(float(found.values[0]), abs=1e-4)
    for query in ("dims=0,0", "dims=0,7", "dims=a,b", "resolution=2", "resolution=1000"):
        assert client.get(f"/api/sessions/{trained}/value?{query}").status_code == 422


def test_the_plot_worker_process_draws_the_same_map(tmp_path):
    with make_client(tmp_path, plot_worker=True) as client:
        sid = client.post("/api/sessions", json={"world": "mountain-car"}).json()["id"]
        client.post(f"/api/sessions/{sid}/marks", json={"reward": 1.0, "place": [0.3, 0.02]})
        client.post(f"/api/sessions/{sid}/marks", json={"reward": -1.0, "place": [-0.9, 0.0]})
        remote = client.get(f"/api/sessions/{sid}/value?dims=0,1&resolution=6").json()
        session = store_of(client).get(sid)
        session.grid_cache = None
        local = session.value_grid((0, 1), 6).model_dump()
    assert remote["value"] == local["value"] and remote["known"] == local["known"]
    assert remote["greedy"] == local["greedy"]


def test_discarding_an_episode_equals_never_having_learned_it(client, trained):
    client.post(f"/api/sessions/{trained}/episodes/0/discard")
    session = store_of(client).get(trained)
    records = read_zip_log(client.get(f"/api/sessions/{trained}/log").content)
    fresh = build_value_function("line-car", "hedger", session.env, session.parameters)
    from learner.jaql import Experience, JaqlAgent, JaqlParams

    agent = JaqlAgent(
        fresh, np.array([-1.0]), np.array([1.0]), np.random.default_rng(0), JaqlParams()
    )
    for r in records:
        if r["kind"] == "step" and r["episode"] == 1:
            agent.observe(
                Experience(
                    np.array(r["observation"]),
                    np.array(r["action"]),
                    r["reward"],
                    np.array(r["next_observation"]),
                    r["terminated"],
                )
            )
    agent.end_episode()
    states = np.array([r["observation"] for r in records if r["kind"] == "step"][:50])
    actions = np.zeros((len(states), 1))
    live = session.value_function.predict(states, actions).values
    assert np.array_equal(live, fresh.predict(states, actions).values)
    assert client.get(f"/api/sessions/{trained}").json()["discarded"] == [0]
    assert client.post(f"/api/sessions/{trained}/episodes/0/discard").status_code == 422


def test_a_learner_setting_replays_the_log_into_a_new_learner(client, trained):
    before = client.get(f"/api/sessions/{trained}").json()["counters"]
    answer = client.put(f"/api/sessions/{trained}/parameters", json={"parameters": {"k": 12}})
    assert answer.status_code == 200 and answer.json()["parameters"]["k"] == 12
    session = store_of(client).get(trained)
    assert session.value_function.params.k == 12
    assert answer.json()["counters"]["points"] == before["points"]
    speed = client.put(f"/api/sessions/{trained}/parameters", json={"parameters": {"speed": 2}})
    assert speed.json()["parameters"]["speed"] == 2.0
    assert (
        client.put(
            f"/api/sessions/{trained}/parameters", json={"parameters": {"seed": 3}}
        ).status_code
        == 422
    )


def test_restarting_the_server_restores_every_session_exactly(tmp_path):
    with make_client(tmp_path) as first:
        sid = first.post("/api/sessions", json={"world": "line-car"}).json()["id"]
        job = first.post(f"/api/sessions/{sid}/train", json={"runs": 1}).json()
        wait_job(first, sid, job["id"])
        first.post(f"/api/sessions/{sid}/marks", json={"reward": 0.5, "place": [0.1, 0.0]})
        live = store_of(first).get(sid)
        states = np.random.default_rng(1).uniform(-1, 1, size=(40, 2))
        actions = np.random.default_rng(2).uniform(-1, 1, size=(40, 1))
        expected = live.value_function.predict(states, actions).values
        counters = first.get(f"/api/sessions/{sid}").json()["counters"]
    with make_client(tmp_path) as second:
        again = second.get(f"/api/sessions/{sid}").json()
        assert again["counters"]["points"] == counters["points"]
        assert len(again["marks"]) == 1 and again["phase"] == 2
        restored = store_of(second).get(sid).value_function.predict(states, actions).values
    assert np.array_equal(expected, restored)


def test_a_session_saved_before_a_parameter_existed_keeps_the_behaviour_it_had(tmp_path):
    with make_client(tmp_path) as first:
        sid = first.post("/api/sessions", json={"world": "corridor"}).json()["id"]
        assert first.get(f"/api/sessions/{sid}").json()["parameters"]["prefer_confident"]
    log_path = tmp_path / "sessions" / sid / "log.jsonl"
    lines = log_path.read_text().splitlines()
    header = json.loads(lines[0])
    del header["parameters"]["prefer_confident"]  # as a session saved by an older studio
    log_path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    with make_client(tmp_path) as second:
        again = second.get(f"/api/sessions/{sid}").json()
        assert again["parameters"]["prefer_confident"] is False
        assert store_of(second).get(sid).value_function.params.prefer_confident is False


def test_a_session_saved_before_its_header_recorded_hedger_keeps_the_weights_it_ran_with(
    tmp_path,
):
    with make_client(tmp_path) as first:
        sid = first.post("/api/sessions", json={"world": "mountain-car"}).json()["id"]
        params = store_of(first).get(sid).value_function.params
        assert params.input_weights == MOUNTAIN_CAR_LEARNERS["hedger"]["input_weights"]
    log_path = tmp_path / "sessions" / sid / "log.jsonl"
    lines = log_path.read_text().splitlines()
    header = json.loads(lines[0])
    assert header["hedger"]["input_weights"] == list(params.input_weights)
    del header["hedger"]  # as a session saved by an older studio
    log_path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    for saved in [*log_path.parent.glob("learner-*.npz"), log_path.parent / STATE_META]:
        saved.unlink(missing_ok=True)  # so the learner is rebuilt from the log, not loaded
    with make_client(tmp_path) as second:
        restored = store_of(second).get(sid).value_function.params
        assert restored.input_weights == tuple(UNRECORDED_HEDGER["mountain-car"]["input_weights"])
        assert restored.input_weights != params.input_weights
        assert restored.horizon == params.horizon  # what did not change stays the world's


def test_a_homing_session_rebuilt_from_its_log_keeps_the_heading_weight(tmp_path):
    with make_client(tmp_path) as first:
        body = {"world": "obstacles", "parameters": {"n_obstacles": 0}}
        sid = first.post("/api/sessions", json=body).json()["id"]
        assert store_of(first).get(sid).value_function.params.input_weights == (1.0, 5.0, 1.0)
        assert store_of(first).get(sid).value_function.params.lwa_ranks_unknown
    directory = tmp_path / "sessions" / sid
    for saved in [*directory.glob("learner-*.npz"), directory / STATE_META]:
        saved.unlink(missing_ok=True)  # so the learner is rebuilt from the log, not loaded
    with make_client(tmp_path) as second:
        assert store_of(second).get(sid).value_function.params.input_weights == (1.0, 5.0, 1.0)
    log_path = directory / "log.jsonl"
    lines = log_path.read_text().splitlines()
    header = json.loads(lines[0])
    del header["hedger"]  # as a session saved before headers recorded HEDGER's settings
    del header["parameters"]["lwa_ranks_unknown"]  # ... and before that switch existed
    log_path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    for saved in [*directory.glob("learner-*.npz"), directory / STATE_META]:
        saved.unlink(missing_ok=True)
    with make_client(tmp_path) as third:  # it ran with equal weights, and keeps them
        restored = store_of(third).get(sid).value_function.params
        assert restored.input_weights is None
        assert restored.lwa_ranks_unknown is False  # and it took the first of equal defaults


# ---- download and import ----------------------------------------------------------------
def test_download_holds_log_manifest_table_and_learner(client, trained):
    client.post(f"/api/sessions/{trained}/evaluate")
    answer = client.get(f"/api/sessions/{trained}/log")
    assert answer.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(answer.content)) as archive:
        names = sorted(archive.namelist())
        manifest = json.loads(archive.read("manifest.json"))
        table = archive.read("evaluations.csv").decode().splitlines()
    assert names == ["evaluations.csv", "learner.npz", "log.jsonl", "manifest.json"]
    assert manifest["world"] == "line-car" and manifest["counts"]["episodes"] == 2
    assert table[0].startswith("episode,") and len(table) == 2


def test_import_restore_and_examples(client, trained):
    data = client.get(f"/api/sessions/{trained}/log").content
    headers = {"content-type": "application/zip"}
    restored = client.post("/api/sessions/import?mode=restore", content=data, headers=headers)
    assert restored.status_code == 201
    original = client.get(f"/api/sessions/{trained}").json()
    assert restored.json()["id"] != trained
    assert restored.json()["counters"]["points"] == original["counters"]["points"]
    examples = client.post("/api/sessions/import?mode=examples", content=data, headers=headers)
    copy = examples.json()
    assert examples.status_code == 201 and copy["counters"]["episodes"] == 2
    trace = client.get(f"/api/sessions/{copy['id']}/episodes/0").json()
    assert trace["phase"] == 1  # the log's trajectories are the new session's phase one


def test_hostile_imports_are_refused_and_leave_nothing(client, tmp_path):
    before = set(store_of(client).root.iterdir())
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("../evil.txt", "x")
    headers = {"content-type": "application/zip"}
    for data in (buffer.getvalue(), b"not a zip"):
        answer = client.post("/api/sessions/import", content=data, headers=headers)
        assert answer.status_code == 422 and "import refused" in answer.json()["detail"]
    assert set(store_of(client).root.iterdir()) == before
    assert (
        client.post("/api/sessions/import?mode=steal", content=b"", headers=headers).status_code
        == 422
    )


@pytest.mark.parametrize(
    "hedger",
    [
        {"evil": 1},
        {"input_weights": [0.0, 1.0, 1.0]},
        {"horizon": -3},
        [1, 2],
        {"heading_weight": -1.0},
        {"heading_weight": "wide"},
        {"heading_weight": True},
    ],
)
def test_an_import_with_bad_hedger_settings_is_refused_and_leaves_nothing(client, trained, hedger):
    answer = import_with_header(client, trained, lambda header: {**header, "hedger": hedger})
    assert answer.status_code == 422 and "HEDGER settings" in answer.json()["detail"]


def test_an_import_whose_parameters_cannot_run_together_is_refused(client, trained):
    def clash(header: dict) -> dict:
        parameters = {**header["parameters"], "prefer_confident": False, "lwa_ranks_unknown": True}
        return {**header, "parameters": parameters}

    answer = import_with_header(client, trained, clash)
    assert answer.status_code == 422 and "lwa_ranks_unknown" in answer.json()["detail"]


def import_with_header(client, sid: str, change: Callable[[dict], dict]):
    """Import sid's download with its log header changed; checks that a refusal leaves no
    session directory behind."""
    data = client.get(f"/api/sessions/{sid}/log").content
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    lines = members["log.jsonl"].decode().splitlines()
    header = change(json.loads(lines[0]))
    members["log.jsonl"] = ("\n".join([json.dumps(header), *lines[1:]]) + "\n").encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    before = set(store_of(client).root.iterdir())
    answer = client.post(
        "/api/sessions/import?mode=restore",
        content=buffer.getvalue(),
        headers={"content-type": "application/zip"},
    )
    if answer.status_code != 201:
        assert set(store_of(client).root.iterdir()) == before
    return answer


def test_oversized_bodies_get_413(tmp_path):
    with make_client(tmp_path, max_body_bytes=1000, max_upload_bytes=5000) as small:
        big = {"world": "line-car", "name": "x" * 2000}
        assert small.post("/api/sessions", json=big).status_code == 413
        answer = small.post(
            "/api/sessions/import", content=b"z" * 6000, headers={"content-type": "application/zip"}
        )
        assert answer.status_code == 413


# ---- world editing and resets --------------------------------------------------------------
def test_reset_to_a_chosen_place(client, new_session):
    sid = new_session("mountain-car")["id"]
    assert client.post(f"/api/sessions/{sid}/reset", json={"place": [-0.9, 0.01]}).status_code
    assert store_of(client).get(sid).observation.tolist() == [-0.9, 0.01]
    assert client.post(f"/api/sessions/{sid}/reset", json={"place": [0.1]}).status_code == 422
    robot = new_session("corridor")["id"]
    answer = client.post(f"/api/sessions/{robot}/reset", json={"place": [5.0, 0.01, 0.0]})
    assert answer.status_code == 422 and "wall" in answer.json()["detail"]


def test_world_edits(client, new_session):
    sid = new_session("obstacles", n_obstacles=1)["id"]
    session = store_of(client).get(sid)
    pose = session.env.unwrapped.pose.copy()
    assert client.post(f"/api/sessions/{sid}/world", json={"goal_here": True}).status_code == 200
    assert session.env.unwrapped.goal.tolist() == pytest.approx(pose[:2].tolist())
    moved = client.post(f"/api/sessions/{sid}/world", json={"obstacles": [[5.0, 5.0]]})
    assert moved.status_code == 200
    assert session.env.unwrapped.geometry.circles[0, :2].tolist() == [5.0, 5.0]
    wrong = client.post(f"/api/sessions/{sid}/world", json={"obstacles": [[1, 1], [2, 2]]})
    assert wrong.status_code == 422
    corridor = new_session("corridor")["id"]
    longer = client.post(f"/api/sessions/{corridor}/world", json={"corridor_length": 12.0})
    assert longer.json()["parameters"]["corridor_length"] == 12.0
    assert store_of(client).get(corridor).env.unwrapped.params.length == 12.0
    car = new_session("mountain-car")["id"]
    assert client.post(f"/api/sessions/{car}/world", json={"goal_here": True}).status_code == 422


def test_phase_two_takeover_is_logged_and_learned(client, new_session):
    sid = new_session("line-car", deadman=5.0, speed=4.0)["id"]
    client.post(f"/api/sessions/{sid}/phase", json={"phase": 2})
    with client.websocket_connect(f"/api/sessions/{sid}/ws") as ws:
        client.post(f"/api/sessions/{sid}/start")
        receive_until(ws, lambda m: m["type"] == "state" and m["step"] >= 2)
        ws.send_text(json.dumps({"type": "command", "v": 1, "seq": 1, "x": -0.8}))
        receive_until(ws, lambda m: m["type"] == "event" and m["kind"] == "takeover")
        frame = receive_until(ws, lambda m: m["type"] == "state" and m["actor"] == "human")
        client.post(f"/api/sessions/{sid}/stop")
    assert frame["action"] == [-0.8]
    records = read_zip_log(client.get(f"/api/sessions/{sid}/log").content)
    kinds = [r["kind"] for r in records]
    assert "takeover" in kinds
    human = [r for r in records if r["kind"] == "step" and r["actor"] == "human"]
    assert human and all(r["learned"] for r in human)


def test_resolved_parameters_match_the_catalogue(client, new_session):
    session = new_session("corridor")
    resolved = resolve_parameters("corridor", "hedger", None).model_dump()
    assert session["parameters"] == resolved
