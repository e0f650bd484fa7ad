"""Greedy action search: samples, pairwise bisection, Brent (Smart 2002, section 4.8, alg. 9).

Algorithm 9 prints "minimum point" but returns the maximum (SEED-NOTES.md): these functions
maximise. ``value_of`` is always batched: it takes actions shaped (n, action_dims) and returns
their values shaped (n,), so the sampling stages cost one call each.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from learner.types import FloatArray, IntArray

ValueFunction = Callable[[FloatArray], FloatArray]
"""Values of a batch of actions, shape (n, action_dims) -> (n,), at one fixed state."""


@dataclass(frozen=True)
class SearchParams:
    """Budget and resolution of the greedy search."""

    initial_samples: int = 11  # evenly spaced, ends included: a peak 1/10 of the range wide
    # always holds a sample
    bisection_peaks: int = 2  # local maxima of the samples whose intervals are halved
    brent_evaluations: int = 10  # most evaluations Brent's method may spend in the bracket
    tolerance: float = 2e-4  # Brent's x tolerance, as a fraction of the action range
    samples_per_dimension: int = 5  # grid per axis for multi-dimensional action boxes

    def __post_init__(self) -> None:
        if self.initial_samples < 3:
            raise ValueError(f"initial_samples must be >= 3, got {self.initial_samples}")
        if self.brent_evaluations < 1:
            raise ValueError(f"brent_evaluations must be >= 1, got {self.brent_evaluations}")
        if not 0 < self.tolerance < 0.1:
            raise ValueError(f"tolerance must be in (0, 0.1) of the range, got {self.tolerance}")
        if self.samples_per_dimension < 2:
            raise ValueError(
                f"samples_per_dimension must be >= 2, got {self.samples_per_dimension}"
            )


class GreedyAction(NamedTuple):
    """The best action found and its value."""

    action: FloatArray  # shape (action_dims,)
    value: float
    evaluations: int  # calls' worth of single-action values spent


def local_maxima(values: FloatArray | list[float], count: int) -> list[int]:
    """Indices of up to ``count`` samples that beat both neighbours, highest first."""
    v = values.tolist() if isinstance(values, np.ndarray) else list(values)
    padded = [-math.inf, *v, -math.inf]
    peaks = [
        i for i in range(len(v)) if padded[i + 1] >= padded[i] and padded[i + 1] >= padded[i + 2]
    ]
    peaks.sort(key=lambda i: -v[i])  # stable: equal peaks keep their order
    return peaks[:count]


def pairwise_bisection_bracket(
    actions: FloatArray, values: FloatArray, value_of: ValueFunction, peaks: int
) -> tuple[float, float, list[float], list[float]]:
    """One pass of pairwise bisection: halve the intervals either side of the best few
    local maxima of the samples (so a peak whose centre fell between samples still
    shows), then bracket the overall best between its neighbours.

    actions: sorted 1-D sample positions, shape (n,); values: theirs. Returns (low, high) of
    the bracket and all positions and values seen, sorted. In Python floats: a dozen numbers
    cost less as a list than as numpy calls.
    """
    a, v = actions.tolist(), values.tolist()
    neighbours = {
        (min(i, j), max(i, j))
        for i in local_maxima(v, peaks)
        for j in (i - 1, i + 1)
        if 0 <= j < len(a)
    }
    midpoints = [0.5 * (a[i] + a[j]) for i, j in sorted(neighbours)]
    if midpoints:
        a += midpoints
        v += value_of(np.array(midpoints)[:, None]).tolist()
    order = sorted(range(len(a)), key=a.__getitem__)  # stable, as argsort(kind="stable")
    seen_actions, seen_values = [a[i] for i in order], [v[i] for i in order]
    best = max(range(len(seen_values)), key=seen_values.__getitem__)  # the first best
    low = seen_actions[max(best - 1, 0)]
    high = seen_actions[min(best + 1, len(seen_actions) - 1)]
    return low, high, seen_actions, seen_values


@functools.lru_cache(maxsize=64)
def _samples(low: float, high: float, count: int) -> FloatArray:
    """np.linspace(low, high, count), read-only, made once per range (the search's first
    stage asks for the same samples at every state)."""
    samples = np.linspace(low, high, count)
    samples.flags.writeable = False
    return samples


def greedy_action_1d(
    value_of: ValueFunction,
    low: float,
    high: float,
    params: SearchParams = SearchParams(),
    value_one: Callable[[float], float] | None = None,
) -> GreedyAction:
    """Algorithm 9 on [low, high]: samples, one pass of pairwise bisection, Brent in the
    bracket. The best point seen anywhere wins, so maxima at the bounds (bang-bang) and
    flat plateaus are handled: Brent only ever improves on the samples. ``value_one``, if
    given, is value_of for one action as a float (Brent asks one at a time)."""
    if value_one is None:

        def value_one(a: float) -> float:
            return float(value_of(np.array([[a]]))[0])

    actions = _samples(low, high, params.initial_samples)
    values = value_of(actions[:, None])
    bracket_low, bracket_high, seen_a, seen_v = pairwise_bisection_bracket(
        actions, values, value_of, params.bisection_peaks
    )
    evaluations = len(seen_a)
    best = max(range(len(seen_v)), key=seen_v.__getitem__)  # the first best, as np.argmax
    best_action, best_value = seen_a[best], seen_v[best]
    probe = bound_probe(best_action, low, high, params)
    if probe is not None:
        evaluations += 1
        probe_value = value_one(probe)
        if not probe_value > best_value:
            return GreedyAction(np.array([best_action]), best_value, evaluations)
        best_action, best_value = probe, probe_value
    if bracket_high > bracket_low:
        x, fx, used = brent_bounded(
            lambda a: -value_one(a),
            bracket_low,
            bracket_high,
            params.tolerance * (high - low),
            params.brent_evaluations,
        )
        evaluations += used
        if -fx > best_value:
            best_action, best_value = x, -fx
    return GreedyAction(np.array([best_action]), best_value, evaluations)


def bound_probe(best: float, low: float, high: float, params: SearchParams) -> float | None:
    """Where to test a best point that lies on a bound, or None if it lies inside.

    Beyond algorithm 9: Brent's method assumes one maximum in its bracket and only moves
    inside it, so at a maximum on the bound (mountain-car's bang-bang actions) it spends its
    whole budget creeping towards the bound. One probe a tolerance inside settles it: if the
    value falls away from the bound, the bound is the bracket's maximum; if not, Brent runs.
    """
    step = params.tolerance * (high - low)
    if best >= high:
        return high - step
    if best <= low:
        return low + step
    return None


def coordinate_brent(
    value_of: ValueFunction,
    start: FloatArray,
    low: FloatArray,
    high: FloatArray,
    spacing: FloatArray,
    params: SearchParams,
) -> tuple[FloatArray, float, int]:
    """Brent's method along one axis at a time, within a grid spacing of the start, two
    sweeps: algorithm 9's last stage applied per coordinate."""
    point, evaluations = start.copy(), 0
    best = float(value_of(point[None, :])[0])
    for _sweep in range(2):
        for axis in range(len(point)):
            lo = max(low[axis], point[axis] - spacing[axis])
            hi = min(high[axis], point[axis] + spacing[axis])

            def along(a: float, axis: int = axis) -> float:
                trial = point.copy()
                trial[axis] = a
                return -float(value_of(trial[None, :])[0])

            x, fx, used = brent_bounded(
                along,
                lo,
                hi,
                params.tolerance * (high[axis] - low[axis]),
                params.brent_evaluations,
            )
            evaluations += used
            if -fx > best:
                point[axis], best = x, -fx
    return point, best, evaluations + 1


def greedy_action_box(
    value_of: ValueFunction,
    low: FloatArray,
    high: FloatArray,
    params: SearchParams = SearchParams(),
) -> GreedyAction:
    """Beyond the dissertation: the best action in a multi-dimensional box. A grid of
    samples (ends included, so corners are tried), then coordinate-wise Brent from the best."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    n = params.samples_per_dimension
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(low, high, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(low))
    values = value_of(grid)
    best = int(np.argmax(values))
    spacing = (high - low) / (n - 1)
    point, value, used = coordinate_brent(value_of, grid[best], low, high, spacing, params)
    if value > float(values[best]):
        return GreedyAction(point, value, len(grid) + used)
    return GreedyAction(grid[best].copy(), float(values[best]), len(grid) + used)


def greedy_action(
    value_of: ValueFunction,
    low: FloatArray,
    high: FloatArray,
    params: SearchParams = SearchParams(),
    value_one: Callable[[float], float] | None = None,
) -> GreedyAction:
    """The greedy action in the Box [low, high]: algorithm 9 in one dimension, else the box
    search. A degenerate box (low == high) has one action."""
    low, high = (
        np.atleast_1d(np.asarray(low, dtype=float)),
        np.atleast_1d(np.asarray(high, dtype=float)),
    )
    if low.shape == high.shape == (1,):  # the common case, checked in Python floats
        lo, hi = float(low[0]), float(high[0])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"action bounds must be finite with low <= high, got {low} and {high}")
        if lo == hi:
            return GreedyAction(low.copy(), float(value_of(low[None, :])[0]), 1)
        return greedy_action_1d(value_of, lo, hi, params, value_one)
    if low.shape != high.shape or np.any(high < low) or not np.all(np.isfinite([low, high])):
        raise ValueError(f"action bounds must be finite with low <= high, got {low} and {high}")
    if np.all(high == low):
        return GreedyAction(low.copy(), float(value_of(low[None, :])[0]), 1)
    return greedy_action_box(value_of, low, high, params)


def brent_bounded(
    f: Callable[[float], float], a: float, b: float, xatol: float, maxfun: int
) -> tuple[float, float, int]:
    """Brent's bounded minimisation of f on [a, b]: scipy's fminbound
    (``minimize_scalar(method="bounded")``) step for step, in Python floats, without its
    per-call cost of option checks and result objects (a greedy search runs it once per
    decision). Returns (x, f(x), evaluations)."""
    sqrt_eps = math.sqrt(2.2e-16)  # as scipy
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    fulc = a + golden_mean * (b - a)
    nfc = xf = fulc
    rat = e = 0.0
    fx = f(xf)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)) and num < maxfun:
        golden = True
        if abs(e) > tol1:  # try a parabola through the last three points
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r, e = e, rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 if xm - xf >= 0 else -tol1
            else:
                golden = True
        if golden:
            e = (a - xf) if xf >= xm else (b - xf)
            rat = golden_mean * e
        x = xf + (1.0 if rat >= 0 else -1.0) * max(abs(rat), tol1)
        fu = f(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc == xf or fulc == nfc:
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
    return xf, fx, num


BatchValueFunction = Callable[[IntArray, FloatArray], FloatArray]
"""Values at many states at once: (state indices (n,), actions (n, 1)) -> (n,)."""

_GOLDEN = 0.5 * (3.0 - np.sqrt(5.0))
_SQRT_EPS = np.sqrt(np.finfo(float).eps)


class BatchGreedy(NamedTuple):
    """Greedy actions at many states."""

    actions: FloatArray  # (m, 1)
    values: FloatArray  # (m,)
    calls: int  # batched calls of value_of made


def brent_bounded_batch(
    f: BatchValueFunction, a: FloatArray, b: FloatArray, xatol: float, maxiter: int
) -> tuple[FloatArray, FloatArray, int]:
    """Brent's bounded minimisation (scipy's fminbound, step for step) run on m brackets at
    once: every iteration evaluates all the still-active brackets in one call of f.

    f(indices, x) is the function to MINIMISE at bracket ``indices``; a, b: (m,) brackets.
    Returns (x, f(x), calls).
    """
    a, b = a.astype(float).copy(), b.astype(float).copy()
    m = len(a)
    everyone = np.arange(m)
    xf = a + _GOLDEN * (b - a)
    fx = f(everyone, xf[:, None])
    fulc, nfc, ffulc, fnfc = xf.copy(), xf.copy(), fx.copy(), fx.copy()
    rat, e = np.zeros(m), np.zeros(m)
    calls = 1
    for _ in range(maxiter):
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        active = np.abs(xf - xm) > (tol2 - 0.5 * (b - a))
        if not active.any():
            break
        idx = np.flatnonzero(active)
        x = _brent_step(idx, a, b, xf, fx, fulc, ffulc, nfc, fnfc, rat, e, xm, tol1, tol2)
        fu = f(idx, x[:, None])
        calls += 1
        _brent_accept(idx, x, fu, a, b, xf, fx, fulc, ffulc, nfc, fnfc)
    return xf, fx, calls


def _brent_step(idx, a, b, xf, fx, fulc, ffulc, nfc, fnfc, rat, e, xm, tol1, tol2):
    """The next trial point of each active bracket: parabolic if acceptable, else golden.
    Updates rat and e in place, as fminbound's loop does."""
    a_, b_, x_, fx_, xm_, t1, t2 = a[idx], b[idx], xf[idx], fx[idx], xm[idx], tol1[idx], tol2[idx]
    r = (x_ - nfc[idx]) * (fx_ - ffulc[idx])
    q = (x_ - fulc[idx]) * (fx_ - fnfc[idx])
    p = (x_ - fulc[idx]) * q - (x_ - nfc[idx]) * r
    q = 2.0 * (q - r)
    p = np.where(q > 0, -p, p)
    q = np.abs(q)
    e_old = e[idx].copy()
    try_parabola = np.abs(e_old) > t1
    accept = (
        try_parabola
        & (np.abs(p) < np.abs(0.5 * q * e_old))
        & (p > q * (a_ - x_))
        & (p < q * (b_ - x_))
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        parabolic = np.where(accept, p / np.where(q == 0, 1.0, q), 0.0)
    near_edge = accept & (((x_ + parabolic - a_) < t2) | ((b_ - x_ - parabolic) < t2))
    toward_middle = np.sign(xm_ - x_) + ((xm_ - x_) == 0)
    parabolic = np.where(near_edge, t1 * toward_middle, parabolic)
    golden_e = np.where(x_ >= xm_, a_ - x_, b_ - x_)  # the larger part of the bracket
    new_rat = np.where(accept, parabolic, _GOLDEN * golden_e)
    e[idx] = np.where(accept, rat[idx], golden_e)
    rat[idx] = new_rat
    step_sign = np.sign(new_rat) + (new_rat == 0)
    return x_ + step_sign * np.maximum(np.abs(new_rat), t1)


def _brent_accept(idx, x, fu, a, b, xf, fx, fulc, ffulc, nfc, fnfc):
    """Shrink each active bracket round its best point and keep the last three points."""
    better = fu <= fx[idx]
    x_old, f_old = xf[idx].copy(), fx[idx].copy()
    # Improvement: the bracket side beyond the old best closes in, points shift down.
    a[idx] = np.where(better & (x >= x_old), x_old, np.where(~better & (x < x_old), x, a[idx]))
    b[idx] = np.where(better & (x < x_old), x_old, np.where(~better & (x >= x_old), x, b[idx]))
    second = ~better & ((fu <= fnfc[idx]) | (nfc[idx] == x_old))
    third = (
        ~better & ~second & ((fu <= ffulc[idx]) | (fulc[idx] == x_old) | (fulc[idx] == nfc[idx]))
    )
    shift = better | second
    new_fulc = np.where(shift, nfc[idx], np.where(third, x, fulc[idx]))
    new_ffulc = np.where(shift, fnfc[idx], np.where(third, fu, ffulc[idx]))
    new_nfc = np.where(better, x_old, np.where(second, x, nfc[idx]))
    new_fnfc = np.where(better, f_old, np.where(second, fu, fnfc[idx]))
    fulc[idx], ffulc[idx], nfc[idx], fnfc[idx] = new_fulc, new_ffulc, new_nfc, new_fnfc
    xf[idx] = np.where(better, x, x_old)
    fx[idx] = np.where(better, fu, f_old)


def greedy_actions_batch(
    value_of: BatchValueFunction,
    m: int,
    low: float,
    high: float,
    params: SearchParams = SearchParams(),
) -> BatchGreedy:
    """Algorithm 9 at m states at once (one-dimensional actions): the same samples, the same
    pass of pairwise bisection and the same Brent iterations as greedy_action_1d, each stage
    one batched call of value_of for every state."""
    n = params.initial_samples
    samples = np.linspace(low, high, n)
    states = np.repeat(np.arange(m), n)
    values = value_of(states, np.tile(samples, m)[:, None]).reshape(m, n)
    brackets = [_bisection_plan(samples, values[i], params.bisection_peaks) for i in range(m)]
    mid_states = np.concatenate([np.full(len(mid), i) for i, (mid, _) in enumerate(brackets)])
    mids = np.concatenate([mid for mid, _ in brackets])
    mid_values = value_of(mid_states.astype(np.int64), mids[:, None]) if len(mids) else mids
    best_a, best_v, lo, hi = _brackets_from(samples, values, mid_states, mids, mid_values)
    calls = 2
    searching = hi > lo
    on_bound = np.flatnonzero((best_a >= high) | (best_a <= low))
    if len(on_bound):  # every state whose best lies on a bound gets its probe
        probes = np.array([bound_probe(float(a), low, high, params) for a in best_a[on_bound]])
        probe_values = value_of(on_bound, probes[:, None])
        calls += 1
        better = probe_values > best_v[on_bound]
        searching[on_bound[~better]] = False
        best_a[on_bound[better]], best_v[on_bound[better]] = probes[better], probe_values[better]
    open_ = np.flatnonzero(searching)
    if len(open_):
        x, fx, used = brent_bounded_batch(
            lambda idx, a: -value_of(open_[idx], a),
            lo[open_],
            hi[open_],
            params.tolerance * (high - low),
            params.brent_evaluations,
        )
        calls += used
        improved = -fx > best_v[open_]
        best_a[open_[improved]], best_v[open_[improved]] = x[improved], -fx[improved]
    return BatchGreedy(best_a[:, None], best_v, calls)


def _bisection_plan(samples: FloatArray, values: FloatArray, peaks: int):
    """Midpoints to evaluate for one state (as pairwise_bisection_bracket)."""
    pairs = {
        (min(i, j), max(i, j))
        for i in local_maxima(values, peaks)
        for j in (i - 1, i + 1)
        if 0 <= j < len(samples)
    }
    return np.array([0.5 * (samples[i] + samples[j]) for i, j in sorted(pairs)]), None


def _brackets_from(samples, values, mid_states, mids, mid_values):
    """Per state: the best point seen and the bracket between its neighbours."""
    m = len(values)
    best_a, best_v = np.empty(m), np.empty(m)
    lo, hi = np.empty(m), np.empty(m)
    for i in range(m):
        mine = mid_states == i
        seen_a = np.concatenate([samples, mids[mine]])
        seen_v = np.concatenate([values[i], mid_values[mine]])
        order = np.argsort(seen_a, kind="stable")
        seen_a, seen_v = seen_a[order], seen_v[order]
        best = int(np.argmax(seen_v))
        best_a[i], best_v[i] = seen_a[best], seen_v[best]
        lo[i] = seen_a[max(best - 1, 0)]
        hi[i] = seen_a[min(best + 1, len(seen_a) - 1)]
    return best_a, best_v, lo, hi


Answer = Callable[[FloatArray], FloatArray]
"""An approximator's values at scaled (state, action) queries: (n, inputs) -> (n,)."""


def greedy_at_scaled_state(
    answer: Answer,
    scaled_state: FloatArray,
    action_low: FloatArray,
    action_high: FloatArray,
    action_span: FloatArray,
    params: SearchParams,
    answer_one: Callable[[FloatArray], float] | None = None,
) -> GreedyAction:
    """greedy_action at one state for an approximator over scaled inputs: the search
    proposes raw actions, which are scaled and appended to the state. ``answer_one``, if
    given, answers single queries (d,) with the same value ``answer`` would, more cheaply."""
    ds = len(scaled_state)
    query = np.empty(ds + len(action_low))
    query[:ds] = scaled_state

    def value_of(actions: FloatArray) -> FloatArray:
        scaled_actions = (actions - action_low) / action_span  # (n, action dims)
        if answer_one is not None and len(actions) == 1:
            query[ds:] = scaled_actions[0]
            return np.array([answer_one(query)])
        repeated = np.broadcast_to(scaled_state, (len(actions), len(scaled_state)))
        return answer(np.hstack([repeated, scaled_actions]))

    value_one = None
    if answer_one is not None and len(action_low) == 1:
        low, span = float(action_low[0]), float(action_span[0])

        def value_one(a: float) -> float:
            query[ds] = (a - low) / span
            return answer_one(query)

    return greedy_action(value_of, action_low, action_high, params, value_one)


def greedy_at_scaled_states(
    answer: Answer,
    scaled_states: FloatArray,
    action_low: FloatArray,
    action_high: FloatArray,
    action_span: FloatArray,
    params: SearchParams,
    one_state: Callable[[int], GreedyAction],
) -> BatchGreedy:
    """Greedy actions at many scaled states: greedy_actions_batch for a one-dimensional
    action, else ``one_state(i)`` for each state (as also for a single state)."""
    if len(action_low) != 1 or len(scaled_states) == 1:
        found = [one_state(i) for i in range(len(scaled_states))]
        return BatchGreedy(
            np.array([g.action for g in found]),
            np.array([g.value for g in found]),
            sum(g.evaluations for g in found),
        )

    def value_of(indices: IntArray, actions: FloatArray) -> FloatArray:
        scaled_actions = (actions - action_low[0]) / action_span[0]
        return answer(np.hstack([scaled_states[indices], scaled_actions]))

    low, high = float(action_low[0]), float(action_high[0])
    return greedy_actions_batch(value_of, len(scaled_states), low, high, params)
