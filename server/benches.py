"""``jaql bench studio`` and ``jaql bench load``: the studio server's real-time figures."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib
import importlib.metadata
import itertools
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed

from learner.experiments.benches import Bench

WORLDS = ("mountain-car", "line-car", "corridor", "obstacles")
FAST_SPEED = 4.0  # mountain-car is run a second time this much faster than real time
COMMAND_RATE = 20.0  # [Hz] the page sends the held stick this often
STICK_SWING = 4.0  # [s] one left-right-left swing of the simulated stick
VALUE_EVERY = 1.0  # [s] the page's value map asks this often
PERIOD_TOLERANCE = 0.05  # achieved period within 5 % of the target
LATENCY_TARGET = 50.0  # [ms] server-side latency, 99th percentile
MEMORY_TARGET = 2**30  # [bytes] the server's peak resident memory under load
LOAD_WORLDS = ("mountain-car",) * 4 + ("corridor",) * 4
LOAD_WATCHERS = 20  # read-only clients under load
LOAD_VISER = 4  # of those, connected to the 3-D view's socket (when it runs)
START_TIMEOUT = 60.0  # [s] for the server to answer its first request
STOP_GRACE = 5.0  # [s] after SIGTERM before SIGKILL
SETTLE = 2.0  # [s] wait for the frame that says a session stopped
MAX_MESSAGE = 64 * 2**20  # [bytes] viser sends meshes
KEPT_ERRORS = 20  # error texts kept in the figures; all are counted


class ServerError(RuntimeError):
    """The studio server could not be started or refused a request the bench needs."""


# ---- statistics ---------------------------------------------------------------------------
def percentile(values: Sequence[float], q: float) -> float | None:
    """The q-th percentile (0-100), linear between closest ranks as numpy's default;
    None for no values."""
    if not 0 <= q <= 100:
        raise ValueError(f"percentile q must be 0 to 100, got {q}")
    if not values:
        return None
    ordered = sorted(values)
    rank = q / 100 * (len(ordered) - 1)
    low = math.floor(rank)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)


def dropped_steps(steps: Sequence[int]) -> int:
    """Steps the server took that no frame reported: the gaps in the step counter."""
    return sum(max(0, after - before - 1) for before, after in itertools.pairwise(steps))


def advancing(arrivals: Sequence[float], steps: Sequence[int]) -> list[tuple[float, int]]:
    """(arrival, steps) of the frames whose step counter went past every earlier frame's;
    the first frame only sets the baseline (it may be the frame sent on connecting)."""
    marks: list[tuple[float, int]] = []
    highest: int | None = None
    for arrived, count in zip(arrivals, steps, strict=True):
        if highest is not None and count > highest:
            marks.append((arrived, count))
        highest = count if highest is None else max(highest, count)
    return marks


def step_periods(arrivals: Sequence[float], steps: Sequence[int]) -> list[float]:
    """Seconds per step between consecutive advancing frames: an interval spanning n
    steps (frames lost on the way) counts as n periods of a nth of it."""
    marks = advancing(arrivals, steps)
    return [(t1 - t0) / (s1 - s0) for (t0, s0), (t1, s1) in itertools.pairwise(marks)]


def mean_period(arrivals: Sequence[float], steps: Sequence[int]) -> float | None:
    """Seconds per step from the first advancing frame to the last (the long-run rate)."""
    marks = advancing(arrivals, steps)
    if len(marks) < 2:
        return None
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    return (t1 - t0) / (s1 - s0)


def round_trips(sends: Sequence[tuple[int, float]], frames: Sequence[tuple[float, int]]) -> list:
    """Seconds from sending command seq N to the first frame whose command_seq >= N.

    sends: (seq, sent) in sending order; frames: (arrival, command_seq) in arrival order.
    Commands no frame answered (sent after the last step) are left out."""
    trips, pending = [], 0
    for arrived, seen in frames:
        while pending < len(sends) and sends[pending][0] <= seen and sends[pending][1] <= arrived:
            trips.append(arrived - sends[pending][1])
            pending += 1
    return trips


def ratio(value: float | None, target: float) -> float | None:
    return None if value is None else value / target


def within(value: float | None, tolerance: float) -> bool:
    """Whether a ratio achieved/target is within the tolerance of 1 (no figure: not)."""
    return value is not None and abs(value - 1) <= tolerance


def ms(seconds: float | None) -> float | None:
    return None if seconds is None else 1000 * seconds


# ---- the server -----------------------------------------------------------------------------
def free_port() -> int:
    """A port free now on loopback (another process could take it first: unlikely)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def viewer_importable() -> bool:
    """Whether the 3-D view's modules import: the server crashes on start if they do not."""
    try:
        importlib.import_module("server.viewer")
        importlib.import_module("server.viewer_proxy")
    except Exception:  # any import-time failure means: run without it
        return False
    return True


