"""The reverse experience cache's lambda-returns (JaqlParams.trace_decay), against hand sums."""

from __future__ import annotations

import numpy as np
import pytest

from learner.hedger import Hedger, HedgerParams, Update
from learner.jaql import Experience, JaqlAgent, JaqlParams

GAMMA = 0.5
Q_NEXT = 1.0  # every next state's best value, in the recording value function below


class RecordingValueFunction:
    """max Q(s', a') = Q_NEXT everywhere; records every backup it is asked for."""

    def __init__(self) -> None:
        self.calls: list[dict[str, object]] = []

    def update(
        self, state, action, reward, next_state, terminal, next_return=None, trace_decay=0.0
    ):
        q_next = 0.0 if terminal else Q_NEXT
        if terminal or next_return is None:  # by hand, not through the code under test
            target = reward + GAMMA * q_next
        else:
            target = reward + GAMMA * ((1 - trace_decay) * Q_NEXT + trace_decay * next_return)
        self.calls.append({"t": int(state[0]), "next_return": next_return, "target": target})
        return Update(0.0, 0.0, q_next, target)

    def observe_reward(self, reward: float) -> None:
        pass


def agent_with(trace_decay: float) -> tuple[JaqlAgent, RecordingValueFunction]:
    values = RecordingValueFunction()
    params = JaqlParams(trace_decay=trace_decay)
    return JaqlAgent(values, [-1.0], [1.0], np.random.default_rng(0), params), values


def run_episode(agent: JaqlAgent, rewards: list[float], terminal_at_end: bool) -> None:
    """Steps t = 0, 1, ... with observation [t]; the last one terminates if asked."""
    for t, reward in enumerate(rewards):
        last = t == len(rewards) - 1
        step = Experience(
            np.array([t]), np.zeros(1), reward, np.array([t + 1]), last and terminal_at_end
        )
        agent.observe(step)
    agent.end_episode()


def test_a_goal_reward_travels_back_as_a_lambda_return():
    agent, values = agent_with(trace_decay=0.5)
    run_episode(agent, [0.0, 0.0, 0.0, 2.0], terminal_at_end=True)
    # By hand, last-first: G3 = 2 (terminal); G_t = 0 + 0.5 (0.5 * 1 + 0.5 * G_{t+1}).
    assert [c["t"] for c in values.calls] == [3, 2, 1, 0]
    assert [c["target"] for c in values.calls] == pytest.approx([2.0, 0.75, 0.4375, 0.359375])
    assert [c["next_return"] for c in values.calls] == [None, 2.0, 0.75, 0.4375]


def test_a_chain_stops_where_the_cache_was_released():
    agent, values = agent_with(trace_decay=0.5)
    run_episode(
        agent, [0.0, 1.0, 0.0, 0.0], terminal_at_end=False
    )  # released at t = 1, then at the end
    assert [c["t"] for c in values.calls] == [1, 0, 3, 2]
    # t = 1 was backed up before t = 2 existed: one step, as is t = 3 (its successor unseen).
    assert [c["next_return"] is None for c in values.calls] == [True, False, True, False]
    assert values.calls[1]["target"] == pytest.approx(0.5 * (0.5 * 1 + 0.5 * (1 + 0.5)))


def test_without_a_trace_every_backup_is_the_dissertations_one_step():
    agent, values = agent_with(trace_decay=0.0)
    run_episode(agent, [0.0, 0.0, 2.0], terminal_at_end=True)
    assert all(c["next_return"] is None for c in values.calls)
    assert [c["target"] for c in values.calls] == pytest.approx([2.0, 0.5, 0.5])


def test_a_lambda_of_one_backs_up_the_discounted_return():
    agent, values = agent_with(trace_decay=1.0)
    run_episode(agent, [0.0, 0.0, -4.0], terminal_at_end=True)
    assert [c["target"] for c in values.calls] == pytest.approx([-4.0, -2.0, -1.0])


def test_a_reward_at_every_step_leaves_nothing_to_chain():
    """5.5.2 releases the stack at every non-zero reward: with dense rewards (line-car) each
    step is its own stack, and the lambda-return is the one-step target."""
    agent, values = agent_with(trace_decay=1.0)
    run_episode(agent, [-1.0, -1.0, -1.0], terminal_at_end=True)
    assert [c["t"] for c in values.calls] == [0, 1, 2]
    assert [c["target"] for c in values.calls] == pytest.approx([-0.5, -0.5, -1.0])


def test_hedger_mixes_its_own_max_with_the_successors_target():
    hedger = Hedger([0.0], [1.0], [-1.0], [1.0], HedgerParams(k=4, gamma=0.9))
    rng = np.random.default_rng(4)
    for _ in range(40):
        s = rng.random(1)
        hedger.update(s, rng.uniform(-1, 1, 1), float(rng.normal()), np.clip(s + 0.05, 0, 1), False)
    found = hedger.update([0.5], [0.2], 0.3, [0.55], False, next_return=-2.0, trace_decay=0.25)
    assert found.target == pytest.approx(0.3 + 0.9 * (0.75 * found.q_next - 0.25 * 2.0))
    assert found.q_new == pytest.approx(found.q_old + 0.2 * (found.target - found.q_old))


@pytest.mark.parametrize(
    ("settings", "words"),
    [
        ({"trace_decay": 1.5}, "trace_decay must be in [0, 1], got 1.5"),
        ({"trace_decay": float("nan")}, "trace_decay must be in [0, 1]"),
        ({"trace_decay": 0.9, "reverse_cache": False}, "turn reverse_cache on"),
    ],
)
def test_bad_trace_settings_are_refused_with_the_fix(settings, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        JaqlParams(**settings)


def test_turning_the_trace_off_and_on_midway_never_chains_to_a_stale_target():
    agent, values = agent_with(trace_decay=0.5)
    for t, reward in enumerate([0.0, 0.0, 0.0, 2.0]):
        agent.queue(Experience(np.array([t]), np.zeros(1), reward, np.array([t + 1]), t == 3))
    agent.work(deadline=0.0)  # one backup: t = 3, target 2
    agent.params = JaqlParams(trace_decay=0.0)
    agent.work(deadline=0.0)  # t = 2, one step: 0 + 0.5 * 1
    agent.params = JaqlParams(trace_decay=0.5)
    agent.work()
    # t = 1 follows t = 2, but t = 2's target was not kept (the old 2 from t = 3 would be
    # stale): one step, 0 + 0.5 * 1; then t = 0 chains to it again
    assert [c["next_return"] for c in values.calls] == [None, None, None, 0.5]
    assert values.calls[3]["target"] == pytest.approx(0.5 * (0.5 * 1 + 0.5 * 0.5))
