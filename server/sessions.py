"""A teaching session: one world, one JAQL learner and its log (Smart 2002, chapter 5).

No FastAPI here. Every method that touches the world or the learner takes the session's lock,
so the real-time loop, a training job and REST calls can come from different threads. The
learner is a pure function of the log (replay() rebuilds it), which is what makes discarding
an episode, removing a mark, changing a learner setting and restoring after a crash exact.
"""

from __future__ import annotations

import json
import logging
import math
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learner.experiments.runner import evaluate_greedy
from learner.jaql import Actor, Experience, JaqlAgent, JaqlParams, ValueFunction
from learner.show_and_tell import mark_observations
from server.catalog import (
    WORLDS,
    WorldSpec,
    build_value_function,
    combination_problem,
    hedger_settings,
    learner_bytes,
    learner_from_bytes,
    saved_hedger_settings,
    saved_parameters,
    stick_action,
)
from server.drawing import place_of, scene_of, sight_of
from server.logs import SessionLog, atomic_write_bytes, read_log
from server.schemas import (
    Counters,
    Evaluation,
    Event,
    Job,
    Mark,
    Parameters,
    QCurve,
    Scene,
    SessionSummary,
    StateFrame,
    ValueGrid,
    WorldEdit,
)
from server.schemas import Session as SessionModel

LOG_NAME = "log.jsonl"
STATE_META = "learner.json"  # which saved learner file holds how many log lines
log = logging.getLogger("jaql.sessions")
Q_SAMPLES = 31  # actions sampled for the Q-curve plot
GRID_CHUNK = 16  # value-map states per greedy search under the lock (a few ms)
GRID_PAUSE = 0.001  # [s] between chunks: the plot yields to the control loop
ACTIONS_PER_MARK = 10  # random actions stored with each view of a show-and-tell mark (5.5.3)
MARK_VIEWS = 5  # laser scans of a marked robot pose, each with its own noise; a car state is
# exact, so one view of it is all there is
TAKEOVER_THRESHOLD = 0.05  # |stick| above this in phase two: the person takes over
LEARNER_SETTINGS = (
    "alpha",
    "gamma",
    "k",
    "bandwidth",
    "use_hull",
    "use_lwa",
    "smoothing",
    "auto_bandwidth",
    "prefer_confident",
    "lwa_ranks_unknown",
    "reverse_cache",
    "trace_decay",
    "corridor_length",
    "corridor_width",
    "n_obstacles",
)  # changing one of these rebuilds the learner from the log
HUMAN = "human"
IDLE = "idle"  # nobody acts: a robot whose deadman holds it still
SAFE = "safe"  # the learner overran the step: the supplied policy's action, or stop


def jaql_params(p: Parameters) -> JaqlParams:
    """The agent's settings among a session's parameters."""
    return JaqlParams(
        epsilon=p.epsilon,
        sigma=p.sigma,
        reverse_cache=p.reverse_cache,
        fallback=p.fallback,
        trace_decay=p.trace_decay,
        explore_hold=p.explore_hold,
    )


class SessionError(ValueError):
    """A request the session cannot carry out; the message says why and what to do."""


class NotFound(LookupError):
    """No such mark, episode or job in this session."""


class SessionBusy(SessionError):
    """The request must wait: a training job holds the session."""


def new_id() -> str:
    """128 random bits, URL-safe: unguessable session and job ids."""
    return secrets.token_urlsafe(16)


@dataclass
class Command:
    """The newest joystick command and when it arrived (time.monotonic)."""

    x: float = 0.0
    y: float = 0.0
    seq: int = -1
    received: float = -math.inf


@dataclass
class TrainJob:
    id: str
    runs: int
    done: int = 0
    state: str = "running"
    error: str | None = None
    cancel: threading.Event = field(default_factory=threading.Event)

    def model(self) -> Job:
        return Job(
            id=self.id,
            kind="train",
            runs=self.runs,
            done=self.done,
            state=self.state,
            error=self.error,
        )


