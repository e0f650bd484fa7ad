"""Value maps in a worker process, so a plot never takes the control loop's GIL (WEB-NOTES)."""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from server.catalog import learner_from_bytes


def greedy_grid(learner: str, saved: bytes, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """In the worker: the saved learner's greedy value, action and confidence at states."""
    value_function = learner_from_bytes(learner, saved)
    found = value_function.greedy_many(states)
    sources = value_function.predict(states, found.actions).source
    return found.values, found.actions[:, 0], sources == 0


PARENT_CHECK_SECONDS = 1.0  # how often the worker looks whether the server still lives


def exit_with_parent(parent: int) -> None:
    """In the worker, at start: leave as soon as the server process is gone. A server killed
    outright (SIGKILL, a crash) cannot shut its pool down, and a spawned worker would
    otherwise wait on its queue for ever."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_SECONDS)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


class PlotWorker:
    """One worker process (spawned: the server has threads, so no fork) for value maps. The
    learner goes over as its .npz bytes, the answer comes back as arrays."""

    def __init__(self) -> None:
        self.pool: ProcessPoolExecutor | None = None

    def start(self) -> None:
        context = multiprocessing.get_context("spawn")
        self.pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=context,
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        )
        self.pool.submit(int, 0).result()  # pay the start-up (imports) now, not on a request

    def grid(self, learner: str, saved: bytes, states: np.ndarray) -> tuple[np.ndarray, ...]:
        if self.pool is None:
            raise RuntimeError("the plot worker is not running")
        return self.pool.submit(greedy_grid, learner, saved, states).result()

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None
