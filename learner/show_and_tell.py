"""Show-and-tell: real views of marked places, and marks in the reward (Smart 2002, 5.5.3)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from learner.types import BoolArray, FloatArray

DEFAULT_POSE_SPREAD: tuple[float, float, float] = (0.1, 0.1, 0.1)
"""Robot worlds: half-widths (x [m], y [m], theta [rad]) of the uniform jitter of nearby views."""
DEFAULT_STATE_SPREAD_FRACTION = 0.02
"""Car worlds: half-width of the nearby jitter per coordinate, as a share of the observation box."""
JITTER_TRIES = 100  # draws of one nearby view before it is left out (a corner of a 2-D box
# accepts a quarter of them: 100 refusals in a row happen about once in 10^12)
SEED_LIMIT = 2**31  # each view's world is seeded with an int below this, drawn from rng
POSE_SIZE = 3  # a robot pose is (x [m], y [m], theta [rad])
HEADING = 2  # index of theta in a pose; its differences wrap around

EnvFactory = Callable[[], gym.Env]


class PlaceKind(NamedTuple):
    """How a world is put at a place, and what a place is there."""

    key: str  # the reset option that places the world: "pose" (robot) or "state" (car)
    size: int  # numbers in a place
    names: str  # what those numbers are, for messages


def place_kind(env: gym.Env) -> PlaceKind:
    """A robot world (one with a true ``pose``) is placed by pose, any other by its state."""
    if isinstance(getattr(env.unwrapped, "pose", None), np.ndarray):
        return PlaceKind("pose", POSE_SIZE, "x [m], y [m], theta [rad]")
    size = int(np.prod(env.observation_space.shape))
    return PlaceKind("state", size, f"the {size} state variables, as observed")


def place_vector(place: Any, kind: PlaceKind, name: str = "place") -> FloatArray:
    """place as a finite float vector of the right length, or a ValueError naming it."""
    try:
        vector = np.asarray(place, dtype=float).reshape(-1)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} {place!r} is not a list of numbers; give {kind.names}") from error
    if vector.shape != (kind.size,):
        raise ValueError(
            f"{name} {place!r} has {vector.size} numbers; this world's {kind.key} has "
            f"{kind.size}: {kind.names}"
        )
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} {place!r} is not finite; give {kind.size} finite numbers")
    return vector


def _count(value: Any, name: str, minimum: int) -> int:
    """value as an int >= minimum, or a ValueError naming it (bools are not counts)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def outside_world(base: Any, pose: FloatArray) -> str:
    """Why a robot pose lies outside its world ("" if it does not): beyond the walls' extent,
    or farther from the goal than the world's give-up distance (the open obstacle floor)."""
    corners = np.asarray(base.geometry.walls, dtype=float).reshape(-1, 2)  # (2 n_walls, 2)
    if len(corners):
        low, high = corners.min(axis=0), corners.max(axis=0)
        if np.any(pose[:2] < low) or np.any(pose[:2] > high):
            return (
                f"x must lie in [{low[0]:g}, {high[0]:g}] m and y in [{low[1]:g}, {high[1]:g}] "
                "m, inside the walls"
            )
    limit = getattr(getattr(base, "params", None), "give_up_distance", None)
    goal = getattr(base, "goal", None)
    if limit is not None and goal is not None:
        distance = float(np.linalg.norm(pose[:2] - np.asarray(goal, dtype=float)))
        if distance > limit:
            return (
                f"it is {distance:.2f} m from the goal {np.asarray(goal).tolist()}, beyond the "
                f"world's give-up distance of {limit:g} m"
            )
    return ""


def _view(
    make_env: EnvFactory, kind: PlaceKind, place: FloatArray, seed: int, options: Mapping
) -> tuple[FloatArray, dict]:
    """The observation of a fresh world reset at place (its own sensor noise, from seed)."""
    env = make_env()
    try:
        observation, info = env.reset(seed=seed, options={**options, kind.key: place.tolist()})
        problem = outside_world(env.unwrapped, place) if kind.key == "pose" else ""
    finally:
        env.close()
    if problem:
        raise ValueError(
            f"pose {place.tolist()} lies outside the world: {problem}; choose one inside"
        )
    return np.asarray(observation, dtype=float).reshape(-1), info


def default_spread(env: gym.Env, kind: PlaceKind) -> FloatArray:
    """DEFAULT_POSE_SPREAD for robot poses; DEFAULT_STATE_SPREAD_FRACTION of the observation
    box for states (a box without finite bounds has no default: give spread)."""
    if kind.key == "pose":
        return np.array(DEFAULT_POSE_SPREAD)
    box = env.observation_space
    width = (np.asarray(box.high, dtype=float) - np.asarray(box.low, dtype=float)).reshape(-1)
    if not np.all(np.isfinite(width)):
        raise ValueError(
            "the observation box is unbounded, so nearby views need an explicit spread"
        )
    return DEFAULT_STATE_SPREAD_FRACTION * width


