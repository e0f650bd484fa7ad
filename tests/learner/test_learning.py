"""Each learner learns an easy task through JAQL (chapter 5): a short walk to a goal."""

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from learner.baselines.cmac import Cmac, CmacParams
from learner.baselines.lwa import LocallyWeightedAverage, LwaParams
from learner.baselines.tabular import TabularParams, TabularQ
from learner.experiments.runner import evaluate_greedy, run_learning_episode
from learner.hedger import Hedger, HedgerParams
from learner.jaql import JaqlAgent, JaqlParams, Phase


class Walk(gym.Env):
    """x in [0, 1], x' = x + 0.1 a; reward 1 and the end on reaching x >= 0.95."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        self.x = 0.0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float((options or {}).get("x", self.np_random.uniform(0.0, 0.6)))
        return np.array([self.x]), {}

    def step(self, action):
        self.x = float(np.clip(self.x + 0.1 * float(np.clip(action[0], -1, 1)), 0.0, 1.0))
        done = self.x >= 0.95
        return np.array([self.x]), float(done), done, False, {"reached_goal": done}


def dithering_walker(rng):
    """A poor demonstrator: right 60 % of the time, otherwise a random push."""
    return lambda obs: np.array([1.0 if rng.random() < 0.6 else rng.uniform(-1, 1)])


LEARNERS = {
    "hedger": lambda: Hedger([0.0], [1.0], [-1.0], [1.0], HedgerParams(k=6, gamma=0.9)),
    # Mountain-car's hedger-shift: neighbours by state, the shift smoothing.
    "hedger-shift": lambda: Hedger(
        [0.0],
        [1.0],
        [-1.0],
        [1.0],
        HedgerParams(k=6, gamma=0.9, input_weights=(1.0, 0.1), smoothing_shift=True),
    ),
    "lwa": lambda: LocallyWeightedAverage([0.0], [1.0], [-1.0], [1.0], LwaParams(gamma=0.9)),
    "cmac": lambda: Cmac([0.0], [1.0], [-1.0], [1.0], CmacParams(gamma=0.9)),
    "tabular": lambda: TabularQ([0.0], [1.0], [-1.0], [1.0], TabularParams(gamma=0.9)),
}


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_learner_walks_to_the_goal_faster_than_its_demonstrator(name):
    rng = np.random.default_rng(0)
    env = Walk()
    env.reset(seed=0)
    value_function = LEARNERS[name]()
    agent = JaqlAgent(value_function, [-1.0], [1.0], rng, JaqlParams(epsilon=0.1, sigma=0.2))
    demonstrator = dithering_walker(np.random.default_rng(1))
    demo_steps = [
        run_learning_episode(env, agent, Phase.ONE, 60, demonstrator, {"x": 0.0}).steps
        for _ in range(15)
    ]
    for _ in range(15):
        run_learning_episode(env, agent, Phase.TWO, 60)
    found = evaluate_greedy(Walk, value_function, [{"x": 0.0}, {"x": 0.3}], 60)
    assert found.result.success.all()
    # From 0 the best walk takes 10 steps; the demonstrator needed clearly more. Within 50 %.
    assert found.result.steps[0] < np.mean(demo_steps)
    assert found.result.steps[0] <= 15


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"epsilon": float("nan")}, "epsilon must be in \\[0, 1\\], got nan"),
        ({"epsilon": 1.01}, "epsilon must be in \\[0, 1\\], got 1.01"),
        ({"sigma": -0.5}, "sigma must be a number >= 0 \\(action units\\), got -0.5"),
        # NaN noise would make every exploratory action NaN, refused only later by the world
        ({"sigma": float("nan")}, "sigma must be a number >= 0 \\(action units\\), got nan"),
    ],
)
def test_bad_exploration_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        JaqlParams(**settings)
