"""The studio's worlds and learners: how each is built, driven and drawn (Smart 2002, ch. 6-7)."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from learner.baselines import (
    Cmac,
    CmacParams,
    LocallyWeightedAverage,
    LwaParams,
    TabularParams,
    TabularQ,
)
from learner.experiments.line_car import LINE_CAR_HEDGER, LineCarProtocol
from learner.experiments.mountain_car import LEARNERS as MOUNTAIN_CAR_LEARNERS
from learner.experiments.mountain_car import MountainCarProtocol
from learner.experiments.robot_tasks import HEADING_WEIGHT, distance_weights
from learner.experiments.robot_tasks import LEARNERS as ROBOT_LEARNERS
from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlParams, ValueFunction
from server.schemas import LearnerInfo, ParameterInfo, Parameters, WorldInfo
from sim.corridor import CorridorEnv
from sim.line_car import START_STATE, LineCarEnv
from sim.mountain_car import DEMONSTRATION_START, EVALUATION_STARTS, MountainCarEnv
from sim.obstacles import ObstaclesEnv
from sim.policies.corridor import ProportionalCorridorController
from sim.policies.homing import HomingDriver
from sim.policies.line_car import optimal_line_car_action
from sim.policies.mountain_car import EnergyPumpingDriver

Policy = Callable[[np.ndarray], np.ndarray]
DriverFactory = Callable[[gym.Env, np.random.Generator], Policy]


@dataclass(frozen=True)
class WorldSpec:
    """One world of the studio and its protocol's defaults."""

    info: WorldInfo
    build: Callable[[Parameters], gym.Env]  # a fresh world for the resolved parameters
    drivers: dict[str, DriverFactory]  # supplied policies that can drive phase one
    fallback: str | None  # the driver phase two falls back on (5.4.2); None: no coded policy
    defaults: dict[str, Any]  # learning defaults of the dissertation's protocol
    hedger: dict[str, Any]  # HEDGER settings of that protocol
    evaluation: Callable[[gym.Env], list[dict[str, Any]]]  # reset options of the fixed starts
    demonstration_start: Callable[[gym.Env], dict[str, Any] | None]  # phase-one reset options
    # Defaults of the task a world option picks (homing is the obstacle world with none):
    # applied on top of ``defaults`` when a session is created, under the person's choices.
    task_defaults: Callable[[dict[str, Any]], dict[str, Any]] = lambda _: {}

    @property
    def robot(self) -> bool:
        return self.info.id in ("corridor", "obstacles")


def stick_action(world: str, x: float, y: float, env: gym.Env) -> np.ndarray:
    """The joystick's meaning: push left/right in the car worlds; in the robot worlds the
    stick steers (right is clockwise, a negative turn rate) and the task sets the speed."""
    high = float(env.action_space.high[0])
    if world in ("corridor", "obstacles"):
        return np.array([-x * high])
    return np.array([x * high])


def _param(name: str, kind: str, default: Any, lo: float | None, hi: float | None, text: str):
    return ParameterInfo(
        name=name, kind=kind, default=default, minimum=lo, maximum=hi, description=text
    )


def _mountain_car(_: Parameters) -> gym.Env:
    return MountainCarEnv(max_steps=200)


def _line_car(_: Parameters) -> gym.Env:
    return LineCarEnv(max_steps=200)


def _corridor(p: Parameters) -> gym.Env:
    return CorridorEnv(length=p.corridor_length, width=p.corridor_width)


def _obstacles(p: Parameters) -> gym.Env:
    return ObstaclesEnv(n_obstacles=p.n_obstacles)


def _grid_starts(_: gym.Env) -> list[dict[str, Any]]:
    return [{"state": s.tolist()} for s in EVALUATION_STARTS]


def _indexed_starts(count: int) -> Callable[[gym.Env], list[dict[str, Any]]]:
    return lambda _: [{"evaluation": i} for i in range(count)]