def _spread(spread: Any, env: gym.Env, kind: PlaceKind) -> FloatArray:
    if spread is None:
        return default_spread(env, kind)
    vector = place_vector(spread, kind, "spread")
    if np.any(vector < 0):
        raise ValueError(f"spread {spread!r} must be >= 0 in every coordinate ({kind.names})")
    return vector


def _nearby_view(
    make_env: EnvFactory,
    kind: PlaceKind,
    place: FloatArray,
    spread: FloatArray,
    rng: np.random.Generator,
    options: Mapping,
) -> tuple[FloatArray, dict] | None:
    """A view from a place jittered uniformly within +-spread; a jittered place the world
    refuses (in a wall, outside the box) is drawn again, up to JITTER_TRIES times."""
    for _ in range(JITTER_TRIES):
        jittered = place + rng.uniform(-spread, spread)
        try:
            return _view(make_env, kind, jittered, int(rng.integers(SEED_LIMIT)), options)
        except ValueError:
            continue
    return None


def mark_observations(
    make_env: EnvFactory,
    place: Any,
    n_views: int = 5,
    nearby: int = 0,
    spread: Any = None,
    rng: np.random.Generator | int | None = None,
    options: Mapping[str, Any] | None = None,
) -> FloatArray:
    """Observations of a marked place as the world's own sensors give them (5.5.3).

    Each view resets a fresh world from ``make_env()`` at the place, seeded from ``rng``, and
    keeps the observation it returns. In a robot world ``place`` is a pose (x [m], y [m],
    theta [rad]) and the observation comes from a noisy laser scan through the feature
    pipeline, so every view differs a little. In a car world ``place`` is the state, and the
    observation is the state itself: its ``n_views`` rows are equal.

    ``nearby`` more views come from places "close to it": the place plus uniform noise within
    +-``spread`` per coordinate (default ``DEFAULT_POSE_SPREAD``, 0.1 m, 0.1 m, 0.1 rad, for
    poses; ``DEFAULT_STATE_SPREAD_FRACTION``, 2%, of the observation box for states). A
    jittered place the world refuses is drawn again; after ``JITTER_TRIES`` refusals that view
    is left out. ``options`` are further reset options (the obstacle world's ``goal`` and
    ``obstacles``, so every view sees the same layout). ``rng`` is a Generator or a seed.

    Views whose features the world could not find (``info["features_found"]`` False, the
    corridor's sentinel observation) are dropped. The obstacle world's empty obstacle slots
    are kept: "nothing detected" is a real observation there.

    Returns the kept views, exact ones first, shape (n_kept, obs_dim). Raises ValueError for
    a place of the wrong length, not finite, in a wall, outside the world, or where no view
    found the features.
    """
    rng = np.random.default_rng(rng)
    n_views, nearby = _count(n_views, "n_views", 1), _count(nearby, "nearby", 0)
    probe = make_env()
    kind = place_kind(probe)
    place = place_vector(place, kind)
    jitter = _spread(spread, probe, kind) if nearby or spread is not None else None
    probe.close()
    options = dict(options or {})
    if kind.key in options:
        raise ValueError(f"give the {kind.key} as place, not as reset option {kind.key!r}")
    views = [
        _view(make_env, kind, place, int(rng.integers(SEED_LIMIT)), options) for _ in range(n_views)
    ]
    for _ in range(nearby):
        view = _nearby_view(make_env, kind, place, jitter, rng, options)
        views += [view] if view is not None else []
    return _found_views(views, f"{kind.key} {place.tolist()}")


def _found_views(views: list[tuple[FloatArray, dict]], where: str) -> FloatArray:
    """The observations whose features were found, stacked (n_kept, obs_dim)."""
    kept = [observation for observation, info in views if info.get("features_found", True)]
    if not kept:
        reason = views[-1][1].get("features_reason", "features not found")
        raise ValueError(
            f"the world found no features in any of the {len(views)} views from {where} "
            f"({reason}); mark another pose, e.g. one facing along the corridor"
        )
    return np.vstack(kept)


# ---- the marks in the reward function ------------------------------------------------------
class Mark(NamedTuple):
    """A marked region and its reward: (place, reward, radius)."""

    place: FloatArray  # the marked state or pose, shape (size,)
    reward: float  # added to the world's reward on every step that arrives inside
    radius: FloatArray  # semi-axes of the region per coordinate, in the place's units; inf: any


