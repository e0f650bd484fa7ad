"""The server benches: statistics on hand-computed inputs, figures, and short real runs."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import nullcontext
from pathlib import Path
from types import SimpleNamespace

import pytest

import server.benches as benches
from server.benches import (
    Load,
    Recording,
    SessionSocket,
    ViserSocket,
    dropped_steps,
    judge,
    load_figures,
    load_targets,
    mean_period,
    parse_worlds,
    percentile,
    round_trips,
    step_periods,
    stop_process,
    studio_runs,
)
from server.cli import build_parser

STUDIO_KEYS = {
    "target_period_ms",
    "period_median_ms",
    "period_mean_ms",
    "ratio_median",
    "ratio_mean",
    "latency_p50_ms",
    "latency_p99_ms",
    "round_trip_p50_ms",
    "round_trip_p99_ms",
    "frames",
    "dropped",
    "overruns",
    "errors",
    "period_ok",
    "latency_ok",
}


# ---- statistics -------------------------------------------------------------------------
def test_percentile_interpolates_between_ranks_like_numpy() -> None:
    assert percentile([4.0, 1.0, 3.0, 2.0], 50) == 2.5
    assert percentile([1.0, 2.0, 3.0, 4.0], 0) == 1.0
    assert percentile([1.0, 2.0, 3.0, 4.0], 100) == 4.0
    assert percentile([10.0, 20.0], 25) == 12.5
    assert percentile(list(range(101)), 99) == 99
    assert percentile([7.0], 99) == 7.0
    assert percentile([], 50) is None


def test_percentile_refuses_q_outside_0_to_100() -> None:
    with pytest.raises(ValueError, match="0 to 100, got 101"):
        percentile([1.0], 101)


def test_dropped_steps_counts_the_gaps_in_the_step_counter() -> None:
    assert dropped_steps([0, 1, 2, 5, 6, 6, 9]) == 4  # 3, 4 and 7, 8 missing; 6 repeated
    assert dropped_steps([5, 3, 4]) == 0  # going back is not a loss
    assert dropped_steps([]) == 0
    assert dropped_steps([3]) == 0


def test_periods_come_from_frames_that_advanced_the_steps() -> None:
    # the connect frame (steps 0) only sets the baseline; the repeat at 1.15 is skipped
    arrivals = [0.0, 1.0, 1.1, 1.15, 1.2, 1.6]
    steps = [0, 1, 2, 2, 3, 4]
    assert step_periods(arrivals, steps) == pytest.approx([0.1, 0.1, 0.4])
    assert mean_period(arrivals, steps) == pytest.approx(0.2)  # 0.6 s for 3 steps


def test_a_lost_frame_spreads_its_interval_over_the_steps_it_spans() -> None:
    arrivals, steps = [0.0, 1.0, 1.05, 1.2], [0, 1, 2, 5]
    assert step_periods(arrivals, steps) == pytest.approx([0.05, 0.05])
    assert mean_period(arrivals, steps) == pytest.approx(0.05)


def test_no_period_without_two_advancing_frames() -> None:
    assert step_periods([0.0, 1.0], [0, 1]) == []
    assert mean_period([0.0, 1.0], [0, 1]) is None
    assert mean_period([], []) is None


def test_round_trip_ends_at_the_first_frame_reporting_the_command() -> None:
    sends = [(0, 0.0), (1, 0.05), (2, 0.10)]
    frames = [(0.02, -1), (0.03, 0), (0.12, 2), (0.2, 2)]  # seq 1 was overtaken by seq 2
    assert round_trips(sends, frames) == pytest.approx([0.03, 0.07, 0.02])


def test_round_trip_ignores_frames_older_than_the_command_and_unanswered_commands() -> None:
    sends = [(5, 1.0), (6, 1.05)]
    frames = [(0.5, 7), (1.2, 5)]
    assert round_trips(sends, frames) == pytest.approx([0.2])


# ---- figures and options ------------------------------------------------------------------
def test_judge_holds_the_period_within_5_percent_and_latency_under_50_ms() -> None:
    good = {"ratio_median": 1.04, "ratio_mean": 0.96, "latency_p99_ms": 49.9}
    assert judge(good) == {"period_ok": True, "latency_ok": True}
    assert not judge(good | {"ratio_mean": 1.06})["period_ok"]
    assert not judge(good | {"ratio_median": None})["period_ok"]
    assert not judge(good | {"latency_p99_ms": 50.0})["latency_ok"]


def test_worlds_option_is_checked_and_mountain_car_is_also_run_fast() -> None:
    assert parse_worlds(" corridor, mountain-car,corridor") == ["corridor", "mountain-car"]
    runs = studio_runs(["mountain-car"])
    assert [(r.label, r.speed) for r in runs] == [
        ("mountain-car", 1.0),
        ("mountain-car x4", 4.0),
    ]
    with pytest.raises(ValueError, match="'moon'"):
        parse_worlds("mountain-car,moon")
    with pytest.raises(ValueError, match="comma-separated"):
        parse_worlds(",")


def frame(steps: int, running: bool, latency: float = 1.0) -> dict:
    counters = {"steps": steps, "overruns": steps // 10}
    return {"counters": counters, "command_seq": steps, "running": running, "latency": latency}


def test_recording_keeps_running_latencies_and_sees_the_stop() -> None:
    recording = Recording()
    recording.add_frame(0.0, frame(0, running=False, latency=0.0))  # on connecting
    assert not recording.stopped.is_set()
    recording.add_frame(0.05, frame(1, running=True, latency=2.0))
    recording.add_frame(0.10, frame(12, running=True, latency=3.0))
    recording.add_frame(0.11, frame(12, running=False, latency=0.0))  # the loop stopped
    assert recording.latencies == [2.0, 3.0]
    assert recording.overruns == 1
    assert recording.stopped.is_set()


def driven(server: SimpleNamespace, period: float, count: int, latency: float) -> SessionSocket:
    socket = SessionSocket(server, "s", drives=True)  # type: ignore[arg-type]
    for step in range(count):
        socket.recording.add_frame(step * period, frame(step, running=True, latency=latency))
    return socket


def test_load_figures_pool_by_kind_and_judge_every_target() -> None:
    server = SimpleNamespace(port=1)
    periods = {"mountain-car": 0.05, "corridor": 1 / 3}
    drivers = [
        ("mountain-car", driven(server, 0.05, 40, 1.0)),
        ("mountain-car", driven(server, 0.06, 40, 60.0)),  # 20 % slow, and slow to answer
        ("corridor", driven(server, 1 / 3, 10, 5.0)),
    ]
    figures = load_figures(Load(drivers, [], []), periods, errors=[])
    car = figures["kinds"]["mountain-car"]
    assert car["sessions"] == 2
    assert car["worst_ratio_mean"] == pytest.approx(1.2)
    assert car["latency_p50_ms"] == pytest.approx(30.5)
    assert figures["kinds"]["corridor"]["worst_ratio_mean"] == pytest.approx(1.0)
    targets = load_targets(figures | {"peak_memory_bytes": 2**29})
    assert targets == {"period": False, "latency": False, "errors": True, "memory": True}
    figures = load_figures(Load(drivers[2:], [], []), periods, errors=["GET /x answered 500"])
    targets = load_targets(figures | {"peak_memory_bytes": 2**31})
    assert targets == {"period": True, "latency": True, "errors": False, "memory": False}


def test_stop_process_kills_a_server_that_ignores_sigterm(monkeypatch) -> None:
    monkeypatch.setattr(benches, "STOP_GRACE", 0.3)
    code = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(30)"
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    time.sleep(0.3)  # let it install the handler
    started = time.monotonic()
    stop_process(process)
    assert process.returncode == -signal.SIGKILL
    assert time.monotonic() - started < 3


# ---- real runs ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def studio_server() -> Iterator[benches.Server]:
    """One real server for both bench runs: starting one takes seconds."""
    with benches.running_server(benches.viewer_importable()) as server:
        yield server


@pytest.fixture
def shared(studio_server: benches.Server, monkeypatch) -> benches.Server:
    """The benches run on the module's server instead of starting their own."""
    monkeypatch.setattr(benches, "running_server", lambda viewer: nullcontext(studio_server))
    return studio_server