@dataclass
class Server:
    """A studio server running as a child process."""

    process: subprocess.Popen
    port: int
    log_path: Path
    viewer: bool

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def peak_memory(self) -> int | None:
        """The process's peak resident memory [bytes] (VmHWM); None off Linux."""
        try:
            status = Path(f"/proc/{self.process.pid}/status").read_text()
        except OSError:
            return None
        for line in status.splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
        return None

    def log_problems(self) -> list[str]:
        """Lines of the server's output that report an error or a traceback."""
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return [line for line in text.splitlines() if "Traceback" in line or "ERROR" in line]

    def log_tail(self, lines: int = 30) -> str:
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


def _serve_command(port: int, data_dir: Path, viewer: bool) -> list[str]:
    command = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1"]
    command += ["--port", str(port), "--data-dir", str(data_dir)]
    return command + ([] if viewer else ["--no-viewer"])


@contextlib.contextmanager
def running_server(viewer: bool) -> Iterator[Server]:
    """A real uvicorn server on a free loopback port with a temporary data dir; stopped at
    the end, on an exception and on Ctrl-C alike."""
    with tempfile.TemporaryDirectory(prefix="jaql-bench-") as folder:
        port, log_path = free_port(), Path(folder) / "server.log"
        with log_path.open("wb") as log:
            process = subprocess.Popen(
                _serve_command(port, Path(folder) / "data", viewer),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        server = Server(process, port, log_path, viewer)
        try:
            _wait_ready(server)
            server.viewer = viewer and _viewer_answers(server)
            yield server
        finally:
            stop_process(process)


def _wait_ready(server: Server) -> None:
    deadline = time.monotonic() + START_TIMEOUT
    with httpx.Client(base_url=server.base, timeout=2.0, trust_env=False) as client:
        while time.monotonic() < deadline:
            if server.process.poll() is not None:
                raise ServerError(
                    f"the server exited with code {server.process.returncode} on starting:\n"
                    f"{server.log_tail()}"
                )
            with contextlib.suppress(httpx.HTTPError):
                if client.get("/api/worlds").status_code == 200:
                    return
            time.sleep(0.1)
    raise ServerError(
        f"the server did not answer within {START_TIMEOUT:.0f} s:\n{server.log_tail()}"
    )


def _viewer_answers(server: Server) -> bool:
    with contextlib.suppress(httpx.HTTPError):
        answer = httpx.get(f"{server.base}/viser/", timeout=10.0, trust_env=False)
        return answer.status_code == 200
    return False


def stop_process(process: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL if it has not gone within STOP_GRACE seconds."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(STOP_GRACE)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


# ---- REST ------------------------------------------------------------------------------------
class Api:
    """The REST calls the benches make; every non-2xx answer is counted as an error."""

    def __init__(self, client: httpx.AsyncClient) -> None:
        self.client = client
        self.errors: list[str] = []

    async def call(self, method: str, path: str, body: dict | None = None) -> Any:
        """The answer's JSON; ServerError on a non-2xx answer (recorded first)."""
        answer = await self.client.request(method, path, json=body)
        if answer.is_success:
            return answer.json() if answer.content else None
        problem = f"{method} {path} answered {answer.status_code}: {answer.text[:200]}"
        self.errors.append(problem)
        raise ServerError(problem)

    async def periods(self) -> dict[str, float]:
        """Each world's control period [s], as the server states it."""
        return {world["id"]: world["period"] for world in await self.call("GET", "/api/worlds")}

    async def new_session(self, world: str, speed: float) -> str:
        """A hedger session driven by a human in phase one, at this speed; not started."""
        session = await self.call("POST", "/api/sessions", {"world": world, "learner": "hedger"})
        path = f"/api/sessions/{session['id']}"
        await self.call("POST", f"{path}/phase", {"phase": 1, "driver": "human"})
        if speed != 1.0:
            await self.call("PUT", f"{path}/parameters", {"parameters": {"speed": speed}})
        return session["id"]


@contextlib.asynccontextmanager
async def api_for(server: Server):
    async with httpx.AsyncClient(base_url=server.base, timeout=30.0, trust_env=False) as client:
        yield Api(client)


# ---- websocket clients ---------------------------------------------------------------------
@dataclass
class Recording:
    """What one client saw of a session's socket (times: this process's monotonic clock)."""

    arrivals: list[float] = field(default_factory=list)  # [s] of every state frame
    steps: list[int] = field(default_factory=list)  # counters.steps of every state frame
    command_seqs: list[int] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)  # [ms] of frames from running steps
    sends: list[tuple[int, float]] = field(default_factory=list)  # (seq, sent) commands
    overruns: int = 0  # the server's count, from the newest frame
    errors: list[str] = field(default_factory=list)
    seen_running: bool = False
    stopped: asyncio.Event = field(default_factory=asyncio.Event)

    def add_frame(self, arrived: float, frame: dict) -> None:
        self.arrivals.append(arrived)
        self.steps.append(frame["counters"]["steps"])
        self.command_seqs.append(frame["command_seq"])
        self.overruns = frame["counters"]["overruns"]
        if frame["running"]:
            self.latencies.append(frame["latency"])
            self.seen_running = True
        elif self.seen_running:  # the frame the control loop sends when it stops
            self.stopped.set()


class SessionSocket:
    """A page's connection to /api/sessions/{id}/ws: reads every frame; a driver also holds
    the stick, sending commands at 20 Hz."""

    def __init__(self, server: Server, session_id: str, drives: bool) -> None:
        self.url = f"ws://127.0.0.1:{server.port}/api/sessions/{session_id}/ws"
        self.drives, self.recording = drives, Recording()
        self.socket: ClientConnection | None = None
        self.tasks: list[asyncio.Task] = []
        self.closing = False

    async def open(self) -> None:
        self.socket = await connect(self.url, max_size=MAX_MESSAGE, proxy=None)
        self.tasks.append(asyncio.create_task(self._read()))
        if self.drives:
            self.tasks.append(asyncio.create_task(self._send()))

    async def close(self) -> None:
        self.closing = True
        await cancel(self.tasks[1:])  # the sender; the reader ends with the socket
        if self.socket is not None:
            await self.socket.close()
        await asyncio.gather(*self.tasks[:1], return_exceptions=True)

    async def _read(self) -> None:
        try:
            async for text in self.socket:
                self._receive(time.monotonic(), text)
        except ConnectionClosed as error:
            if not self.closing:
                self.recording.errors.append(f"session socket closed by the server: {error}")
            return
        if not self.closing:
            self.recording.errors.append("session socket closed by the server")

    def _receive(self, arrived: float, text: str | bytes) -> None:
        message = json.loads(text)
        if message.get("type") == "state":
            self.recording.add_frame(arrived, message)
        elif message.get("type") == "error":
            self.recording.errors.append(f"error message: {message.get('detail')}")

    async def _send(self) -> None:
        """x swings slowly left and right (sin of time) on a fixed 20 Hz schedule."""
        start = next_time = time.monotonic()
        seq = 0
        while True:
            x = round(math.sin(2 * math.pi * (next_time - start) / STICK_SWING), 3)
            command = {"type": "command", "v": 1, "seq": seq, "x": x, "y": 0.0}
            self.recording.sends.append((seq, time.monotonic()))
            await self.socket.send(json.dumps(command))
            seq += 1
            next_time += 1 / COMMAND_RATE
            await asyncio.sleep(max(0.0, next_time - time.monotonic()))


class ViserSocket:
    """The 3-D view's client, connected through the studio's proxy: it only reads."""

    def __init__(self, server: Server) -> None:
        self.url = f"ws://127.0.0.1:{server.port}/viser"
        self.protocol = f"viser-v{importlib.metadata.version('viser')}"
        self.messages = self.bytes = 0
        self.errors: list[str] = []
        self.socket: ClientConnection | None = None
        self.task: asyncio.Task | None = None
        self.closing = False

    async def open(self) -> None:
        self.socket = await connect(
            self.url,
            subprotocols=[self.protocol],  # type: ignore[list-item]
            max_size=MAX_MESSAGE,
            compression=None,
            proxy=None,
        )
        self.task = asyncio.create_task(self._read())

    async def close(self) -> None:
        self.closing = True
        if self.socket is not None:
            await self.socket.close()
        if self.task is not None:
            await asyncio.gather(self.task, return_exceptions=True)

    async def _read(self) -> None:
        try:
            async for message in self.socket:
                self.messages += 1
                self.bytes += len(message)
        except ConnectionClosed as error:
            if not self.closing:
                self.errors.append(f"viser socket closed by the server: {error}")
            return
        if not self.closing:
            self.errors.append("viser socket closed by the server")


async def cancel(tasks: Sequence[asyncio.Task]) -> None:
    for task in tasks:
        task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


async def wait_stopped(recordings: Sequence[Recording]) -> None:
    """Until each socket has had its session's last frame, or SETTLE seconds."""
    waits = [r.stopped.wait() for r in recordings]
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(asyncio.gather(*waits), SETTLE)


@dataclass
class ValuePoller:
    """The page's value map: GET /value once a second."""

    api: Api
    session_id: str
    durations: list[float] = field(default_factory=list)  # [s] of the answered polls
    problems: list[str] = field(default_factory=list)

    async def run(self) -> None:
        path = f"/api/sessions/{self.session_id}/value?dims=0,1&resolution=32"
        while True:
            started = time.monotonic()
            try:
                await self.api.call("GET", path)
                self.durations.append(time.monotonic() - started)
            except (ServerError, httpx.HTTPError) as error:  # the page would try again
                self.problems.append(f"value map: {error!r}")
            await asyncio.sleep(max(0.0, VALUE_EVERY - (time.monotonic() - started)))


# ---- figures ---------------------------------------------------------------------------------
def session_figures(recording: Recording, target: float) -> dict[str, Any]:
    """Period, latency, round trip and losses of one session as one client saw them."""
    periods = step_periods(recording.arrivals, recording.steps)
    median, mean = percentile(periods, 50), mean_period(recording.arrivals, recording.steps)
    frames = list(zip(recording.arrivals, recording.command_seqs, strict=True))
    trips = [ms(t) for t in round_trips(recording.sends, frames)]
    return {
        "target_period_ms": ms(target),
        "period_median_ms": ms(median),
        "period_mean_ms": ms(mean),
        "ratio_median": ratio(median, target),
        "ratio_mean": ratio(mean, target),
        "latency_p50_ms": percentile(recording.latencies, 50),
        "latency_p99_ms": percentile(recording.latencies, 99),
        "latency_max_ms": max(recording.latencies, default=None),
        "round_trip_p50_ms": percentile(trips, 50),
        "round_trip_p99_ms": percentile(trips, 99),
        "frames": len(recording.arrivals),
        "steps": max(recording.steps, default=0),
        "dropped": dropped_steps(recording.steps),
        "overruns": recording.overruns,
        "errors": list(recording.errors),
    }


def judge(figures: dict[str, Any]) -> dict[str, bool]:
    """The studio's targets: period within 5 % (median and mean), server latency p99."""
    period_ok = within(figures["ratio_median"], PERIOD_TOLERANCE) and within(
        figures["ratio_mean"], PERIOD_TOLERANCE
    )
    p99 = figures["latency_p99_ms"]
    return {"period_ok": period_ok, "latency_ok": p99 is not None and p99 < LATENCY_TARGET}


def cell(value: float | None, spec: str = ".1f", width: int = 7) -> str:
    """A table cell; '-' where there is no figure."""
    return f"{'-' if value is None else format(value, spec):>{width}s}"


def verdict(ok: bool) -> str:
    return "pass" if ok else "FAIL"


# ---- jaql bench studio -------------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    world: str
    speed: float

    @property
    def label(self) -> str:
        return self.world if self.speed == 1.0 else f"{self.world} x{self.speed:g}"


def studio_runs(worlds: Sequence[str]) -> list[Run]:
    """Every world once at real time, and mountain-car again FAST_SPEED times faster."""
    runs = [Run(world, 1.0) for world in worlds]
    if "mountain-car" in worlds:
        runs.append(Run("mountain-car", FAST_SPEED))
    return runs


async def studio_world(server: Server, api: Api, run: Run, seconds: float) -> dict[str, Any]:
    """One session driven for `seconds` with the page, the plots and the 3-D view open."""
    target = (await api.periods())[run.world] / run.speed
    session_id = await api.new_session(run.world, run.speed)
    driver = SessionSocket(server, session_id, drives=True)
    viser = ViserSocket(server) if server.viewer else None
    poller = ValuePoller(api, session_id)
    async with contextlib.AsyncExitStack() as sockets:  # closed on an error too
        for client in (driver, viser):
            if client is not None:
                await client.open()
                sockets.push_async_callback(client.close)
        await drive(api, [session_id], [driver.recording], seconds, [poller])
    return _studio_row(run, driver, viser, poller, target)


async def drive(
    api: Api,
    ids: Sequence[str],
    recordings: Sequence[Recording],
    seconds: float,
    pollers: Sequence[ValuePoller] = (),
) -> None:
    """Start the sessions, let them run for `seconds`, stop them and wait for their last frames."""
    await asyncio.gather(*(api.call("POST", f"/api/sessions/{i}/start") for i in ids))
    polling = [asyncio.create_task(p.run()) for p in pollers]
    try:
        await asyncio.sleep(seconds)
    finally:
        await cancel(polling)
    await asyncio.gather(*(api.call("POST", f"/api/sessions/{i}/stop") for i in ids))
    await wait_stopped(recordings)


def _studio_row(
    run: Run, driver: SessionSocket, viser: ViserSocket | None, poller: ValuePoller, target: float
) -> dict[str, Any]:
    row = {"world": run.world, "speed": run.speed, "label": run.label}
    row |= session_figures(driver.recording, target)
    row["errors"] += poller.problems + (viser.errors if viser is not None else [])
    row |= {
        "value_polls": len(poller.durations),
        "value_failures": len(poller.problems),
        "value_p50_ms": percentile([ms(d) for d in poller.durations], 50),
        "value_max_ms": ms(max(poller.durations, default=None)),
        "viser_messages": None if viser is None else viser.messages,
    }
    return row | judge(row)


def progress(index: int, total: int, row: dict[str, Any]) -> None:
    print(
        f"[{index}/{total}] {row['label']}: {row['frames']} frames, period mean "
        f"{cell(row['period_mean_ms'], '.2f', 0)} ms (target {row['target_period_ms']:.2f}), "
        f"latency p99 {cell(row['latency_p99_ms'], '.2f', 0)} ms, {row['dropped']} dropped, "
        f"{len(row['errors'])} errors",
        flush=True,
    )


async def studio(server: Server, runs: list[Run], seconds: float) -> list[dict[str, Any]]:
    rows = []
    async with api_for(server) as api:
        for index, run in enumerate(runs, 1):
            rows.append(await studio_world(server, api, run, seconds))
            progress(index, len(runs), rows[-1])
    return rows


# (heading, unit, key, format, width) of the studio table's figure columns
STUDIO_COLUMNS = (
    ("target", "[ms]", "target_period_ms", ".2f", 6),
    ("median", "[ms]", "period_median_ms", ".2f", 6),
    ("mean", "[ms]", "period_mean_ms", ".2f", 6),
    ("ratio", "", "ratio_mean", ".3f", 5),
    ("lat50", "[ms]", "latency_p50_ms", ".2f", 6),
    ("lat99", "[ms]", "latency_p99_ms", ".2f", 6),
    ("rtt50", "[ms]", "round_trip_p50_ms", ".1f", 6),
    ("rtt99", "[ms]", "round_trip_p99_ms", ".1f", 6),
)
STUDIO_COUNTS = (("frames", "frames", 6), ("drop", "dropped", 4), ("over", "overruns", 4))


def studio_heading() -> str:
    names = " ".join(f"{name:>{width}s}" for name, _, _, _, width in STUDIO_COLUMNS)
    units = " ".join(f"{unit:>{width}s}" for _, unit, _, _, width in STUDIO_COLUMNS)
    counts = " ".join(f"{name:>{width}s}" for name, _, width in STUDIO_COUNTS)
    return f"{'world':16s} {names} {counts} err period latency\n{'':16s} {units}"


def studio_line(row: dict[str, Any]) -> str:
    figures = " ".join(cell(row[key], spec, width) for _, _, key, spec, width in STUDIO_COLUMNS)
    counts = " ".join(f"{row[key]:{width}d}" for _, key, width in STUDIO_COUNTS)
    verdicts = f"{verdict(row['period_ok']):>6s} {verdict(row['latency_ok']):>7s}"
    return f"{row['label']:16s} {figures} {counts} {len(row['errors']):3d} {verdicts}"


def print_studio(rows: list[dict[str, Any]], seconds: float, viewer: bool) -> None:
    print(
        f"\nstudio server, {seconds:g} s per world, joystick at {COMMAND_RATE:g} Hz, value map "
        f"every {VALUE_EVERY:g} s, 3-D view {'connected' if viewer else 'not running'}"
    )
    print(studio_heading())
    for row in rows:
        print(studio_line(row))
    print(
        "period: median and mean time per step between frames that advanced counters.steps,\n"
        "  from client arrival times; ratio = mean / target.\n"
        "lat: server-side latency (frame.latency: step start to frame ready); rtt: client round\n"
        "  trip, command sent to the first frame reporting it. Robot worlds step every 1/3 s, so\n"
        "  their round trip includes waiting for the next step: the 50 ms target is judged on\n"
        "  the server-side latency in every world.\n"
        f"targets: period median and mean within {100 * PERIOD_TOLERANCE:g} % of the target; "
        f"latency p99 < {LATENCY_TARGET:g} ms."
    )
    for row in rows:
        for problem in row["errors"][:5]:
            print(f"  {row['label']}: {problem}")


def add_studio_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0, help="per world (default 10)")
    parser.add_argument(
        "--worlds", default=",".join(WORLDS), help=f"comma-separated (default {','.join(WORLDS)})"
    )
    parser.add_argument("--no-viewer", action="store_true", help="run without the 3-D view")


