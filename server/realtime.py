"""Real-time control loops and message fan-out to websockets and the 3-D view (Smart 2002, 5.4)."""

from __future__ import annotations

import asyncio
import logging
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pydantic import BaseModel

from server.schemas import Event, Scene, StateFrame
from server.sessions import Session

log = logging.getLogger("jaql.realtime")
QUEUE_LIMIT = 256  # messages waiting for one slow client before the oldest are dropped
DECIDE_SHARE = 0.8  # of a period a decision may take before the safe action replaces it
Q_EVERY = 0.1  # [s] the Q curve is computed at most this often (a plot, not the control)
CATCH_UP_STEPS, CATCH_UP_TIME = 5, 0.25  # behind by more than both: reset the schedule
LANE_SLICE = 0.008  # [s] backups per turn of the learning lane
LANE_SHARE = 0.25  # a turn is at most this share of the fastest running period
LANE_REST = 0.006  # [s] the lane pauses this long between turns: control steps come first


class Hub:
    """Owns the control loop of every running session and fans each session's messages out
    to its websocket clients and, for the followed session, to the viser view."""

    def __init__(self, viewer: Any | None = None) -> None:
        self.viewer = viewer
        self.loop: asyncio.AbstractEventLoop | None = None
        self.queues: dict[str, set[asyncio.Queue[str]]] = defaultdict(set)
        self.tasks: dict[str, asyncio.Task] = {}
        self.dropped = 0  # frames dropped for slow clients
        self.learners: dict[str, Session] = {}  # sessions the learning lane serves
        self.lane: asyncio.Task | None = None
        # Every session's control steps run on this one thread, one after another: steps
        # that coincide (sessions started together share a phase) would otherwise fight
        # over the GIL and each take several times as long.
        self.control = ThreadPoolExecutor(max_workers=1, thread_name_prefix="control")

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop

    # ---- fan-out -----------------------------------------------------------------------
    def subscribe(self, session_id: str) -> asyncio.Queue[str]:
        queue: asyncio.Queue[str] = asyncio.Queue(QUEUE_LIMIT)
        self.queues[session_id].add(queue)
        return queue

    def unsubscribe(self, session_id: str, queue: asyncio.Queue[str]) -> None:
        self.queues[session_id].discard(queue)

    def publish(self, session: Session, messages: list[BaseModel]) -> None:
        """Send messages to everyone watching the session; callable from any thread."""
        if not messages:
            return
        texts = [m.model_dump_json() for m in messages]
        self._to_viewer(session.id, messages)
        if self.loop is None:
            return
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self.loop:
            self._fan_out(session.id, texts)
        else:
            self.loop.call_soon_threadsafe(self._fan_out, session.id, texts)

    def _fan_out(self, session_id: str, texts: list[str]) -> None:
        for queue in list(self.queues.get(session_id, ())):
            for text in texts:
                if queue.full():
                    queue.get_nowait()  # a slow client misses old frames, never new ones
                    self.dropped += 1
                queue.put_nowait(text)

    def _to_viewer(self, session_id: str, messages: list[BaseModel]) -> None:
        viewer = self.viewer
        if viewer is None or viewer.followed_session != session_id:
            return
        for message in messages:
            if isinstance(message, StateFrame):
                viewer.show_frame(message.model_dump())
            elif isinstance(message, Scene):
                viewer.show_scene(message.model_dump())
            elif isinstance(message, Event) and message.kind == "episode":
                viewer.end_episode()

    def follow(self, session: Session) -> None:
        """The 3-D view shows this session from now on."""
        if self.viewer is None:
            return
        self.viewer.follow(session.id)
        self.viewer.show_scene(session.scene().model_dump())

    # ---- control loops -----------------------------------------------------------------
    def ensure_running(self, session: Session) -> None:
        """Start the session's control loop if it is running and has none; any thread."""
        if self.loop is None:
            raise RuntimeError("the hub is not bound to the server's event loop")
        self.loop.call_soon_threadsafe(self._start_task, session)

    def _start_task(self, session: Session) -> None:
        task = self.tasks.get(session.id)
        if session.running and (task is None or task.done()):
            self.tasks[session.id] = self.loop.create_task(self._control(session))
        self.learners[session.id] = session
        if self.lane is None or self.lane.done():
            self.lane = self.loop.create_task(self._learning_lane())

    def forget(self, session_id: str) -> None:
        """A deleted session: the lane stops serving it."""
        self.learners.pop(session_id, None)

    def _lane_turn(self) -> float:
        """[s] one turn of backups: short beside the fastest running control period, since
        a step waits for the lock while a turn holds it."""
        periods = [
            s.spec.info.period / s.parameters.speed for s in self.learners.values() if s.running
        ]
        return min([LANE_SLICE, *(LANE_SHARE * p for p in periods)])

    async def _learning_lane(self) -> None:
        """One lane does every session's backups, a short slice at a time, so learning
        never delays a control step for long and eight sessions' learning cannot take
        more than one core between them; under load, learning lags (pending grows)."""
        while True:
            busy = [s for s in list(self.learners.values()) if s.wants_learning]
            if not busy:
                await asyncio.sleep(0.02)
                continue
            turn = self._lane_turn()
            for session in busy:
                try:
                    events = await asyncio.to_thread(session.learn_slice, turn)
                except Exception:  # one session's failure must not stop the others' learning
                    log.exception("learning lane: session %s failed; it is left out", session.id)
                    self.forget(session.id)
                    continue
                self.publish(session, events)
                await asyncio.sleep(LANE_REST)

    async def _control(self, session: Session) -> None:
        """Step the world at its own period over the speed factor, in real time."""
        next_time = time.monotonic()
        last_q = -1.0
        while session.running:
            period = session.spec.info.period / session.parameters.speed
            started = time.monotonic()
            with_q = started - last_q >= Q_EVERY
            deadline = started + DECIDE_SHARE * period
            overruns = session.overruns
            messages = await self.loop.run_in_executor(
                self.control, session.tick, started, deadline, with_q
            )
            if with_q:
                last_q = started
            if time.monotonic() - started > period and session.overruns == overruns:
                session.overruns += 1  # a missed deadline (the safe action counts itself)
            self.publish(session, messages)
            next_time += period
            delay = next_time - time.monotonic()
            # A late step is made up at once, so simulated time keeps pace; only after a
            # real stall is the schedule reset (rather than a burst of catch-up steps).
            if delay < -max(CATCH_UP_STEPS * period, CATCH_UP_TIME):
                next_time, delay = time.monotonic(), 0.0
            await asyncio.sleep(max(delay, 0.0))
        self.publish(session, [session.frame(with_q=False)])

    async def stop_all(self) -> None:
        tasks = [t for t in [*self.tasks.values(), self.lane] if t is not None and not t.done()]
        for task in tasks:
            task.cancel()
        self.control.shutdown(wait=False, cancel_futures=True)
        await asyncio.gather(*tasks, return_exceptions=True)
