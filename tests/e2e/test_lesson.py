"""A whole lesson in the real page, in headless Chromium, driven with the keyboard (issue 5)."""

from __future__ import annotations

import io
import json
import time
import zipfile

import pytest

from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.slow

DEMONSTRATIONS = 3  # mountain-car runs driven to the goal by keyboard
TRAINING_RUNS = 20


def api(page, method: str, path: str) -> dict | list:
    answer = page.request.fetch(page.url.split("#")[0].rstrip("/") + path, method=method)
    assert answer.ok, answer.text()
    return answer.json()


def canvas_image(page, selector: str) -> str:
    return page.evaluate(f"document.querySelector('{selector}').toDataURL()")


def drive_to_goal_by_keyboard(page, session_id: str, runs: int, limit: float = 90.0) -> None:
    """Pump energy with the arrow keys: push the way the car moves (what a person does).
    The phase-one screenshot is taken mid-drive, once the first run is learned from."""
    held, shot = None, False
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        frame = page.evaluate("window.studio.lastFrame")
        velocity = frame["observation"][1] if frame else 0.0
        wanted = "ArrowLeft" if velocity < 0 else "ArrowRight"
        if wanted != held:
            if held:
                page.keyboard.up(held)
            page.keyboard.down(wanted)
            held = wanted
        episodes = api(page, "GET", f"/api/sessions/{session_id}/episodes")
        done = sum(e["success"] and e["phase"] == 1 for e in episodes)
        if done >= runs:
            break
        if done == 1 and not shot and frame and frame["step"] > 40:
            screenshot(page, "studio-phase-one")
            shot = True
        time.sleep(0.05)
    if held:
        page.keyboard.up(held)
    assert sum(e["success"] for e in episodes) >= runs, episodes


def viser_view(page) -> bytes:
    return page.locator("#viser-frame").screenshot()


def wait_for(predicate, limit: float, what: str):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"{what} did not happen within {limit} s")


def test_a_whole_lesson_in_the_browser(page, server):
    page.goto(server)
    page.wait_for_timeout(1500)  # software rendering starves the page's timers at first
    page.select_option("#world-select", "mountain-car")
    page.select_option("#learner-select", "hedger")
    page.click("#create-session")
    page.wait_for_function("document.body.dataset.connected === 'true'", timeout=20000)
    session_id = page.evaluate("document.body.dataset.session")
    page.click("[data-view=both]")
    page.wait_for_timeout(1500)
    value_before = canvas_image(page, "#value-plot")

    # phase one: the person drives, the learner watches
    page.click("#start")
    page.wait_for_function("window.studio.lastFrame && window.studio.lastFrame.running")
    first_view = viser_view(page)
    drive_to_goal_by_keyboard(page, session_id, DEMONSTRATIONS)
    assert viser_view(page) != first_view  # the 3-D view renders and follows the car
    assert page.evaluate("window.studio.commandsSent") > 50
    page.click("#pause")

    # show-and-tell: this place is good
    page.fill("#mark-reward", "1")
    page.click("#mark-good")
    wait_for(lambda: len(api(page, "GET", f"/api/sessions/{session_id}/marks")) == 1, 10, "mark")
    page.wait_for_selector("#marks-list li")

    # phase two: hand over, train fast, evaluate
    page.click("#phase2")
    wait_for(lambda: api(page, "GET", f"/api/sessions/{session_id}")["phase"] == 2, 10, "phase")
    page.fill("#train-runs", str(TRAINING_RUNS))
    page.click("#train")
    session = wait_for(
        lambda: (
            (s := api(page, "GET", f"/api/sessions/{session_id}"))["job"] is None
            and s["counters"]["episodes"] >= DEMONSTRATIONS + TRAINING_RUNS
            and s
        ),
        300,
        "training",
    )
    page.wait_for_function(f"document.querySelector('#train-progress').value == {TRAINING_RUNS}")
    page.click("#evaluate")
    page.wait_for_selector("#evaluations tbody tr", timeout=60000)
    evaluation = api(page, "GET", f"/api/sessions/{session_id}/evaluations")[0]
    assert evaluation["starts"] == 100 and 0 <= evaluation["success"] <= 100
    page.wait_for_timeout(2500)  # the value map refreshes at most once a second
    assert canvas_image(page, "#value-plot") != value_before
    page.locator("#value-plot").scroll_into_view_if_needed()  # the plots, for the picture
    screenshot(page, "studio-phase-two")

    # the download holds every step that was driven and learned
    with page.expect_download() as download:
        page.click("#download-log")
    archive = zipfile.ZipFile(io.BytesIO(open(download.value.path(), "rb").read()))
    records = [json.loads(line) for line in archive.read("log.jsonl").splitlines()]
    manifest = json.loads(archive.read("manifest.json"))
    steps = [r for r in records if r["kind"] == "step"]
    assert manifest["counts"]["steps"] == len(steps) == session["counters"]["steps"]
    driven = [r for r in steps if r["actor"] == "human" and r["phase"] == 1]
    assert len(driven) > 100 and all(r["learned"] for r in driven)
    assert sum(r["kind"] == "mark" for r in records) == 1
    assert {r["phase"] for r in steps if r["actor"] in ("learner", "exploration")} == {2}
    errors = [m for m in page.console_messages if m.startswith(("pageerror", "error"))]
    assert errors == []