def parse_worlds(text: str) -> list[str]:
    worlds = [w.strip() for w in text.split(",") if w.strip()]
    unknown = [w for w in worlds if w not in WORLDS]
    if unknown or not worlds:
        raise ValueError(
            f"--worlds {text!r}: unknown or no world {unknown}; give a comma-separated list "
            f"of {', '.join(WORLDS)}"
        )
    return list(dict.fromkeys(worlds))


def check_seconds(seconds: float) -> None:
    if not seconds > 0 or math.isinf(seconds):
        raise ValueError(f"--seconds must be a positive number of seconds, got {seconds}")


def run_studio(args: argparse.Namespace) -> dict:
    check_seconds(args.seconds)
    runs = studio_runs(parse_worlds(args.worlds))
    viewer = not args.no_viewer and viewer_importable()
    try:
        with running_server(viewer) as server:
            print(f"studio server at {server.base} (3-D view {'on' if server.viewer else 'off'})")
            rows = asyncio.run(studio(server, runs, args.seconds))
            problems = server.log_problems()
    except ServerError as error:
        raise SystemExit(f"jaql bench studio: {error}") from error
    except KeyboardInterrupt:
        raise SystemExit("jaql bench studio: interrupted; the server was stopped") from None
    print_studio(rows, args.seconds, server.viewer)
    print_log_problems(problems)
    ok = all(row["period_ok"] and row["latency_ok"] for row in rows)
    return {
        "seconds": args.seconds,
        "viewer": server.viewer,
        "worlds": rows,
        "server_log_problems": problems[:KEPT_ERRORS],
        "ok": ok,
    }