_HOMING_LEARNER = ROBOT_LEARNERS["hedger-default-k30-h5-ranked"]
HOMING_DEFAULTS = {
    key: _HOMING_LEARNER[key]
    for key in ("k", "use_lwa", "prefer_confident", "lwa_ranks_unknown", "auto_bandwidth")
}
"""Homing's learner (7.4.1): the constant default where HEDGER is unsure, confident values
first, k = 30, and where no action is known LWA ranks them (`jaql bench obstacles --obstacles
0 --learner hedger-default-k30-h5-ranked`: 10 of 10 after 5 demonstrations and after 5
phase-two runs on seeds 0-19). It does worse with obstacles, which keep LWA."""
OBSTACLE_HEADING_WEIGHT = _HOMING_LEARNER[HEADING_WEIGHT]
"""The obstacle world's headings count 5 times in HEDGER's distances (4.5.2), with or without
obstacles, so a query's neighbours face the goal and the obstacles as it does
(docs/results-robots.md): `hedger-default-k30-h5-ranked` for homing,
`hedger-confident-h5` with obstacles."""


def _homing_defaults(p: dict[str, Any]) -> dict[str, Any]:
    """HOMING_DEFAULTS where there is no obstacle; a person who turned prefer_confident off
    also loses lwa_ranks_unknown, which needs it."""
    if p["n_obstacles"] != 0:
        return {}
    if p["prefer_confident"] is False:
        return {**HOMING_DEFAULTS, "lwa_ranks_unknown": False}
    return HOMING_DEFAULTS


CORRIDOR_SIZE = [
    _param("corridor_length", "float", 10.0, 3.0, 20.0, "corridor length [m]"),
    _param("corridor_width", "float", 2.0, 1.0, 10.0, "corridor width [m]"),
]

_MOUNTAIN_CAR_PROTOCOL = MountainCarProtocol()
_LINE_CAR_PROTOCOL = LineCarProtocol()
_MOUNTAIN_CAR_HEDGER = MOUNTAIN_CAR_LEARNERS["hedger"]