def _wrap(angle: FloatArray) -> FloatArray:
    """Angles [rad] into [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


class MarkedReward(gym.Wrapper):
    """Build show-and-tell marks into the reward function (5.5.3) so backups do not overwrite
    the values ``JaqlAgent.show_and_tell`` put in.

    A mark is (place, reward, radius). The world's true place after each step is the robot's
    pose (``info["pose"]``) in the robot worlds and the state elsewhere (``info["state"]`` if
    the world reports it, e.g. the line-car's unclipped state, else the observation). It lies
    inside a mark when ``sum(((place - mark) / radius) ** 2) <= 1``: an axis-aligned
    ellipsoid with one semi-axis per coordinate in the place's own units (m, m, rad for a
    pose; the state's units otherwise), headings compared around the circle, and an infinite
    semi-axis ignoring its coordinate. A single number r means (r [m], r [m], inf) for a pose,
    a disc on the floor whatever the heading, and r in every coordinate of a state. Every mark
    containing the place adds its reward to that step's reward.

    ``end_at_positive`` (default True) also terminates the episode on arriving inside a mark
    with a positive reward. Why: show-and-tell stores a mark as a terminal value (its reward,
    no bootstrap); a backup there is then ``r_mark + r`` and the stored value survives,
    whereas a non-terminal backup ``r_mark + gamma max Q`` climbs above it and makes loitering
    in a good mark pay. Negative marks never end an episode: 5.5.3 expects the robot to stay
    away from bad areas, and ending the episode there would be a way out of a long costly
    episode. With ``end_at_positive=False`` a good mark is a reward the robot passes through,
    and its value is left to be "modified by actual experiences" as 5.5.3's last paragraph
    describes.

    ``info`` gains ``mark_reward`` (the reward added), ``marks_hit`` (indices into ``marks``)
    and ``ended_at_mark`` (this wrapper ended the episode).
    """

    def __init__(
        self,
        env: gym.Env,
        marks: Iterable[tuple[Any, float, Any]] = (),
        *,
        end_at_positive: bool = True,
    ) -> None:
        super().__init__(env)
        self.kind = place_kind(env)
        self.end_at_positive = bool(end_at_positive)
        self.marks: list[Mark] = []
        for place, reward, radius in marks:
            self.add_mark(place, reward, radius)

    def add_mark(self, place: Any, reward: float, radius: Any) -> Mark:
        """Check and keep one mark; radius as in the class docstring."""
        vector = place_vector(place, self.kind, "mark place")
        if isinstance(reward, bool) or not isinstance(reward, int | float | np.number):
            raise ValueError(f"a mark's reward must be a finite number, got {reward!r}")
        if not np.isfinite(reward):
            raise ValueError(f"a mark's reward must be a finite number, got {reward!r}")
        mark = Mark(vector, float(reward), self._radius(radius))
        self.marks.append(mark)
        return mark

    def _radius(self, radius: Any) -> FloatArray:
        values = np.asarray(radius, dtype=float).reshape(-1)
        if values.size == 1 and self.kind.key == "pose":
            values = np.array([values[0], values[0], np.inf])  # a disc on the floor
        elif values.size == 1:
            values = np.full(self.kind.size, values[0])
        if values.shape != (self.kind.size,) or np.any(np.isnan(values)) or np.any(values <= 0):
            raise ValueError(
                f"radius {radius!r} must be one number or {self.kind.size} ({self.kind.names}), "
                "each > 0 (inf ignores a coordinate)"
            )
        if not np.any(np.isfinite(values)):
            raise ValueError(f"radius {radius!r} is infinite everywhere; bound one coordinate")
        return values

    def inside(self, place: Any) -> BoolArray:
        """Which marks contain a state or pose, shape (n_marks,)."""
        place = place_vector(place, self.kind)
        if not self.marks:
            return np.zeros(0, dtype=bool)
        centres = np.array([m.place for m in self.marks])  # (n_marks, size)
        radii = np.array([m.radius for m in self.marks])  # (n_marks, size)
        offsets = place - centres
        if self.kind.key == "pose":
            offsets[:, HEADING] = _wrap(offsets[:, HEADING])
        return np.sum((offsets / radii) ** 2, axis=1) <= 1.0

    def true_place(self, observation: Any, info: Mapping[str, Any]) -> FloatArray:
        """The pose or state the world is really in (see the class docstring)."""
        if self.kind.key == "pose":
            return np.asarray(info.get("pose", self.env.unwrapped.pose), dtype=float)
        return np.asarray(info.get("state", observation), dtype=float).reshape(-1)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        hit = self.inside(self.true_place(observation, info))
        rewards = np.array([m.reward for m in self.marks], dtype=float)  # (n_marks,)
        bonus = float(rewards[hit].sum())
        ended = self.end_at_positive and bool(np.any(rewards[hit] > 0)) and not terminated
        info = {
            **info,
            "mark_reward": bonus,
            "marks_hit": np.flatnonzero(hit).tolist(),
            "ended_at_mark": ended,
        }
        truncated = bool(truncated) and not ended  # a mark's end is a termination
        return observation, float(reward) + bonus, bool(terminated) or ended, truncated, info
