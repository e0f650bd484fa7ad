"""Lambda-returns along the reverse experience cache (ours, beyond Smart 2002, 5.5.2)."""

from __future__ import annotations

import numpy as np


def check_trace_decay(trace_decay: float, example: str = "trace_decay=0.9") -> None:
    """ValueError naming the value and the fix unless 0 <= trace_decay <= 1 (NaN fails too)."""
    if not 0 <= trace_decay <= 1:
        raise ValueError(
            f"trace_decay must be in [0, 1], got {trace_decay}; e.g. {example} for "
            "lambda-returns, or 0 to back up one step at a time (the dissertation's)"
        )


def bootstrap_value(
    q_next: float, terminal: bool, next_return: float | None, trace_decay: float
) -> float:
    """What a backup's target discounts: max Q(s', a'), 0 at a terminal step, or with the
    successor's target G' at hand (the reverse cache) (1 - lambda) max Q(s', a') +
    lambda G' (Peng and Williams' Q(lambda))."""
    check_trace_decay(trace_decay)
    if terminal:
        return 0.0
    if next_return is None:
        return q_next
    if not np.isfinite(next_return):
        raise ValueError(f"next_return must be finite, got {next_return}")
    return (1.0 - trace_decay) * q_next + trace_decay * float(next_return)
