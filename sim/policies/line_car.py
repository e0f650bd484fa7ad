"""Closed-form optimal line-car controller (Smart 2002, appendix A.2 and table 7.3)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sim.types import FloatArray

MAX_ACCELERATION = 1.0  # [m/s^2] the line-car's action bound


def optimal_line_car_action(observation: npt.ArrayLike) -> FloatArray:
    """A.2's optimal policy ``a = -(sqrt(2) v + p)``, clipped to [-1, 1], shape (1,).

    observation: (p [m], v [m/s]), shape (2,).
    """
    p, v = np.asarray(observation, dtype=np.float64)
    action = -(math.sqrt(2.0) * v + p)
    return np.array([min(max(action, -MAX_ACCELERATION), MAX_ACCELERATION)])
