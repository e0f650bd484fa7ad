"""Held exploration (JaqlParams.explore_hold): bursts of one Gaussian push, by hand."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from learner.action_search import BatchGreedy
from learner.experiments import mountain_car
from learner.hedger import Prediction, Source
from learner.jaql import Actor, Experience, JaqlAgent, JaqlParams

GREEDY = 0.1  # the greedy action everywhere, in the value function below


class KnowsOneAction:
    """Greedy action GREEDY everywhere, always a confident (LWR) prediction."""

    def greedy_many(self, states):
        n = len(states)
        return BatchGreedy(np.full((n, 1), GREEDY), np.zeros(n), calls=1)

    def predict(self, states, actions):
        n = len(states)
        return Prediction(np.zeros(n), np.full(n, Source.LWR), np.zeros(n, dtype=np.int64))


def agent(epsilon: float, hold: int, seed: int = 0) -> JaqlAgent:
    params = JaqlParams(epsilon=epsilon, sigma=0.5, explore_hold=hold)
    return JaqlAgent(KnowsOneAction(), [-1.0], [1.0], np.random.default_rng(seed), params)


def by_hand(epsilon: float, hold: int, steps: int, seed: int = 0) -> list[float | None]:
    """The noise each step should carry (None: greedy), drawing from the generator as the
    rule says: a burst starts with probability epsilon / (hold (1 - epsilon) + epsilon) and
    lasts hold steps."""
    rng, found, left, noise = np.random.default_rng(seed), [], 0, 0.0
    for _ in range(steps):
        if left == 0 and rng.random() < epsilon / (hold * (1 - epsilon) + epsilon):
            noise, left = float(rng.normal(0.0, 0.5, size=(1,))[0]), hold
        found.append(noise if left else None)
        left = max(left - 1, 0)
    return found


def decisions(learner: JaqlAgent, steps: int) -> list[tuple[float, Actor]]:
    return [
        (float(d.action[0]), d.actor) for d in (learner.decide(np.zeros(2)) for _ in range(steps))
    ]


@pytest.mark.parametrize(("epsilon", "hold"), [(0.3, 1), (0.3, 5), (1.0, 3)])
def test_each_step_carries_the_bursts_noise(epsilon, hold):
    expected = by_hand(epsilon, hold, 200)
    for (action, actor), noise in zip(decisions(agent(epsilon, hold), 200), expected, strict=True):
        if noise is None:
            assert (action, actor) == (GREEDY, Actor.LEARNER)
        else:
            assert actor == Actor.EXPLORATION
            assert action == pytest.approx(np.clip(GREEDY + noise, -1.0, 1.0))


def test_without_a_hold_it_is_the_dissertations_fresh_draw_at_each_exploratory_step():
    rng = np.random.default_rng(7)
    expected = []
    for _ in range(300):  # the rule before explore_hold existed, written out
        if rng.random() < 0.2:
            expected.append(float(np.clip(GREEDY + rng.normal(0.0, 0.5, size=(1,))[0], -1, 1)))
        else:
            expected.append(GREEDY)
    found = [action for action, _ in decisions(agent(0.2, 1, seed=7), 300)]
    assert found == pytest.approx(expected)


def test_a_burst_holds_one_push_for_its_steps():
    found = decisions(agent(1.0, 4), 12)  # epsilon 1: a new burst as soon as one ends
    pushes = [action for action, _ in found]
    assert all(actor == Actor.EXPLORATION for _, actor in found)
    for burst in range(3):
        assert len(set(pushes[4 * burst : 4 * burst + 4])) == 1
    assert len(set(pushes)) == 3


@pytest.mark.parametrize("hold", [1, 5, 20])
def test_epsilon_stays_the_share_of_exploring_steps(hold):
    epsilon, steps = 0.3, 40_000
    found = decisions(agent(epsilon, hold), steps)
    exploring = np.array([actor == Actor.EXPLORATION for _, actor in found])
    # Bursts make the steps correlated: 40,000 / (hold / 0.3) bursts, each carrying hold
    # steps; four standard deviations of the share of a renewal process of that many.
    bursts = steps * epsilon / hold
    slack = 4 * hold * np.sqrt(bursts) / steps
    assert exploring.mean() == pytest.approx(epsilon, abs=slack)
    starts = np.flatnonzero(np.diff(exploring.astype(int)) == 1) + 1
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, exploring.astype(int), 0])))[::2]
    assert np.all(runs % hold == 0)  # exploring stretches are whole bursts back to back
    assert len(starts) > 0


def test_an_episode_end_stops_a_burst():
    learner = agent(1.0, 50)
    first = decisions(learner, 3)
    learner.queue(Experience(np.zeros(2), np.zeros(1), 0.0, np.zeros(2), False))
    learner.queue_episode_end()  # what end_episode() does before its backups
    assert learner.hold_left == 0
    after = decisions(learner, 1)
    assert len({action for action, _ in first}) == 1
    assert after[0][0] != first[0][0]  # a fresh burst, not the old push carried over


@pytest.mark.parametrize("hold", [0, -2, 2.5, True, "5"])
def test_a_bad_hold_is_refused_with_the_fix(hold):
    with pytest.raises(ValueError, match=r"explore_hold must be a whole number.*explore_hold=5"):
        JaqlParams(explore_hold=hold)


def test_the_mountain_car_bench_takes_the_hold(capsys):
    parser = argparse.ArgumentParser()
    mountain_car.add_arguments(parser)
    args = parser.parse_args(["--runs", "1", "--seeds", "1", "--workers", "1"])
    args.explore_hold = 3
    assert mountain_car.run(args)["config"]["explore_hold"] == 3
    assert "exploration held 3 step(s)" in capsys.readouterr().out
    args.explore_hold = 0
    with pytest.raises(ValueError, match="--explore-hold 5"):
        mountain_car.run(args)