@pytest.mark.slow
def test_studio_bench_runs_on_a_real_server(shared: benches.Server, tmp_path: Path) -> None:
    out = tmp_path / "studio.json"
    argv = ["bench", "studio", "--seconds", "2", "--worlds", "mountain-car", "--json", str(out)]
    args = build_parser().parse_args(argv)
    figures = args.run(args)
    assert json.loads(json.dumps(figures)) == figures  # what --json writes
    normal, fast = figures["worlds"]
    assert (normal["label"], fast["label"]) == ("mountain-car", "mountain-car x4")
    assert (normal["target_period_ms"], fast["target_period_ms"]) == (50.0, 12.5)
    for row in (normal, fast):
        assert STUDIO_KEYS <= row.keys()
        assert row["frames"] > 10
        # behaviour, not timing: the loop runs near its period (the bench judges 5 %)
        assert 0.5 < row["ratio_median"] < 1.5
        assert isinstance(row["dropped"], int) and row["dropped"] >= 0
        assert 0 < row["latency_p50_ms"] <= row["latency_p99_ms"]
        assert row["round_trip_p50_ms"] > 0
        assert row["errors"] == []
        assert row["value_polls"] >= 1
        assert not shared.viewer or row["viser_messages"] > 0
    assert 0.5 < normal["ratio_mean"] < 1.5


@pytest.mark.slow
def test_load_bench_on_a_small_load(shared: benches.Server, monkeypatch) -> None:
    monkeypatch.setattr(benches, "LOAD_WORLDS", ("mountain-car", "corridor"))
    monkeypatch.setattr(benches, "LOAD_WATCHERS", 3)
    monkeypatch.setattr(benches, "LOAD_VISER", 1)
    args = build_parser().parse_args(["bench", "load", "--seconds", "1"])
    figures = args.run(args)
    assert set(figures["kinds"]) == {"mountain-car", "corridor"}
    watchers = figures["watchers"]
    assert watchers["session_watchers"] + watchers["viser_clients"] == 3
    assert watchers["watcher_frames"] > 10
    assert not shared.viewer or watchers["viser_messages"] > 0
    assert figures["errors"] == []
    assert 0 < figures["peak_memory_bytes"] < 2**31
    assert set(figures["targets"]) == {"period", "latency", "errors", "memory"}
    assert 0.5 < figures["kinds"]["mountain-car"]["worst_ratio_median"] < 1.5


def test_viser_socket_offers_the_installed_viser_protocol() -> None:
    socket = ViserSocket(SimpleNamespace(port=1))  # type: ignore[arg-type]
    assert socket.protocol.startswith("viser-v") and socket.url.endswith("/viser")
    asyncio.run(socket.close())  # closing a socket never opened is harmless