def print_log_problems(problems: list[str]) -> None:
    if problems:
        print(f"\nthe server logged {len(problems)} error lines, the first:")
        for line in problems[:5]:
            print(f"  {line}")


# ---- jaql bench load -----------------------------------------------------------------------
@dataclass
class Load:
    """Every client of the load bench."""

    drivers: list[tuple[str, SessionSocket]]  # (world, the session's driving page)
    watchers: list[SessionSocket]
    vis: list[ViserSocket]

    def sockets(self) -> list[SessionSocket | ViserSocket]:
        return [*(d for _, d in self.drivers), *self.watchers, *self.vis]


async def open_load(server: Server, api: Api) -> tuple[Load, list[str]]:
    """The sessions, one driver each, and the read-only clients spread over them."""
    ids = [await api.new_session(world, 1.0) for world in LOAD_WORLDS]
    drivers = [
        (w, SessionSocket(server, i, drives=True)) for w, i in zip(LOAD_WORLDS, ids, strict=True)
    ]
    n_viser = LOAD_VISER if server.viewer else 0
    watchers = [
        SessionSocket(server, ids[k % len(ids)], drives=False)
        for k in range(LOAD_WATCHERS - n_viser)
    ]
    load = Load(drivers, watchers, [ViserSocket(server) for _ in range(n_viser)])
    await asyncio.gather(*(s.open() for s in load.sockets()))
    return load, ids