@dataclass
class MarkRecord:
    id: int
    reward: float
    place: list[float]
    observation: list[float]  # the first view (logs before several views hold only this)
    actions: list[list[float]]  # the random actions, in equal blocks, one block per view
    observations: list[list[float]] = field(default_factory=list)  # every view of the place

    def __post_init__(self) -> None:
        if not self.observations:  # an older log: the one observation is the only view
            self.observations = [self.observation]

    def pairs(self) -> Iterable[tuple[list[float], list[float]]]:
        """(view, action) pairs: action j goes with view j * n_views // n_actions."""
        n_views, n_actions = len(self.observations), len(self.actions)
        for j, action in enumerate(self.actions):
            yield self.observations[j * n_views // n_actions], action

    def model(self) -> Mark:
        return Mark(id=self.id, reward=self.reward, observation=self.observation, place=self.place)


GridCompute = Callable[[str, bytes, np.ndarray], tuple[np.ndarray, ...]]  # learner, .npz, states


class Session:
    """One person's lesson: the world, the learner, who drives, and everything logged."""

    save_every = 60.0  # [s] the learner is saved at the first episode end after this long

    def __init__(self, directory: Path, header: dict[str, Any]) -> None:
        self.directory = directory
        self.id: str = header["id"]
        self.name: str = header["name"]
        self.world: str = header["world"]
        self.learner: str = header["learner"]
        self.created: float = header.get("created", time.time())
        self.spec: WorldSpec = WORLDS[self.world]
        self.parameters = saved_parameters(header["parameters"])
        self.hedger = saved_hedger_settings(self.world, header)  # HEDGER beyond parameters
        self.lock = threading.RLock()
        self.rng = np.random.default_rng(self.parameters.seed)
        self.command = Command()
        self.phase, self.driver = 1, HUMAN
        self.running, self.learning = False, True
        self.closed = False  # deleted or shut down: nothing more is written
        self.job: TrainJob | None = None  # the job running now
        self.last_job: TrainJob | None = None  # the newest job, running or ended
        self._reset_counters()
        self.env = self.spec.build(self.parameters)
        self.env.reset(seed=int(self.rng.integers(2**31)))
        self.layout: dict[str, Any] = {}  # obstacles: the goal and obstacles a person set
        self.log = SessionLog(directory / LOG_NAME)
        self._rebuild_learner()
        self._start_episode()

    def _reset_counters(self) -> None:
        self.episodes_done = self.total_steps = self.overruns = 0
        self.episode = self.step_in_episode = 0
        self.episode_return = 0.0
        self.marks: list[MarkRecord] = []
        self.next_mark = 1
        self.evaluations: list[dict[str, Any]] = []
        self.discarded: set[int] = set()
        self.episode_list: list[dict[str, Any]] = []  # one summary per finished episode
        self.pending_reward = 0.0
        self.pending_end = False
        self.taken_over = False
        self.step_times: deque[float] = deque(maxlen=60)
        self.last_actor = IDLE
        self.last_action: list[float] = [0.0]
        self.last_reward = 0.0
        self.records = 0  # lines in the log
        self.last_save = time.monotonic()
        self.save_due = False
        self.release_point: int | None = 0  # log lines whose learning is all done
        self.backups_since_event = 0
        self.grid_cache: tuple[tuple, ValueGrid] | None = None

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def create(
        cls, root: Path, world: str, learner: str, parameters: Parameters, name: str | None
    ) -> Session:
        session_id = new_id()
        directory = root / session_id
        directory.mkdir(parents=True)
        header = {
            "kind": "session",
            "id": session_id,
            "world": world,
            "learner": learner,
            "name": name or f"{world} with {learner}",
            "created": time.time(),
            "parameters": parameters.model_dump(),
            "hedger": hedger_settings(world),  # so a replay rebuilds the HEDGER it ran with
        }
        SessionLog(directory / LOG_NAME).append(header)
        return cls.restore(directory)

    @classmethod
    def restore(cls, directory: Path) -> Session:
        """A session from its directory: the header, then the whole log replayed."""
        records = read_log(directory / LOG_NAME).records
        if not records or records[0].get("kind") != "session":
            raise SessionError(f"{directory / LOG_NAME} does not start with a session header")
        session = cls.__new__(cls)
        header = records[0]
        session._init_from(directory, header, records)
        return session

    def _init_from(self, directory: Path, header: dict[str, Any], records: list[dict]) -> None:
        last = header
        for record in records:
            if record.get("kind") == "parameters":
                last = {**last, "parameters": record["parameters"]}
        Session.__init__(self, directory, {**header, "parameters": last["parameters"]})
        with self.lock:
            self._replay(records, use_saved=True)
            self._apply_layout()
            self._start_episode()

    # ---- the learner, rebuilt from the log -------------------------------------------------
    def _rebuild_learner(self) -> None:
        self.value_function: ValueFunction = build_value_function(
            self.world, self.learner, self.env, self.parameters, self.hedger
        )
        p = self.parameters
        fallback = self.spec.fallback
        supplied = self.spec.drivers[fallback](self.env, self.rng) if fallback else None
        self.agent = JaqlAgent(
            self.value_function,
            self.env.action_space.low,
            self.env.action_space.high,
            self.rng,
            jaql_params(p),
            supplied_policy=supplied,
        )
        self.demonstrator = None

    def _replay(self, records: Iterable[dict], use_saved: bool = False) -> None:
        """Put the learner and the counters where the log says they are: every line counts,
        but lines the saved learner already holds are not learned again."""
        records = list(records)
        removed = {r["id"] for r in records if r.get("kind") == "mark_removed"}
        discarded = {r["episode"] for r in records if r.get("kind") == "discard"}
        self._reset_counters()
        self._rebuild_learner()
        self.discarded = discarded
        known = self._load_state(records) if use_saved else 0
        for index, record in enumerate(records):
            self._replay_one(record, removed, learn=index >= known)
            self.records = index + 1
            self._note_release(mark=record.get("kind") == "mark")
        self.episode = self.episodes_done

    def _replay_one(self, record: dict, removed: set[int], learn: bool = True) -> None:
        kind = record.get("kind")
        if kind == "step":
            self.total_steps += 1
            if learn and record["learned"] and record["episode"] not in self.discarded:
                self.agent.observe(_experience(record))
        elif kind == "episode_end":
            self.episodes_done = record["episode"] + 1
            self.episode_list.append(_summary(record))
            if learn and record["episode"] not in self.discarded:
                self.agent.end_episode()
        elif kind == "mark" and record["id"] not in removed:
            mark = MarkRecord(
                record["id"],
                record["reward"],
                record["place"],
                record["observation"],
                record["actions"],
                record.get("observations", []),
            )
            self._apply_mark(mark, learn)
        elif kind == "world":
            self.layout = {k: v for k, v in record.items() if k != "kind"}
        elif kind == "mark":
            self.next_mark = max(self.next_mark, record["id"] + 1)
        elif kind == "evaluation":
            self.evaluations.append({k: v for k, v in record.items() if k != "kind"})
        elif kind == "phase":
            self.phase, self.driver = record["phase"], record["driver"]

    def _apply_mark(self, mark: MarkRecord, learn: bool = True) -> None:
        """Show-and-tell (5.5.3): every view of the place, paired with random actions, gets the
        reward as a terminal value; the reward also widens the learner's reward range."""
        if learn:
            self.value_function.observe_reward(mark.reward)
            for observation, action in mark.pairs():
                self.value_function.add_point(np.array(observation), np.array(action), mark.reward)
        self.marks.append(mark)
        self.next_mark = max(self.next_mark, mark.id + 1)

    def _note_release(self, mark: bool = False) -> None:
        """Track the last log line up to which everything is learned and nothing later is:
        a saved learner must be exactly the replay of a log prefix. A mark learned while
        steps wait on the stack breaks that until the stack is released again."""
        if not self.agent.cache:
            self.release_point = self.records
        elif mark:
            self.release_point = None

    def _record(self, record: dict[str, Any]) -> None:
        self.log.append(record)
        self.records += 1

    # ---- saved learner state (restores without replaying the whole log) -----------------
    def save_state(self) -> bool:
        """Save the learner atomically, when nothing is waiting in the reverse cache: the
        state is then exactly that of the log's first `records` lines. A new file, then the
        pointer to it, then the old file goes: a crash at any moment leaves a valid pair."""
        with self.lock:
            if self.closed:
                return False
            self.agent.work()
            count = self.records if not self.agent.cache else self.release_point
            if count is None:
                return False  # a mark came while steps were stacked: wait for a release
            self.log.sync()
            self.save_due = False
            name = f"learner-{count}.npz"
            atomic_write_bytes(self.directory / name, learner_bytes(self.value_function))
            meta = {
                "file": name,
                "records": count,
                "backups": self.agent.backups,
                "parameters": self.parameters.model_dump(),
            }
            atomic_write_bytes(self.directory / STATE_META, json.dumps(meta).encode())
            for old in self.directory.glob("learner-*.npz"):
                if old.name != name:
                    old.unlink(missing_ok=True)
            self.last_save = time.monotonic()
            return True

    def _load_state(self, records: list[dict]) -> int:
        """Put the saved learner in place if it fits this log; returns the number of log
        lines it already holds (0: replay everything)."""
        path = self.directory / STATE_META
        if not path.exists():
            return 0
        try:
            meta = json.loads(path.read_text())
            saved = saved_parameters(meta["parameters"])
            count = int(meta["records"])
            if not self._state_fits(saved, count, records):
                return 0
            saved_file = self.directory / Path(meta["file"]).name
            loaded = learner_from_bytes(self.learner, saved_file.read_bytes())
        except (OSError, ValueError, KeyError, TypeError) as error:
            log.warning(
                "session %s: saved learner not used (%s); replaying the log", self.id, error
            )
            return 0
        self.value_function = self.agent.value_function = loaded
        self.agent.backups = int(meta["backups"])
        return count

    def _state_fits(self, saved: Parameters, count: int, records: list[dict]) -> bool:
        if not 0 < count <= len(records):
            return False
        if any(getattr(saved, k) != getattr(self.parameters, k) for k in LEARNER_SETTINGS):
            return False
        rewrites = ("discard", "mark_removed")  # they change what earlier lines taught
        return not any(r.get("kind") in rewrites for r in records[count:])

    # ---- episodes ----------------------------------------------------------------------
    def _start_options(self, place: list[float] | None) -> dict[str, Any] | None:
        if place is not None:
            key = "pose" if self.spec.robot else "state"
            return {key: place, **self.layout}
        if self.world == "obstacles" and self.layout:
            return self._layout_start()
        if self.phase == 1:
            return self.spec.demonstration_start(self.env)
        return None

    def _layout_start(self) -> dict[str, Any]:
        """A random start around the goal a person set (the world draws them around 0, 0)."""
        base = self.env.unwrapped
        setup = base._random_setup()
        goal = np.array(self.layout.get("goal", [0.0, 0.0]))
        pose = [setup["pose"][0] + goal[0], setup["pose"][1] + goal[1], setup["pose"][2]]
        obstacles = self.layout.get("obstacles", (np.array(setup["obstacles"]) + goal).tolist())
        return {"pose": pose, "goal": goal.tolist(), "obstacles": obstacles}

    def _start_episode(self, place: list[float] | None = None) -> None:
        self.observation, _ = self.env.reset(options=self._start_options(place))
        self.step_in_episode = 0
        self.episode_return = 0.0
        self.taken_over = False
        self.demonstrator = self._make_demonstrator()
        begin = getattr(self.agent.supplied_policy, "begin_episode", None)
        if callable(begin):
            begin()

    def _make_demonstrator(self):
        if self.phase != 1 or self.driver == HUMAN:
            return None
        policy = self.spec.drivers[self.driver](self.env, self.rng)
        begin = getattr(policy, "begin_episode", None)
        if callable(begin):
            begin()
        return policy

    def _end_episode(self, success: bool, reason: str) -> Event:
        self.agent.queue_episode_end()  # as the replay does: the stack holds learned steps only
        record = {
            "kind": "episode_end",
            "episode": self.episode,
            "phase": self.phase,
            "steps": self.step_in_episode,
            "return": self.episode_return,
            "success": success,
            "reason": reason,
        }
        self._record(record)
        self.episode_list.append(_summary(record))
        self.log.sync()
        self._note_release()
        event = Event(
            type="event",
            kind="episode",
            data={
                "episode": self.episode,
                "steps": self.step_in_episode,
                "return": round(self.episode_return, 6),
                "success": success,
                "reason": reason,
                "phase": self.phase,
            },
        )
        self.episodes_done += 1
        self.episode += 1
        return event

    # ---- one control step --------------------------------------------------------------
    def choose(self, now: float) -> tuple[np.ndarray | None, str]:
        """Who acts now and with what: None means nobody (the robot stands still)."""
        fresh = now - self.command.received <= self.parameters.deadman
        stick = stick_action(self.world, self.command.x, self.command.y, self.env)
        if self.phase == 1 and self.driver == HUMAN:
            if fresh:
                return stick, HUMAN
            # Nobody drives: the robot stands still; the car coasts under the zero action,
            # and (see advance) nothing is learned from the idle time.
            return (None, IDLE) if self.spec.robot else (np.zeros_like(stick), IDLE)
        if self.phase == 2 and fresh and abs(self.command.x) > TAKEOVER_THRESHOLD:
            return stick, HUMAN  # the person took the stick back (logged as a takeover)
        if self.phase == 1:
            return np.asarray(self.demonstrator(self.observation), dtype=float), Actor.SUPPLIED
        decision = self.agent.decide(self.observation)
        return decision.action, decision.actor.value

    def advance(self, action: np.ndarray, actor: str, synchronous: bool) -> list[Any]:
        """Apply one action: world step, learning, log line, episode end. Returns the
        messages it produced (events first); the caller builds the state frame."""
        messages: list[Any] = []
        if actor == HUMAN and self.phase == 2 and not self.taken_over:
            self.taken_over = True
            self._record({"kind": "takeover", "episode": self.episode, "t": self.step_in_episode})
            messages.append(Event(type="event", kind="takeover", data={"episode": self.episode}))
        action = _safe_action(action, self.env)
        place = place_of(self.env)
        q, confident = self._q_of(self.observation, action)
        next_observation, world_reward, terminated, truncated, info = self.env.step(action)
        reward = self._reward(float(world_reward))
        # Idle steps (no one at the stick) are not a demonstration: learning from them would
        # pile up copies of one resting state, teaching little and slowing every search.
        learned = self.learning and actor != IDLE
        if self.pending_end:
            terminated, self.pending_end = True, False
        experience = Experience(self.observation, action, reward, next_observation, terminated)
        self._record(
            {
                "kind": "step",
                "episode": self.episode,
                "t": self.step_in_episode,
                "phase": self.phase,
                "actor": actor,
                "place": place,
                "observation": _floats(self.observation),
                "action": _floats(action),
                "reward": reward,
                "world_reward": float(world_reward),
                "next_observation": _floats(next_observation),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
                "q": q,
                "confident": confident,
                "learned": learned,
            }
        )
        if learned:
            (self.agent.observe if synchronous else self.agent.queue)(experience)
            self._note_release()
        self.total_steps += 1
        self.step_in_episode += 1
        self.episode_return += reward
        self.last_actor, self.last_action, self.last_reward = actor, _floats(action), reward
        self.observation = next_observation
        if terminated or truncated:
            success = bool(terminated and info.get("reached_goal", True))
            messages.append(
                self._end_episode(success, "goal" if success else "ended" if terminated else "time")
            )
            if synchronous and self.learning:
                self.agent.work()
            if time.monotonic() - self.last_save >= self.save_every:
                if synchronous:
                    self.save_state()
                else:
                    self.save_due = True  # the learning lane saves once the backlog is done
            self._start_episode()
        return messages

    def _reward(self, world_reward: float) -> float:
        reward = 0.0 if self.parameters.human_rewards_only else world_reward
        reward += self.pending_reward
        self.pending_reward = 0.0
        return reward

    def _q_of(self, observation: np.ndarray, action: np.ndarray) -> tuple[float, bool]:
        found = self.value_function.predict(observation[None, :], action[None, :])
        return float(found.values[0]), bool(found.source[0] == 0)

    def tick(self, now: float, deadline: float, with_q: bool = True) -> list[Any]:
        """One real-time step (called by the control loop): act and step; the learning
        lane does the backups afterwards. A decision that overruns the step's deadline is
        replaced by the safe action (the supplied policy's, or stop). Returns the messages."""
        with self.lock:
            if not self.running or self.job is not None or self.closed:
                return []
            started = time.monotonic()
            action, actor = self.choose(now)
            if action is not None and actor != HUMAN and time.monotonic() > deadline:
                action, actor = self.safe_action(), SAFE
                self.overruns += 1
            messages = [] if action is None else self.advance(action, actor, synchronous=False)
            if action is None:
                self.last_actor, self.last_action = IDLE, [0.0]
            self.step_times.append(now)
            deadman = action is None or not self._fresh(now)
            ended = any(isinstance(m, Event) and m.kind == "episode" for m in messages)
            frame = self.frame(deadman=deadman, done=ended, with_q=with_q)
            # latency: from reading the command at the step's start to the frame being ready
            frame.latency = round(1000 * (time.monotonic() - started), 3)
            age = started - self.command.received if self.command.seq >= 0 else 0.0
            frame.command_age = round(1000 * max(0.0, age), 3)
            return [*messages, frame]

    def safe_action(self) -> np.ndarray:
        """What the world gets when the learner is too slow: the supplied policy's action
        where there is one, else the zero (stop turning, no force) action."""
        policy = self.agent.supplied_policy
        if policy is not None:
            return _safe_action(policy(self.observation), self.env)
        return np.zeros(self.env.action_space.shape)

    def learn_slice(self, seconds: float) -> list[Any]:
        """Backups for up to `seconds` (the learning lane's turn); a due save once the
        backlog is empty. Returns an event when the backlog has just been worked off."""
        with self.lock:
            if self.closed:
                return []
            if not self.agent.backlog:
                if self.save_due:
                    self.save_state()
                return []
            done = self.agent.work(deadline=time.monotonic() + seconds)
            self.backups_since_event += done
            if self.agent.backlog:
                return []
            count, self.backups_since_event = self.backups_since_event, 0
            return [Event(type="event", kind="backup", data={"count": count})]

    @property
    def wants_learning(self) -> bool:
        return not self.closed and (bool(self.agent.backlog) or self.save_due)

    def _fresh(self, now: float) -> bool:
        return now - self.command.received <= self.parameters.deadman

    # ---- frames ------------------------------------------------------------------------
    def counters(self) -> Counters:
        return Counters(
            episodes=self.episodes_done,
            steps=self.total_steps,
            points=len(self.value_function),
            backups=self.agent.backups,
            pending=self.agent.pending,
            overruns=self.overruns,
        )

    def rate(self) -> float:
        times = self.step_times
        if len(times) < 2 or times[-1] == times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def q_curve(self) -> QCurve:
        low, high = self.env.action_space.low, self.env.action_space.high
        actions = np.linspace(low, high, Q_SAMPLES)  # (Q_SAMPLES, action dims)
        states = np.repeat(self.observation[None, :], Q_SAMPLES, axis=0)
        found = self.value_function.predict(states, actions)
        greedy, value = self._greedy_for_plot(actions[:, 0], found.values)
        return QCurve(
            actions=_floats(actions[:, 0]),
            values=_floats(found.values),
            confident=[bool(s == 0) for s in found.source],
            greedy=greedy,
            greedy_value=value,
        )

    def _greedy_for_plot(self, actions: np.ndarray, values: np.ndarray) -> tuple[float, float]:
        """The greedy action the learner last chose here (phase two decides with it), else
        the best of the sampled actions: a full greedy search per frame would cost the
        control loop more than the plot is worth."""
        last = self.agent.last_greedy
        if last is not None and np.array_equal(last[0], self.observation):
            return float(last[1][0]), float(last[2])
        best = int(np.argmax(values))
        return float(actions[best]), float(values[best])

    def frame(
        self, deadman: bool | None = None, done: bool = False, with_q: bool = True
    ) -> StateFrame:
        with self.lock:  # the learner and the world are not thread-safe
            return self._frame(deadman, done, with_q)

    def _frame(self, deadman: bool | None, done: bool, with_q: bool) -> StateFrame:
        period = self.spec.info.period
        return StateFrame(
            type="state",
            session=self.id,
            episode=self.episode,
            step=self.step_in_episode,
            time=round(self.step_in_episode * period, 4),
            phase=self.phase,
            actor=self.last_actor,
            running=self.running,
            place=place_of(self.env),
            observation=_floats(self.observation),
            action=self.last_action,
            reward=self.last_reward,
            episode_return=self.episode_return,
            done=done,
            q=self.q_curve() if with_q else None,
            sight=sight_of(self.env),
            counters=self.counters(),
            rate=round(self.rate(), 3),
            latency=0.0,
            command_age=0.0,
            command_seq=self.command.seq,
            deadman=(not self.running or not self._fresh(time.monotonic()))
            if deadman is None
            else deadman,
        )

    def scene(self) -> Scene:
        with self.lock:
            return scene_of(self.world, self.env)

    # ---- commands and controls ----------------------------------------------------------
    # The websocket calls these on the event loop: no lock (a tick may hold it for a while);
    # replacing the Command object is atomic and the step reads it once.
    def receive_command(self, x: float, y: float, seq: int) -> None:
        """The newest stick position wins; older ones are dropped (teleop convention)."""
        if seq < self.command.seq and seq != 0:
            return
        self.command = Command(x, y, seq, time.monotonic())

    def release_stick(self) -> None:
        """The socket closed: the deadman acts at once."""
        self.command = Command(0.0, 0.0, self.command.seq, -math.inf)

    def start(self, learning: bool) -> None:
        with self.lock:
            self._no_job("start the real-time loop")
            self.running, self.learning = True, learning
            self._record({"kind": "start", "learning": learning})

    def stop(self) -> None:
        with self.lock:
            self.running = False
            self._record({"kind": "stop"})
            self.save_state()

    def set_phase(self, phase: int, driver: str) -> Event:
        with self.lock:
            if phase == 1 and driver != HUMAN and driver not in self.spec.drivers:
                raise SessionError(
                    f"unknown driver {driver!r} for {self.world}; choose 'human' or one of "
                    f"{sorted(self.spec.drivers)}"
                )
            self.phase, self.driver = phase, driver if phase == 1 else "learner"
            self.demonstrator = self._make_demonstrator() if phase == 1 else None
            self._record({"kind": "phase", "phase": phase, "driver": self.driver})
            return Event(type="event", kind="phase", data={"phase": phase, "driver": self.driver})

    def reset(self, place: list[float] | None, end_episode: bool) -> list[Any]:
        """End the current episode here (truncated) and start a new one, optionally at a
        chosen place."""
        with self.lock:
            self._no_job("reset")
            messages: list[Any] = []
            if self.step_in_episode > 0 and end_episode:
                messages.append(self._end_episode(False, "reset"))
            self._check_place(place)
            self._start_episode(place)
            return messages

    def _check_place(self, place: list[float] | None) -> None:
        if place is None:
            return
        size = 3 if self.spec.robot else 2
        if len(place) != size:
            raise SessionError(f"place must have {size} numbers for {self.world}, got {place}")

    def human_reward(self, reward: float, end_episode: bool) -> None:
        """The person acts as the reward function: added to the next step's reward."""
        with self.lock:
            self.pending_reward += reward
            self.pending_end = self.pending_end or end_episode
            self._record({"kind": "human_reward", "reward": reward, "end_episode": end_episode})

    def set_parameters(self, given: Parameters) -> list[Any]:
        with self.lock:
            self._no_job("change parameters")
            changes = given.model_dump(exclude_none=True)
            if "seed" in changes:
                raise SessionError("the seed is fixed when a session is created")
            updated = self.parameters.model_copy(update=changes)
            Parameters.model_validate(updated.model_dump())
            if problem := combination_problem(updated):
                raise SessionError(problem)
            rebuild = any(
                getattr(updated, k) != getattr(self.parameters, k) for k in LEARNER_SETTINGS
            )
            self.parameters = updated
            self._record({"kind": "parameters", "parameters": updated.model_dump()})
            self.agent.params = jaql_params(updated)
            messages: list[Any] = [Event(type="event", kind="parameters", data={})]
            if rebuild:
                messages += self.rebuild(world_changed=True)
            return messages

    def rebuild(self, world_changed: bool = False) -> list[Any]:
        """Replay the whole log into a fresh learner (after a discard, a removed mark or a
        learner setting changed)."""
        with self.lock:
            self.log.sync()
            if world_changed:
                self.env = self.spec.build(self.parameters)
                self.env.reset(seed=int(self.rng.integers(2**31)))
            phase, driver, running, learning = self.phase, self.driver, self.running, self.learning
            records = read_log(self.directory / LOG_NAME).records
            self._replay(records)
            self.phase, self.driver, self.running, self.learning = phase, driver, running, learning
            self._apply_layout()
            self._start_episode()
            self.save_state()  # the old saved state no longer matches the log
            return [
                Event(type="event", kind="rebuilt", data={"points": len(self.value_function)}),
                self.scene(),
            ]

    def edit_world(self, edit: WorldEdit) -> list[Any]:
        with self.lock:
            self._no_job("edit the world")
            if edit.corridor_length is not None or edit.corridor_width is not None:
                if self.world != "corridor":
                    raise SessionError("corridor_length and corridor_width are corridor settings")
                sizes = {
                    "corridor_length": edit.corridor_length,
                    "corridor_width": edit.corridor_width,
                }
                return self.set_parameters(Parameters(**sizes))
            if self.world != "obstacles":
                raise SessionError(f"{self.world} has no goal or obstacles to edit")
            self._edit_layout(edit)
            self._record({"kind": "world", **self.layout})
            if self.step_in_episode == 0:
                self._start_episode(place_of(self.env))
            return [self.scene()]

    def _edit_layout(self, edit: WorldEdit) -> None:
        base = self.env.unwrapped
        if edit.goal_here:
            self.layout["goal"] = [float(v) for v in base.pose[:2]]
        elif edit.goal is not None:
            if len(edit.goal) != 2:
                raise SessionError(f"goal must be [x, y], got {edit.goal}")
            self.layout["goal"] = list(edit.goal)
        if edit.obstacles is not None:
            n = base.params.n_obstacles
            if len(edit.obstacles) != n or any(len(c) != 2 for c in edit.obstacles):
                raise SessionError(f"obstacles must be {n} [x, y] pairs, got {edit.obstacles}")
            self.layout["obstacles"] = [list(c) for c in edit.obstacles]
        self.layout = {
            "goal": base.goal.tolist(),
            "obstacles": base.geometry.circles[:, :2].tolist(),
            **self.layout,
        }
        self._apply_layout()

    def _apply_layout(self) -> None:
        """Put the goal and obstacles a person set into the obstacle world."""
        if self.world != "obstacles" or not self.layout:
            return
        base = self.env.unwrapped
        base.goal = np.array(self.layout["goal"], dtype=float)
        base.odometry_goal = base.goal.copy()
        base._set_obstacles(self.layout["obstacles"])

    def _no_job(self, what: str) -> None:
        if self.job is not None:
            raise SessionBusy(
                f"cannot {what} while training job {self.job.id} runs; cancel it first"
            )

    # ---- show-and-tell ------------------------------------------------------------------
    def add_mark(self, reward: float, place: list[float] | None) -> Mark:
        with self.lock:
            self._no_job("mark a place")
            self.agent.work()  # the replay applies marks after every earlier backup
            self._check_place(place)
            place = place if place is not None else place_of(self.env)
            views = [_floats(view) for view in self._views_at(place)]
            low, high = self.env.action_space.low, self.env.action_space.high
            count = ACTIONS_PER_MARK * len(views)
            actions = [self.rng.uniform(low, high).tolist() for _ in range(count)]
            place = [float(v) for v in place]
            mark = MarkRecord(self.next_mark, reward, place, views[0], actions, views)
            self._record({"kind": "mark", **mark.__dict__})
            self._apply_mark(mark)
            self._note_release(mark=True)
            return mark.model()

    def _views_at(self, place: list[float]) -> list[np.ndarray]:
        """What the learner would observe there: the state itself in the car worlds; in the
        robot worlds MARK_VIEWS scans from that pose through the feature pipeline, each in a
        fresh copy of the world with this session's layout (the robot stays put)."""
        if not self.spec.robot:
            box = self.env.observation_space
            return [np.clip(np.asarray(place, dtype=float), box.low, box.high)]
        base = self.env.unwrapped
        layout = {}
        if self.world == "obstacles":
            layout = {
                "goal": base.goal.tolist(),
                "obstacles": base.geometry.circles[:, :2].tolist(),
            }
        try:
            views = mark_observations(
                lambda: self.spec.build(self.parameters),
                place,
                n_views=MARK_VIEWS,
                rng=self.rng,
                options=layout,
            )
        except ValueError as error:  # in a wall, outside the world, no features found
            raise SessionError(str(error)) from error
        return list(views)

    def remove_mark(self, mark_id: int) -> list[Any]:
        with self.lock:
            self._no_job("remove a mark")
            if all(m.id != mark_id for m in self.marks):
                raise NotFound(f"no mark {mark_id} in this session")
            self._record({"kind": "mark_removed", "id": mark_id})
            return self.rebuild()

    # ---- episodes on record --------------------------------------------------------------
    def discard(self, episode: int) -> list[Any]:
        with self.lock:
            self._no_job("discard an episode")
            if not 0 <= episode < self.episodes_done:
                raise NotFound(f"no finished episode {episode} (0 to {self.episodes_done - 1})")
            if episode in self.discarded:
                raise SessionError(f"episode {episode} is already discarded")
            self._record({"kind": "discard", "episode": episode})
            return self.rebuild()

    def episodes(self) -> list[dict[str, Any]]:
        with self.lock:
            return [{**e, "discarded": e["episode"] in self.discarded} for e in self.episode_list]

    def episode_trace(self, episode: int) -> dict[str, Any]:
        with self.lock:
            self.log.sync()
            records = read_log(self.directory / LOG_NAME).records
        steps = [r for r in records if r.get("kind") == "step" and r["episode"] == episode]
        if not steps:
            raise NotFound(f"no steps of episode {episode} on record")
        return {
            "episode": episode,
            "phase": steps[0]["phase"],
            "places": [s["place"] for s in steps],
            "actions": [s["action"] for s in steps],
            "actors": [s["actor"] for s in steps],
            "rewards": [s["reward"] for s in steps],
            "discarded": episode in self.discarded,
        }

    # ---- training, evaluation, plots -----------------------------------------------------
    def begin_job(self, runs: int) -> TrainJob:
        with self.lock:
            self._no_job("start another training job")
            self.job = self.last_job = TrainJob(new_id(), runs)
            self.running = False
            self._record({"kind": "train", "job": self.job.id, "runs": runs})
            return self.job

    def train(self, job: TrainJob, publish: Callable[[list[Any]], None]) -> None:
        """Phase-two runs as fast as the machine goes, learning at every step (no deadline,
        so the result never depends on the machine's speed)."""
        try:
            with self.lock:
                self.agent.work()
                if self.step_in_episode > 0:
                    publish([self._end_episode(False, "reset")])
                self.phase, self.driver = 2, "learner"
                self._record({"kind": "phase", "phase": 2, "driver": "learner"})
                self.learning = True
                self._start_episode()
            while job.done < job.runs and not job.cancel.is_set():
                self._train_episode(job, publish)
            job.state = "cancelled" if job.cancel.is_set() else "finished"
        except Exception as error:  # reported on the job, the session stays usable
            job.state, job.error = "failed", f"{type(error).__name__}: {error}"
        finally:
            with self.lock:
                self.job = None
                if not self.closed:  # close() cancelled the job and closed the log itself
                    self.log.sync()
            publish([Event(type="event", kind="job", data=job.model().model_dump())])

    def _train_episode(self, job: TrainJob, publish: Callable[[list[Any]], None]) -> None:
        last_frame = time.monotonic()
        episode = self.episode
        while self.episode == episode and not job.cancel.is_set():
            with self.lock:
                if self.closed:  # closed between the check above and taking the lock
                    break
                action, actor = self.choose(-math.inf)
                messages = self.advance(action, actor, synchronous=True)
                if time.monotonic() - last_frame > 0.1 or messages:
                    messages.append(self.frame(with_q=False))
                    last_frame = time.monotonic()
            publish(messages)
        if self.episode != episode:
            job.done += 1
            publish([Event(type="event", kind="job", data=job.model().model_dump())])

    def evaluate(self) -> Evaluation:
        """Greedy runs from the dissertation's fixed starts (6.1.1, 7.3, 7.4)."""
        with self.lock:
            self._no_job("evaluate")
            self.agent.work()
            seeds = np.random.default_rng(self.parameters.seed + 7919 * len(self.evaluations))

            def make_env():
                env = self.spec.build(self.parameters)
                env.reset(seed=int(seeds.integers(2**31)))
                return env

            starts = self.spec.evaluation(self.env)
            max_steps = _max_steps(self.env)
            found = evaluate_greedy(make_env, self.value_function, starts, max_steps)
            result = found.result
            good = result.steps[result.success]
            evaluation = Evaluation(
                episode=self.episodes_done,
                steps=self.total_steps,
                success=100.0 * float(result.success.mean()),
                mean_steps=float(good.mean()) if len(good) else None,
                mean_reward=float(result.total_reward.mean()),
                non_default=100.0 * found.non_default_share,
                starts=len(starts),
            )
            self.evaluations.append(evaluation.model_dump())
            self._record({"kind": "evaluation", **evaluation.model_dump()})
            return evaluation

    def value_grid(
        self, dims: tuple[int, int], resolution: int, compute: GridCompute | None = None
    ) -> ValueGrid:
        """max_a Q over two observation dimensions, the others held at the current state.
        With `compute` (the server's plot worker) the learner is copied out under the lock
        and searched in another process; without, here, in chunks under the lock."""
        with self.lock:
            box = self.env.observation_space
            n = box.shape[0]
            if dims[0] == dims[1] or not all(0 <= d < n for d in dims):
                raise SessionError(f"dims must be two different indices in 0..{n - 1}, got {dims}")
            held = self.observation.copy()
            others = [i for i in range(n) if i not in dims]
            # the map changes only when the learner does (or a held dimension moves)
            key = (
                dims,
                resolution,
                self.agent.backups,
                len(self.value_function),
                tuple(np.round(held[others], 3)),
            )
            if self.grid_cache is not None and self.grid_cache[0] == key:
                return self.grid_cache[1].model_copy(update={"state": _floats(held)})
            saved = learner_bytes(self.value_function) if compute is not None else b""
        xs = np.linspace(box.low[dims[0]], box.high[dims[0]], resolution)
        ys = np.linspace(box.low[dims[1]], box.high[dims[1]], resolution)
        gx, gy = np.meshgrid(xs, ys)  # (resolution, resolution): rows follow y
        states = np.repeat(held[None, :], gx.size, axis=0)
        states[:, dims[0]], states[:, dims[1]] = gx.ravel(), gy.ravel()
        if compute is not None:
            values, actions, known = compute(self.learner, saved, states)
        else:
            values, actions, known = self._greedy_in_chunks(states)
        shape = (resolution, resolution)
        names = self.spec.info.observation
        grid = ValueGrid(
            dims=list(dims),
            names=[names[dims[0]], names[dims[1]]],
            x=_floats(xs),
            y=_floats(ys),
            value=np.round(values.reshape(shape), 5).tolist(),
            greedy=np.round(actions.reshape(shape), 4).tolist(),
            known=known.reshape(shape).tolist(),
            state=_floats(held),
        )
        self.grid_cache = (key, grid)
        return grid

    def _greedy_in_chunks(self, states: np.ndarray) -> tuple[np.ndarray, ...]:
        values, actions, known = [], [], []
        for start in range(0, len(states), GRID_CHUNK):
            chunk = states[start : start + GRID_CHUNK]
            with self.lock:
                found = self.value_function.greedy_many(chunk)
                sources = self.value_function.predict(chunk, found.actions).source
            values.append(found.values)
            actions.append(found.actions[:, 0])
            known.append(sources == 0)
            time.sleep(GRID_PAUSE)  # a waiting control step takes the lock and the GIL
        return np.concatenate(values), np.concatenate(actions), np.concatenate(known)

    # ---- views -------------------------------------------------------------------------
    def model(self) -> SessionModel:
        with self.lock:
            return SessionModel(
                id=self.id,
                name=self.name,
                world=self.world,
                learner=self.learner,
                parameters=self.parameters,
                phase=self.phase,
                driver=self.driver,
                running=self.running,
                learning=self.learning,
                episode=self.episode,
                step=self.step_in_episode,
                counters=self.counters(),
                marks=[m.model() for m in self.marks],
                evaluations=[Evaluation(**e) for e in self.evaluations],
                discarded=sorted(self.discarded),
                job=self.job.model() if self.job else None,
            )

    def summary(self) -> SessionSummary:
        return SessionSummary(
            id=self.id,
            name=self.name,
            world=self.world,
            learner=self.learner,
            phase=self.phase,
            episodes=self.episodes_done,
            steps=self.total_steps,
            running=self.running,
        )

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.running = False
            if self.job is not None:
                self.job.cancel.set()
            else:
                self.save_state()
            self.closed = True
            self.log.close()


def _summary(record: dict) -> dict[str, Any]:
    keys = ("episode", "phase", "steps", "return", "success", "reason")
    return {key: record.get(key) for key in keys}


def _experience(record: dict) -> Experience:
    return Experience(
        np.array(record["observation"]),
        np.array(record["action"]),
        float(record["reward"]),
        np.array(record["next_observation"]),
        bool(record["terminated"]),
    )


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).ravel()]


def _safe_action(action: Any, env) -> np.ndarray:
    """Whatever was computed, the world gets a finite action inside its bounds (NaN -> 0)."""
    action = np.asarray(action, dtype=float).reshape(env.action_space.shape)
    action = np.where(np.isfinite(action), action, 0.0)
    return np.clip(action, env.action_space.low, env.action_space.high)


def _max_steps(env) -> int:
    base = env.unwrapped
    params = getattr(base, "params", None)
    steps = getattr(params, "max_steps", None) or getattr(base, "max_steps", None)
    return int(steps)