WORLDS: dict[str, WorldSpec] = {
    "mountain-car": WorldSpec(
        info=WorldInfo(
            id="mountain-car",
            title="Mountain-car (6.1, 7.1)",
            period=0.05,
            observation=["position [m]", "velocity [m/s]"],
            action="force, -1 (left) to +1 (right)",
            stick="push left or right",
            drivers=["energy pumping"],
            parameters=[],
            value_dims=[0, 1],
        ),
        build=_mountain_car,
        drivers={"energy pumping": lambda env, rng: EnergyPumpingDriver(rng)},
        fallback=None,
        # The bench's settings (learner/experiments/mountain_car.py; docs/results-mountain-car.md,
        # "Mountain-car with JAQL"), read from there so the two cannot drift apart.
        defaults={
            "alpha": _MOUNTAIN_CAR_PROTOCOL.alpha,
            "gamma": _MOUNTAIN_CAR_PROTOCOL.gamma,
            "epsilon": _MOUNTAIN_CAR_PROTOCOL.epsilon,
            "sigma": _MOUNTAIN_CAR_PROTOCOL.sigma,
            "prefer_confident": _MOUNTAIN_CAR_HEDGER["prefer_confident"],
            "auto_bandwidth": _MOUNTAIN_CAR_HEDGER["auto_bandwidth"],
        },
        hedger={
            "k": _MOUNTAIN_CAR_HEDGER["k"],
            "input_weights": _MOUNTAIN_CAR_HEDGER["input_weights"],
            "horizon": _MOUNTAIN_CAR_PROTOCOL.max_steps,
        },
        evaluation=_grid_starts,
        demonstration_start=lambda _: {"state": list(DEMONSTRATION_START)},
    ),
    "line-car": WorldSpec(
        info=WorldInfo(
            id="line-car",
            title="Line-car (7.2)",
            period=0.05,
            observation=["position [m]", "velocity [m/s]"],
            action="acceleration [m/s^2], -1 to +1",
            stick="push left or right",
            drivers=["optimal"],
            parameters=[],
            value_dims=[0, 1],
        ),
        build=_line_car,
        drivers={"optimal": lambda env, rng: optimal_line_car_action},
        fallback=None,
        # The bench's settings (learner/experiments/line_car.py), read from there.
        defaults={
            "alpha": _LINE_CAR_PROTOCOL.alpha,
            "gamma": _LINE_CAR_PROTOCOL.gamma,
            "epsilon": _LINE_CAR_PROTOCOL.epsilon,
            "sigma": _LINE_CAR_PROTOCOL.sigma,
            "prefer_confident": _LINE_CAR_PROTOCOL.prefer_confident,
        },
        hedger={
            "k": _LINE_CAR_PROTOCOL.k,
            "horizon": _LINE_CAR_PROTOCOL.max_steps,
            **LINE_CAR_HEDGER,
        },
        evaluation=lambda _: [{"state": list(START_STATE)}],
        demonstration_start=lambda _: {"state": list(START_STATE)},
    ),
    "corridor": WorldSpec(
        info=WorldInfo(
            id="corridor",
            title="Corridor-following (7.3)",
            period=1 / 3,
            observation=["distance to the end [m]", "position across [m]", "bearing [rad]"],
            action="rotation speed, -1 (clockwise) to +1 (anticlockwise) rad/s",
            stick="steer: the stick sets the rotation speed, the wall distance the speed",
            drivers=["example policy"],
            parameters=CORRIDOR_SIZE,
            value_dims=[0, 1],
        ),
        build=_corridor,
        drivers={"example policy": lambda env, rng: ProportionalCorridorController(rng)},
        fallback="example policy",
        # Confident values first: with LWA as printed the greedy runs leave the demonstrated
        # region (docs/results-robots.md).
        defaults={
            "alpha": 0.2,
            "gamma": 0.99,
            "epsilon": 0.2,
            "sigma": 0.03,
            "prefer_confident": True,
        },
        hedger={"k": 10, "reward_bounds": (0.0, 10.0), "horizon": 500},
        evaluation=_indexed_starts(5),
        demonstration_start=lambda _: None,
    ),
    "obstacles": WorldSpec(
        info=WorldInfo(
            id="obstacles",
            title="Obstacle avoidance and homing (7.4)",
            period=1 / 3,
            observation=[
                "goal distance [m]",
                "goal heading [rad]",
                "obstacle 1 distance [m]",
                "obstacle 1 heading [rad]",
                "obstacle 2 distance [m]",
                "obstacle 2 heading [rad]",
            ],
            action="rotation speed, -1 (clockwise) to +1 (anticlockwise) rad/s",
            stick="steer: the stick sets the rotation speed; the speed is fixed at 0.1 m/s",
            drivers=["homing"],
            parameters=[_param("n_obstacles", "int", 1, 0, 2, "obstacles, 0 (homing) to 2")],
            value_dims=[0, 1],
        ),
        build=_obstacles,
        drivers={"homing": lambda env, rng: HomingDriver(env, rng)},
        fallback=None,
        defaults={
            "alpha": 0.2,
            "gamma": 0.9,
            "epsilon": 0.2,
            "sigma": 0.03,
            "prefer_confident": True,
            # as the obstacle benches' learner, hedger-confident-h5 (docs/results-robots.md)
            "auto_bandwidth": ROBOT_LEARNERS["hedger-confident-h5"]["auto_bandwidth"],
        },
        hedger={
            "reward_bounds": (-1.0, 1.0),
            "horizon": 600,
            HEADING_WEIGHT: OBSTACLE_HEADING_WEIGHT,
        },
        evaluation=_indexed_starts(10),
        demonstration_start=lambda _: None,
        task_defaults=_homing_defaults,
    ),
}

COMMON = [
    _param("alpha", "float", 0.2, 0.0, 1.0, "learning rate"),
    _param("gamma", "float", 0.99, 0.0, 1.0, "discount factor"),
    _param("epsilon", "float", 0.2, 0.0, 1.0, "phase two: chance of an exploratory action"),
    _param("sigma", "float", 0.1, 0.0, 10.0, "phase two: exploration noise [action units]"),
    _param(
        "explore_hold",
        "int",
        1,
        1,
        100,
        "phase two: steps one exploratory push lasts (ours; 1: a fresh one at every step)",
    ),
    _param("reverse_cache", "bool", True, None, None, "reverse experience cache (5.5.2)"),
    _param(
        "trace_decay",
        "float",
        0.0,
        0.0,
        1.0,
        "lambda-returns along the reverse cache (ours; 0: one-step backups; needs the cache)",
    ),
    _param("fallback", "bool", True, None, None, "supplied policy acts where unsure (5.4.2)"),
]
NEIGHBOURS = [
    _param("k", "int", 10, 2, 200, "neighbours per prediction"),
    _param("bandwidth", "float", 0.15, 0.001, 10.0, "kernel bandwidth [scaled units]"),
]
SWITCHES = [
    _param("use_hull", "bool", True, None, None, "independent variable hull (4.6.3)"),
    _param("use_lwa", "bool", True, None, None, "LWA answers unsure predictions"),
    _param("smoothing", "bool", True, None, None, "region smoothing (algorithm 8)"),
    _param("auto_bandwidth", "bool", True, None, None, "per-leaf bandwidth by LOOCV (4.7.2)"),
    _param(
        "prefer_confident", "bool", False, None, None, "greedy search ranks confident values first"
    ),
    _param(
        "lwa_ranks_unknown",
        "bool",
        False,
        None,
        None,
        "where no action is known, LWA ranks them (needs prefer_confident)",
    ),
]