async def load_run(server: Server, seconds: float) -> dict[str, Any]:
    """All sessions at once for `seconds`, in this one event loop; the server's peak memory
    is read before it stops."""
    async with api_for(server) as api:
        periods = await api.periods()
        load, ids = await open_load(server, api)
        try:
            print(f"{len(ids)} sessions, {len(load.sockets())} sockets open; running {seconds:g} s")
            await drive(api, ids, [d.recording for _, d in load.drivers], seconds)
            peak = server.peak_memory()
        finally:
            await asyncio.gather(*(s.close() for s in load.sockets()))
    figures = load_figures(load, periods, api.errors)
    return figures | {"peak_memory_bytes": peak}


def worst(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The session whose period strays furthest from its target (no figure: the worst)."""

    def error(row: dict[str, Any]) -> float:
        ratios = (row["ratio_mean"], row["ratio_median"])
        return math.inf if None in ratios else max(abs(r - 1) for r in ratios)

    return max(rows, key=error)


def kind_figures(rows: list[dict[str, Any]], latencies: list[float]) -> dict[str, Any]:
    """One session kind: latencies pooled over its sessions, the worst session's period."""
    means = [r["period_mean_ms"] for r in rows if r["period_mean_ms"] is not None]
    bad = worst(rows)
    return {
        "sessions": len(rows),
        "target_period_ms": rows[0]["target_period_ms"],
        "period_mean_ms": sum(means) / len(means) if means else None,
        "worst_period_mean_ms": bad["period_mean_ms"],
        "worst_period_median_ms": bad["period_median_ms"],
        "worst_ratio_mean": bad["ratio_mean"],
        "worst_ratio_median": bad["ratio_median"],
        "latency_p50_ms": percentile(latencies, 50),
        "latency_p99_ms": percentile(latencies, 99),
        "latency_max_ms": max(latencies, default=None),
        "overruns": sum(r["overruns"] for r in rows),
        "dropped": sum(r["dropped"] for r in rows),
        "errors": sum(len(r["errors"]) for r in rows),
    }


def load_figures(load: Load, periods: dict[str, float], errors: list[str]) -> dict[str, Any]:
    """Per session, per kind and for the watchers; errors: those found outside the sockets."""
    sessions = [
        {"world": world} | session_figures(driver.recording, periods[world])
        for world, driver in load.drivers
    ]
    kinds = {}
    for kind in dict.fromkeys(world for world, _ in load.drivers):
        pooled = [x for w, d in load.drivers if w == kind for x in d.recording.latencies]
        kinds[kind] = kind_figures([r for r in sessions if r["world"] == kind], pooled)
    errors = [*errors, *(e for s in sessions for e in s["errors"])]
    errors += [e for w in load.watchers for e in w.recording.errors]
    errors += [e for v in load.vis for e in v.errors]
    return {
        "kinds": kinds,
        "sessions": sessions,
        "watchers": watcher_figures(load),
        "errors": errors,
    }


def watcher_figures(load: Load) -> dict[str, int]:
    return {
        "session_watchers": len(load.watchers),
        "watcher_frames": sum(len(w.recording.arrivals) for w in load.watchers),
        "watcher_dropped": sum(dropped_steps(w.recording.steps) for w in load.watchers),
        "viser_clients": len(load.vis),
        "viser_messages": sum(v.messages for v in load.vis),
    }


def load_targets(figures: dict[str, Any]) -> dict[str, bool]:
    kinds = figures["kinds"].values()
    peak = figures["peak_memory_bytes"]
    return {
        "period": all(
            within(k["worst_ratio_mean"], PERIOD_TOLERANCE)
            and within(k["worst_ratio_median"], PERIOD_TOLERANCE)
            for k in kinds
        ),
        "latency": all(
            k["latency_p99_ms"] is not None and k["latency_p99_ms"] < LATENCY_TARGET for k in kinds
        ),
        "errors": not figures["errors"],
        "memory": peak is not None and peak < MEMORY_TARGET,
    }


LOAD_HEADER = (
    f"{'kind':14s} {'n':>2s} {'target':>7s} {'mean':>7s} {'w.med':>7s} {'w.mean':>7s} "
    f"{'w.ratio':>7s} {'lat p50':>7s} {'lat p99':>7s} {'lat max':>7s} {'overrun':>7s} "
    f"{'dropped':>7s} {'errors':>6s}"
)


def load_line(kind: str, k: dict[str, Any]) -> str:
    return (
        f"{kind:14s} {k['sessions']:2d} {cell(k['target_period_ms'], '.2f')} "
        f"{cell(k['period_mean_ms'], '.2f')} {cell(k['worst_period_median_ms'], '.2f')} "
        f"{cell(k['worst_period_mean_ms'], '.2f')} "
        f"{cell(k['worst_ratio_mean'], '.3f')} {cell(k['latency_p50_ms'], '.2f')} "
        f"{cell(k['latency_p99_ms'], '.2f')} {cell(k['latency_max_ms'], '.2f')} "
        f"{k['overruns']:7d} {k['dropped']:7d} {k['errors']:6d}"
    )


def print_load(figures: dict[str, Any], seconds: float) -> None:
    w = figures["watchers"]
    print(
        f"\n{len(LOAD_WORLDS)} real-time sessions at once for {seconds:g} s, each driven at "
        f"{COMMAND_RATE:g} Hz; {w['session_watchers']} read-only session sockets, "
        f"{w['viser_clients']} 3-D view sockets"
    )
    print(LOAD_HEADER)
    for kind, k in figures["kinds"].items():
        print(load_line(kind, k))
    peak = figures["peak_memory_bytes"]
    print(
        "periods [ms]: mean over the kind's sessions; w.: the worst session's median, mean and\n"
        "mean / target; latency [ms]: server-side, pooled over the kind's sessions.\n"
        f"watchers: {w['watcher_frames']} frames, "
        f"{w['watcher_dropped']} dropped; 3-D view: {w['viser_messages']} messages; "
        f"server peak memory {cell(None if peak is None else peak / 2**20, '.0f', 0)} MiB"
    )
    for name, ok in figures["targets"].items():
        print(f"  {TARGET_TEXT[name]:56s} {verdict(ok)}")
    for problem in figures["errors"][:5]:
        print(f"  error: {problem}")


TARGET_TEXT = {
    "period": f"period within {100 * PERIOD_TOLERANCE:g} % (worst session, median and mean)",
    "latency": f"server latency p99 < {LATENCY_TARGET:g} ms",
    "errors": "no errors, non-2xx answers or disconnects",
    "memory": f"server peak memory < {MEMORY_TARGET / 2**30:g} GiB",
}


def add_load_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=60.0, help="of load (default 60)")
    parser.add_argument("--no-viewer", action="store_true", help="run without the 3-D view")


def run_load(args: argparse.Namespace) -> dict:
    check_seconds(args.seconds)
    viewer = not args.no_viewer and viewer_importable()
    try:
        with running_server(viewer) as server:
            print(f"studio server at {server.base} (3-D view {'on' if server.viewer else 'off'})")
            figures = asyncio.run(load_run(server, args.seconds))
            problems = server.log_problems()
    except ServerError as error:
        raise SystemExit(f"jaql bench load: {error}") from error
    except KeyboardInterrupt:
        raise SystemExit("jaql bench load: interrupted; the server was stopped") from None
    figures["errors"] += [f"server log: {line}" for line in problems]
    figures |= {"seconds": args.seconds, "viewer": server.viewer}
    figures["targets"] = load_targets(figures)
    figures["ok"] = all(figures["targets"].values())
    print_load(figures, args.seconds)
    figures["errors"] = figures["errors"][:KEPT_ERRORS]
    return figures


SERVER_BENCHES = [
    Bench(
        "studio",
        "the studio server in real time: period, latency and round trip per world",
        add_studio_arguments,
        run_studio,
    ),
    Bench(
        "load",
        "8 real-time sessions and 20 watchers at once: period, latency, errors, memory",
        add_load_arguments,
        run_load,
    ),
]
