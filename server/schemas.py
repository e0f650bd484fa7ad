"""The studio's wire format: REST models and the versioned websocket message union."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter

PROTOCOL_VERSION = 1  # bump on any change to the websocket messages; web/js/protocol.js mirrors it

WorldId = Literal["mountain-car", "line-car", "corridor", "obstacles"]
LearnerId = Literal["hedger", "lwa", "cmac", "tabular"]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Unit = Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]


class Strict(BaseModel):
    """Unknown fields are refused: a typo must not be silently ignored."""

    model_config = ConfigDict(extra="forbid")


# ---- catalogue ---------------------------------------------------------------------------
class ParameterInfo(Strict):
    name: str
    kind: Literal["float", "int", "bool"]
    default: float | int | bool
    minimum: float | None = None
    maximum: float | None = None
    description: str


class WorldInfo(Strict):
    id: WorldId
    title: str
    period: float  # [s] one control step of simulated time
    observation: list[str]  # names of the observation's components
    action: str  # what the action means
    stick: str  # what the joystick does in this world
    drivers: list[str]  # supplied policies that can drive phase one
    parameters: list[ParameterInfo]  # world options (n_obstacles, corridor size)
    value_dims: Annotated[list[int], Field(min_length=2, max_length=2)]  # value-map default


class LearnerInfo(Strict):
    id: LearnerId
    title: str
    parameters: list[ParameterInfo]


# ---- sessions ----------------------------------------------------------------------------
class Parameters(Strict):
    """Everything a person can set; None means the world's and learner's default."""

    alpha: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] | None = None
    gamma: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] | None = None
    epsilon: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    sigma: Annotated[float, Field(ge=0, le=10, allow_inf_nan=False)] | None = None
    explore_hold: Annotated[int, Field(ge=1, le=100)] | None = None
    k: Annotated[int, Field(ge=2, le=200)] | None = None
    bandwidth: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] | None = None
    use_hull: bool | None = None
    use_lwa: bool | None = None
    smoothing: bool | None = None
    auto_bandwidth: bool | None = None
    prefer_confident: bool | None = None
    lwa_ranks_unknown: bool | None = None
    reverse_cache: bool | None = None
    trace_decay: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    fallback: bool | None = None
    n_obstacles: Annotated[int, Field(ge=0, le=2)] | None = None
    corridor_length: Annotated[float, Field(ge=3, le=20, allow_inf_nan=False)] | None = None
    corridor_width: Annotated[float, Field(ge=1, le=10, allow_inf_nan=False)] | None = None
    speed: Annotated[float, Field(gt=0, le=16, allow_inf_nan=False)] | None = None
    deadman: Annotated[float, Field(ge=0.05, le=10, allow_inf_nan=False)] | None = None
    human_rewards_only: bool | None = None
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] | None = None


class SessionCreate(Strict):
    world: WorldId
    learner: LearnerId = "hedger"
    parameters: Parameters | None = None
    name: Annotated[str, Field(max_length=80)] | None = None


class Counters(Strict):
    episodes: int  # episodes finished
    steps: int  # steps taken, all episodes
    points: int  # points the value function stores
    backups: int  # experiences learned from
    pending: int  # experiences waiting in the reverse cache
    overruns: int  # real-time steps whose computation overran the period


class Evaluation(Strict):
    episode: int  # episodes finished when the evaluation ran
    steps: int  # total steps when it ran
    success: float  # [%] of the evaluation starts that reached the goal
    mean_steps: float | None  # of the successful runs
    mean_reward: float
    non_default: float  # [%] greedy actions with a confident value
    starts: int


class Mark(Strict):
    id: int
    reward: float
    observation: list[float]
    place: list[float]  # the state (mountain-car, line-car) or pose (robot) marked


class Session(Strict):
    id: str
    name: str
    world: WorldId
    learner: LearnerId
    parameters: Parameters  # resolved: every field set
    phase: Literal[1, 2]
    driver: str  # phase one: "human" or a supplied policy's name; phase two: "learner"
    running: bool
    learning: bool
    episode: int  # the current episode's number
    step: int  # step within the current episode
    counters: Counters
    marks: list[Mark]
    evaluations: list[Evaluation]
    discarded: list[int]  # episodes whose experience was removed from the learner
    job: Job | None  # the training job now running, if any


class SessionSummary(Strict):
    id: str
    name: str
    world: WorldId
    learner: LearnerId
    phase: Literal[1, 2]
    episodes: int
    steps: int
    running: bool


class StartRequest(Strict):
    learning: bool = True  # False: the world runs, nothing is learned


class PhaseRequest(Strict):
    phase: Literal[1, 2]
    driver: Annotated[str, Field(max_length=40)] = "human"


class ParametersUpdate(Strict):
    parameters: Parameters


class ResetRequest(Strict):
    place: list[Finite] | None = None  # start here: state (mountain-car, line-car) or pose
    end_episode: bool = True  # learn from the episode so far first


class TrainRequest(Strict):
    runs: Annotated[int, Field(ge=1, le=1000)]


class Job(Strict):
    id: str
    kind: Literal["train"]
    runs: int
    done: int  # runs finished
    state: Literal["running", "finished", "cancelled", "failed"]
    error: str | None = None


class MarkRequest(Strict):
    reward: Annotated[float, Field(ge=-1000, le=1000, allow_inf_nan=False)]
    place: list[Finite] | None = None  # None: the robot's current state or pose


class RewardRequest(Strict):
    reward: Annotated[float, Field(ge=-1000, le=1000, allow_inf_nan=False)]
    end_episode: bool = False


class WorldEdit(Strict):
    """Change the world between episodes (7.4 sets the goal by driving there)."""

    goal: list[Finite] | None = None  # obstacles: [x, y]; None keeps it
    goal_here: bool = False  # obstacles: the goal becomes the robot's current position
    obstacles: list[list[Finite]] | None = None  # obstacles: n [x, y] centres
    corridor_length: Annotated[float, Field(ge=3, le=20, allow_inf_nan=False)] | None = None
    corridor_width: Annotated[float, Field(ge=1, le=10, allow_inf_nan=False)] | None = None


class ValueGrid(Strict):
    dims: Annotated[list[int], Field(min_length=2, max_length=2)]
    names: Annotated[list[str], Field(min_length=2, max_length=2)]
    x: list[float]  # grid values along dims[0]
    y: list[float]  # along dims[1]
    value: list[list[float]]  # [len(y)][len(x)] max_a Q
    greedy: list[list[float]]  # the greedy action (first action component)
    known: list[list[bool]]  # whether that value was a confident prediction
    state: list[float]  # the current observation (the other dimensions are held at it)


class EpisodeSummary(Strict):
    episode: int
    phase: int | None  # None for logs written before the field existed
    steps: int
    # "return" is a Python keyword: the field is episode_return, sent as "return"
    episode_return: float = Field(alias="return")
    success: bool
    reason: str
    discarded: bool


class EpisodeTrace(Strict):
    episode: int
    phase: int
    places: list[list[float]]  # the state or pose at every step, the start first
    actions: list[list[float]]
    actors: list[str]
    rewards: list[float]
    discarded: bool


class ErrorBody(Strict):
    detail: str


# ---- websocket messages ------------------------------------------------------------------
class CommandMessage(Strict):
    """Client -> server, sent at a fixed rate (20 Hz) while a stick is held, and one zero on
    release. x: left (-1) to right (+1); y: back (-1) to forward (+1)."""

    type: Literal["command"]
    v: Literal[1] = PROTOCOL_VERSION
    seq: Annotated[int, Field(ge=0)]
    x: Unit
    y: Unit = 0.0


class PingMessage(Strict):
    type: Literal["ping"]
    v: Literal[1] = PROTOCOL_VERSION
    seq: Annotated[int, Field(ge=0)] = 0


ClientMessage = Annotated[CommandMessage | PingMessage, Field(discriminator="type")]
CLIENT_MESSAGE = TypeAdapter(ClientMessage)


class QCurve(Strict):
    actions: list[float]  # sampled over the action range (first action component)
    values: list[float]
    confident: list[bool]
    greedy: float  # the greedy action
    greedy_value: float


class Sight(Strict):
    """What the robot sees: the learner gets features, not the pose (appendix C)."""

    points: list[list[float]]  # laser hits in world coordinates [m]
    walls: list[list[list[float]]]  # fitted wall segments, world coordinates
    centre: list[list[float]] | None  # fitted centre line segment
    obstacles: list[list[float]]  # detected obstacle centres, world coordinates
    found: bool  # the features were found in the scan


class StateFrame(Strict):
    """Server -> client after every step (and once on connecting)."""

    type: Literal["state"]
    v: Literal[1] = PROTOCOL_VERSION
    session: str
    episode: int
    step: int
    time: float  # [s] simulated time in the episode
    phase: Literal[1, 2]
    actor: str  # human, supplied policy, learner, exploration, fallback, idle
    running: bool
    place: list[float]  # mountain-car/line-car: state; robot: pose (x, y, theta)
    observation: list[float]
    action: list[float]
    reward: float
    episode_return: float
    done: bool  # this step ended the episode
    q: QCurve | None
    sight: Sight | None
    counters: Counters
    rate: float  # [Hz] control rate achieved over the last few seconds
    latency: float  # [ms] from the step reading the newest command to this frame being ready
    command_age: float  # [ms] how long that command had waited for the step (period-bound)
    command_seq: int  # newest joystick command seen (-1: none)
    deadman: bool  # the stick was released or silent: the zero/stop action applies


class Scene(Strict):
    """Server -> client on connecting and whenever the world's layout changes."""

    type: Literal["scene"]
    v: Literal[1] = PROTOCOL_VERSION
    world: WorldId
    bounds: list[float]  # xmin, xmax, ymin, ymax [m] (mountain-car: position and height)
    walls: list[list[list[float]]]  # segments [[x0, y0], [x1, y1]]
    circles: list[list[float]]  # obstacles [x, y, r]
    goal: list[float]  # obstacles: [x, y, r]; corridor: [x_from, x_to]; mountain-car: [x]
    hill: list[list[float]]  # mountain-car: (x, height) samples of the hill; else empty
    robot_radius: float


class Event(Strict):
    """Server -> client: something happened (episode end, backup, mark, phase, job...)."""

    type: Literal["event"]
    v: Literal[1] = PROTOCOL_VERSION
    kind: str
    data: dict[str, float | int | str | bool | list[float] | dict[str, float | None] | None]


class ErrorMessage(Strict):
    type: Literal["error"]
    v: Literal[1] = PROTOCOL_VERSION
    detail: str


ServerMessage = Annotated[StateFrame | Scene | Event | ErrorMessage, Field(discriminator="type")]
SERVER_MESSAGE = TypeAdapter(ServerMessage)


Session.model_rebuild()