LEARNERS: dict[str, LearnerInfo] = {
    "hedger": LearnerInfo(
        id="hedger", title="HEDGER (ch. 4)", parameters=COMMON + NEIGHBOURS + SWITCHES
    ),
    "lwa": LearnerInfo(
        id="lwa", title="Locally weighted averaging", parameters=COMMON + NEIGHBOURS
    ),
    "cmac": LearnerInfo(id="cmac", title="CMAC, 10 tilings", parameters=COMMON),
    "tabular": LearnerInfo(id="tabular", title="Tabular Q, 100 buckets", parameters=COMMON),
}

STUDIO_DEFAULTS = {
    "k": 10,
    "bandwidth": 0.15,
    "use_hull": True,
    "use_lwa": True,
    "smoothing": True,
    "auto_bandwidth": True,
    "prefer_confident": False,
    "lwa_ranks_unknown": False,
    "reverse_cache": True,
    "trace_decay": 0.0,
    "explore_hold": 1,
    "fallback": True,
    "n_obstacles": 1,
    "corridor_length": 10.0,
    "corridor_width": 2.0,
    "speed": 1.0,
    "deadman": 0.5,
    "human_rewards_only": False,
    "seed": 0,
}


ADDED_PARAMETERS = {
    "prefer_confident": False,
    "lwa_ranks_unknown": False,
    "trace_decay": 0.0,
    "explore_hold": 1,
}
"""Parameters newer than some saved sessions, with the value those sessions ran with."""


def saved_parameters(stored: dict[str, Any]) -> Parameters:
    """A saved session's parameters (a log's header or change record, a saved learner's
    meta): any added since it was written take the value the session ran with."""
    return Parameters(**{**ADDED_PARAMETERS, **stored})


UNRECORDED_HEDGER: dict[str, dict[str, Any]] = {
    "mountain-car": {"input_weights": [1.0, 1.0, 3.0]},
    "obstacles": {HEADING_WEIGHT: 1.0},
}
"""HEDGER settings a world's sessions ran with before their log header recorded them, where
they differ from the world's settings now (mountain-car's velocity weight and the obstacle
world's heading weight came later)."""


def hedger_settings(world: str) -> dict[str, Any]:
    """A new session's HEDGER settings beyond its parameters, as its log header records them
    (JSON: tuples become lists)."""
    return {
        key: list(value) if isinstance(value, tuple) else value
        for key, value in WORLDS[world].hedger.items()
        if key != "k"  # k is a parameter
    }


def saved_hedger_settings(world: str, header: dict[str, Any]) -> dict[str, Any]:
    """A saved session's HEDGER settings: its header's, or for a header written before they
    were recorded, the ones its world's sessions ran with then."""
    if "hedger" in header:
        return dict(header["hedger"])
    return {**hedger_settings(world), **UNRECORDED_HEDGER.get(world, {})}


def hedger_arguments(settings: dict[str, Any]) -> dict[str, Any]:
    """Recorded HEDGER settings as HedgerParams arguments (JSON lists back to tuples)."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}


def check_hedger_settings(settings: Any) -> None:
    """ValueError unless settings can be a saved session's HEDGER settings (an imported
    bundle's header is not trusted)."""
    allowed = {key for spec in WORLDS.values() for key in spec.hedger} - {"k"}
    if not isinstance(settings, dict) or not set(settings) <= allowed:
        raise ValueError(
            f"HEDGER settings must be a mapping with keys among {sorted(allowed)}, got {settings!r}"
        )
    arguments = hedger_arguments(settings)
    weight = arguments.pop(HEADING_WEIGHT, 1.0)
    if isinstance(weight, bool) or not isinstance(weight, int | float) or not 0 < weight < math.inf:
        raise ValueError(
            f"HEDGER settings: {HEADING_WEIGHT} must be a positive number, got {weight!r}"
        )
    try:
        HedgerParams(**arguments)
    except TypeError as error:
        raise ValueError(f"HEDGER settings {settings!r} are not valid: {error}") from error


