"""The interface of supplied control policies (Smart 2002, section 5.3.2)."""

from __future__ import annotations

from abc import ABC, abstractmethod

from sim.types import FloatArray


class SuppliedPolicy(ABC):
    """A controller mapping an observation to an action, as JAQL's phase one uses it.

    Subclasses implement ``__call__``; those that vary between runs (a gain drawn per run,
    a wiggle's phase) override ``begin_episode``, which callers invoke before every run.
    """

    def begin_episode(self) -> None:  # noqa: B027 (optional hook, not abstract)
        """Prepare for a new run; the default keeps nothing between steps."""

    @abstractmethod
    def __call__(self, observation: FloatArray) -> FloatArray:
        """The action for an observation, inside the world's action bounds."""
