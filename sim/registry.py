"""Gymnasium ids of the dissertation's worlds (Smart 2002, appendix A and chapter 7)."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "jaql/MountainCar-v0": "sim.mountain_car:MountainCarEnv",
    "jaql/LineCar-v0": "sim.line_car:LineCarEnv",
    "jaql/Corridor-v0": "sim.corridor:CorridorEnv",
    "jaql/Obstacles-v0": "sim.obstacles:ObstaclesEnv",
}


def register_all() -> None:
    """Register every world once; importing ``sim`` twice is harmless."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
