"""Nothing lost: saved learner plus log tail equals a full replay, and SIGKILL loses little."""

from __future__ import annotations

import json
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.sync.client import connect

from server.logs import read_log
from server.sessions import LOG_NAME, STATE_META, Session
from tests.e2e.conftest import spawn_server
from tests.server.conftest import make_client, wait_job


def predictions(session: Session, seed: int = 0) -> np.ndarray:
    box, actions = session.env.observation_space, session.env.action_space
    rng = np.random.default_rng(seed)
    states = rng.uniform(box.low, box.high, size=(60, box.shape[0]))
    chosen = rng.uniform(actions.low, actions.high, size=(60, actions.shape[0]))
    return session.value_function.predict(states, chosen).values


def full_replay(directory: Path, scratch: Path) -> Session:
    """The session rebuilt from its log alone (the saved learner removed)."""
    copy = scratch / directory.name
    shutil.copytree(directory, copy)
    (copy / STATE_META).unlink(missing_ok=True)
    return Session.restore(copy)


def test_saved_learner_plus_the_logs_tail_equals_a_full_replay(tmp_path):
    with make_client(tmp_path / "data", save_every=0.001) as client:
        sid = client.post("/api/sessions", json={"world": "line-car"}).json()["id"]
        job = client.post(f"/api/sessions/{sid}/train", json={"runs": 2}).json()
        wait_job(client, sid, job["id"])
        directory = client.app.state.store.get(sid).directory
        early = _saved_files(directory, tmp_path / "early")
        # learning after that save: a mark and a third run, only in the log's tail
        client.post(f"/api/sessions/{sid}/marks", json={"reward": 1.0, "place": [0.2, 0.0]})
        job = client.post(f"/api/sessions/{sid}/train", json={"runs": 1}).json()
        wait_job(client, sid, job["id"])
    # as if the server had crashed after the early save: put those files back
    for old in directory.glob("learner*"):
        old.unlink()
    for saved in early.iterdir():
        shutil.copy(saved, directory / saved.name)
    saved_at = json.loads((directory / STATE_META).read_text())["records"]
    records = read_log(directory / LOG_NAME).records
    assert 0 < saved_at < len(records)
    restored = Session.restore(directory)
    replayed = full_replay(directory, tmp_path)
    assert np.array_equal(predictions(restored), predictions(replayed))
    assert len(restored.value_function) == len(replayed.value_function)
    assert restored.counters() == replayed.counters()


def _saved_files(directory: Path, keep: Path) -> Path:
    keep.mkdir()
    for saved in directory.glob("learner*"):
        shutil.copy(saved, keep / saved.name)
    return keep


def test_a_broken_saved_learner_falls_back_to_the_log(tmp_path):
    with make_client(tmp_path / "data", save_every=0.001) as client:
        sid = client.post("/api/sessions", json={"world": "line-car"}).json()["id"]
        job = client.post(f"/api/sessions/{sid}/train", json={"runs": 1}).json()
        wait_job(client, sid, job["id"])
        directory = client.app.state.store.get(sid).directory
        expected = predictions(client.app.state.store.get(sid))
    meta = json.loads((directory / STATE_META).read_text())
    (directory / meta["file"]).write_bytes(b"not an npz")
    assert np.array_equal(predictions(Session.restore(directory)), expected)