def resolve_parameters(world: str, learner: str, given: Parameters | None) -> Parameters:
    """Every parameter set: the person's choice, else the protocol's, else the studio's."""
    spec = WORLDS[world]
    merged = {**STUDIO_DEFAULTS, **{k: v for k, v in spec.hedger.items() if k == "k"}}
    merged.update(spec.defaults)
    chosen = given.model_dump(exclude_none=True) if given is not None else {}
    merged.update(spec.task_defaults({**merged, **chosen}))
    merged.update(chosen)
    return Parameters(**merged)


def combination_problem(p: Parameters) -> str | None:
    """Why resolved parameters cannot run together, naming the fix; None if they can. The
    rules are HedgerParams's and JaqlParams's own, asked of the switches alone."""
    try:
        HedgerParams(prefer_confident=p.prefer_confident, lwa_ranks_unknown=p.lwa_ranks_unknown)
        JaqlParams(reverse_cache=p.reverse_cache, trace_decay=p.trace_decay)
    except ValueError as error:
        return str(error)
    return None


def build_value_function(
    world: str,
    learner: str,
    env: gym.Env,
    p: Parameters,
    hedger: dict[str, Any] | None = None,
) -> ValueFunction:
    """The learner over the world's observation and action boxes; HEDGER takes the given
    settings beyond the parameters (a session's recorded ones), else the world's now."""
    box, actions = env.observation_space, env.action_space
    bounds = (box.low, box.high, actions.low, actions.high)
    if learner == "hedger":
        extra = hedger_arguments(hedger_settings(world) if hedger is None else hedger)
        if "input_weights" in extra and len(extra["input_weights"]) != box.shape[0] + 1:
            del extra["input_weights"]
        heading_weight = extra.pop(HEADING_WEIGHT, 1.0)
        if heading_weight != 1.0:  # the world's headings, however many obstacle slots it has
            extra["input_weights"] = distance_weights(env.unwrapped, 1.0, heading_weight)
        params = HedgerParams(
            k=max(p.k, box.shape[0] + actions.shape[0] + 2),
            alpha=p.alpha,
            gamma=p.gamma,
            bandwidth=p.bandwidth,
            use_hull=p.use_hull,
            use_lwa=p.use_lwa,
            smoothing=p.smoothing,
            auto_bandwidth=p.auto_bandwidth,
            prefer_confident=p.prefer_confident,
            lwa_ranks_unknown=p.lwa_ranks_unknown,
            **extra,
        )
        return Hedger(*bounds, params)
    if learner == "lwa":
        lwa = LwaParams(k=p.k, bandwidth=p.bandwidth, alpha=p.alpha, gamma=p.gamma)
        return LocallyWeightedAverage(*bounds, lwa)
    if learner == "cmac":
        return Cmac(*bounds, CmacParams(alpha=p.alpha, gamma=p.gamma))
    return TabularQ(*bounds, TabularParams(alpha=p.alpha, gamma=p.gamma))


def learner_class(learner: str) -> type:
    """The approximator class whose load() reads a saved learner of this id."""
    return {"hedger": Hedger, "lwa": LocallyWeightedAverage, "cmac": Cmac, "tabular": TabularQ}[
        learner
    ]


def learner_bytes(value_function: ValueFunction) -> bytes:
    """A learner's saved .npz as bytes (the approximators save to a path)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "learner.npz"
        value_function.save(path)
        return path.read_bytes()


def learner_from_bytes(learner: str, data: bytes) -> ValueFunction:
    """The learner a .npz of learner_bytes holds (np.load with allow_pickle=False)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "learner.npz"
        path.write_bytes(data)
        return learner_class(learner).load(path)


def hill_profile(samples: int = 60) -> list[list[float]]:
    """Mountain-car's hill, height sin(3x), for drawing."""
    xs = np.linspace(-1.2, 0.5, samples)
    return [[float(x), float(math.sin(3 * x))] for x in xs]
