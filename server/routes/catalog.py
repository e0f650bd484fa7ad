"""GET /api/worlds and /api/learners: what can be taught with what (Smart 2002, ch. 6-7)."""

from __future__ import annotations

from fastapi import APIRouter

from server.catalog import LEARNERS, WORLDS
from server.schemas import LearnerInfo, WorldInfo

router = APIRouter(prefix="/api", tags=["catalogue"])


@router.get("/worlds")
def list_worlds() -> list[WorldInfo]:
    """The worlds, with their step period, observation, stick meaning and drivers."""
    return [spec.info for spec in WORLDS.values()]


@router.get("/learners")
def list_learners() -> list[LearnerInfo]:
    """The learners, with their parameters and defaults."""
    return list(LEARNERS.values())