def children_of(parent: int) -> list[int]:
    """Pids whose parent is parent, from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue  # it ended while we looked
            if int(stat.rsplit(")", 1)[1].split()[1]) == parent:
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """The process exists and is not a zombie waiting to be reaped."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_sigkill_while_driving_loses_at_most_the_last_second(tmp_path):
    """Kill the real server mid-lesson; the log reads back, the session is listed again
    and its restored learner predicts what a learner replayed from the log predicts."""
    data = tmp_path / "data"
    process, url = spawn_server(data, viewer=False)
    try:
        sid = _post(
            url,
            "/api/sessions",
            {"world": "mountain-car", "parameters": {"speed": 4.0, "deadman": 5.0}},
        )["id"]
        _post(url, f"/api/sessions/{sid}/start", {})
        seen = _drive(f"{url.replace('http', 'ws')}/api/sessions/{sid}/ws", seconds=2.5)
        children = children_of(process.pid)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    assert children  # the plot worker, at least
    deadline = time.monotonic() + 10  # the plot worker looks for its parent every second
    while any(alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(pid) for pid in children), "a killed server left processes behind"
    directory = data / "sessions" / sid
    steps = [r for r in read_log(directory / LOG_NAME).records if r["kind"] == "step"]
    # frames report steps already logged; at 80 steps/s one second is 80 steps
    assert len(steps) >= seen - 80 and seen > 100
    with make_client(data) as client:
        assert sid in {s["id"] for s in client.get("/api/sessions").json()}
        restored = client.app.state.store.get(sid)
        assert restored.total_steps == len(steps)
        expected = predictions(restored)
    replayed = full_replay(directory, tmp_path)
    assert np.array_equal(expected, predictions(replayed))


def _post(url: str, path: str, body: dict) -> dict:
    import urllib.request

    request = urllib.request.Request(
        f"{url}{path}", data=json.dumps(body).encode(), headers={"content-type": "application/json"}
    )
    with urllib.request.urlopen(request, timeout=10) as answer:
        return json.loads(answer.read())


def _drive(ws_url: str, seconds: float) -> int:
    """Pump the car for a while; returns the most steps any frame reported."""
    steps, seq, end = 0, 0, time.monotonic() + seconds
    with connect(ws_url) as ws:
        while time.monotonic() < end:
            seq += 1
            ws.send(
                json.dumps(
                    {"type": "command", "v": 1, "seq": seq, "x": 1.0 if seq % 40 < 20 else -1.0}
                )
            )
            deadline = time.monotonic() + 0.05
            while time.monotonic() < deadline:
                try:
                    message = json.loads(ws.recv(timeout=max(0.0, deadline - time.monotonic())))
                except TimeoutError:
                    break
                if message["type"] == "state":
                    steps = max(steps, message["counters"]["steps"])
    return steps


def test_lines_left_unsynced_by_a_pause_are_synced_when_due(tmp_path, monkeypatch):
    from server import logs

    synced = []
    real_fsync = logs.os.fsync
    monkeypatch.setattr(logs.os, "fsync", lambda fd: synced.append(fd) or real_fsync(fd))
    session_log = logs.SessionLog(tmp_path / "log.jsonl", sync_every=3600.0)
    session_log.append({"kind": "step", "t": 0})
    before = len(synced)
    assert not session_log.sync_if_due()  # not due yet
    session_log._last_sync -= 3600.0  # an hour of silence later
    assert session_log.sync_if_due() and len(synced) == before + 1
    assert not session_log.sync_if_due()  # nothing new since
    session_log.close()


def test_a_mark_logged_before_several_views_replays_as_one_view(tmp_path):
    # Logs written before robot marks stored five scans hold one observation and ten actions.
    with make_client(tmp_path / "data") as client:
        sid = client.post("/api/sessions", json={"world": "corridor"}).json()["id"]
        client.post(f"/api/sessions/{sid}/marks", json={"reward": 1.0, "place": [8.0, 1.0, 0.0]})
        directory = client.app.state.store.get(sid).directory
    (directory / STATE_META).unlink(missing_ok=True)
    new = Session.restore(directory)
    assert len(new.value_function) == 50  # five views, ten actions each
    log_path = directory / LOG_NAME
    lines = log_path.read_text().splitlines()
    for row, line in enumerate(lines):
        record = json.loads(line)
        if record.get("kind") == "mark":
            old = {key: value for key, value in record.items() if key != "observations"}
            old["actions"] = record["actions"][:10]
            lines[row] = json.dumps(old)
            mark = old
    log_path.write_text("\n".join(lines) + "\n")
    old_session = Session.restore(directory)
    assert len(old_session.value_function) == 10
    stored = old_session.value_function.tree.points
    first = old_session.value_function.scale(
        np.array([mark["observation"]] * 10), np.array(mark["actions"])
    )
    np.testing.assert_array_equal(stored, first)
    assert np.all(old_session.value_function.values[:10] == 1.0)
