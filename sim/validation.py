"""Checks on what a caller hands an environment: actions and reset options."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from sim.types import FloatArray


def clip_action(action: Any, space: spaces.Box) -> FloatArray:
    """The action as a float array clipped into the Box; ValueError on NaN, inf or bad shape.

    Out-of-bounds actions are clipped (every world documents this); a non-finite one is
    almost always a bug upstream, so it is refused rather than silently repaired.
    """
    try:
        values = np.asarray(action, dtype=float).reshape(space.shape)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"action {action!r} cannot be read as a float array of shape {space.shape}"
        ) from error
    if not np.all(np.isfinite(values)):
        raise ValueError(
            f"action {values.tolist()} is not finite; pass numbers within "
            f"[{space.low.tolist()}, {space.high.tolist()}]"
        )
    return np.clip(values, space.low, space.high)


def check_option_keys(options: Mapping[str, Any] | None, allowed: Iterable[str]) -> dict:
    """The reset options as a dict, refusing keys the world does not know."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; this world accepts {sorted(allowed)}")
    return options


def finite_vector(value: Any, length: int, name: str) -> FloatArray:
    """A finite float vector of the given length, or a ValueError naming it."""
    try:
        vector = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} {value!r} is not a list of {length} numbers") from error
    if vector.shape != (length,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be {length} finite numbers, got {value!r}")
    return vector


def positive_int(value: Any, name: str) -> int:
    """value as an int >= 1, or a ValueError naming it (bools are not counts)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)
