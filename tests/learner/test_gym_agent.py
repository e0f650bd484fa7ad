"""JAQL on Gymnasium's own environments and from recorded transitions (chapter 5)."""

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from learner.experiments.runner import run_learning_episode
from learner.gym_agent import (
    Transitions,
    episode_returns,
    greedy_policy,
    hedger_for_env,
    learn_from_transitions,
    load_transitions,
    make_agent,
    record_transitions,
    save_transitions,
)
from learner.hedger import HedgerParams
from learner.jaql import Actor, JaqlParams, Phase

# ---- hand-written controllers -------------------------------------------------------------
MOUNTAIN_CAR_COAST_BACK = -0.4  # [position] coast while rolling back down right of this
MOUNTAIN_CAR_COAST_UP = 0.05  # [position] coast up to the goal (at 0.45) from right of this


def pump_mountain_car(observation):
    """Push the way the car moves (energy pumping), but coast while it rolls back down the
    right-hand slope and on the last stretch to the goal: coasting costs nothing (reward 0),
    so the reverse cache stacks those steps, and the goal's reward is backed up through them."""
    position, velocity = observation
    rolling_back = velocity < 0 and position > MOUNTAIN_CAR_COAST_BACK
    arriving = velocity > 0 and position > MOUNTAIN_CAR_COAST_UP
    if rolling_back or arriving:
        return np.array([0.0])
    return np.array([1.0 if velocity >= 0 else -1.0])


PENDULUM_MAX_TORQUE = 2.0
PENDULUM_CATCH_COS = 0.85  # PD control once cos(theta) exceeds this (within ~32 degrees)
PENDULUM_KP, PENDULUM_KD = 10.0, 2.0  # PD gains [torque/rad], [torque/(rad/s)]
PENDULUM_GRAVITY_TERM = 15.0  # 3 g / (2 l): theta'' = 15 sin(theta) + 3 u (Gymnasium's)
PENDULUM_WORST_REWARD = -(np.pi**2 + 0.1 * 8.0**2 + 0.001 * 2.0**2)  # Gymnasium's r_min


def swing_up_pendulum(observation):
    """Energy pumping far from upright, PD control near it. The energy
    E = w^2 / 2 + 15 (cos theta - 1) is 0 at rest upright, and dE/dt = 3 u w: push with the
    swing while E < 0, against it while E > 0."""
    cos_theta, sin_theta, speed = (float(v) for v in observation)
    theta = np.arctan2(sin_theta, cos_theta)
    if cos_theta > PENDULUM_CATCH_COS:
        torque = -(PENDULUM_KP * theta + PENDULUM_KD * speed)
    else:
        energy = 0.5 * speed**2 + PENDULUM_GRAVITY_TERM * (cos_theta - 1.0)
        swing = 1.0 if speed >= 0 else -1.0
        torque = PENDULUM_MAX_TORQUE * swing * (1.0 if energy < 0 else -1.0)
    return np.array([np.clip(torque, -PENDULUM_MAX_TORQUE, PENDULUM_MAX_TORQUE)])


def with_noise(policy, rng, sigma):
    """The policy with Gaussian noise of std sigma [action units] on every action."""
    return lambda observation: policy(observation) + rng.normal(0.0, sigma, size=1)


def uniform_actions(env, rng):
    low, high = env.action_space.low, env.action_space.high
    return lambda observation: rng.uniform(low, high)


def episode_starts(transitions):
    """The first observation of every recorded episode."""
    firsts = np.concatenate([[0], np.flatnonzero(transitions.episode_ends)[:-1] + 1])
    return transitions.observations[firsts]


# ---- HEDGER from the spaces ---------------------------------------------------------------
@pytest.mark.parametrize("env_id", ["MountainCarContinuous-v0", "Pendulum-v1"])
def test_hedger_bounds_are_the_spaces_bounds(env_id):
    env = gym.make(env_id)
    hedger = hedger_for_env(env)
    np.testing.assert_array_equal(hedger.state_low, env.observation_space.low)
    np.testing.assert_array_equal(hedger.state_high, env.observation_space.high)
    np.testing.assert_array_equal(hedger.action_low, env.action_space.low)
    np.testing.assert_array_equal(hedger.action_high, env.action_space.high)
    assert hedger.params.horizon == env.spec.max_episode_steps  # 999 and 200
    assert hedger.params.reward_bounds is None  # Gymnasium 1.x declares no reward range


class SpacesEnv(gym.Env):
    """Nothing but the given spaces (and a declared reward range, if any)."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, observation_space, action_space, reward_range=None):
        self.observation_space, self.action_space = observation_space, action_space
        if reward_range is not None:
            self.reward_range = reward_range

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def test_a_declared_reward_range_becomes_hedgers_reward_bounds():
    env = SpacesEnv(spaces.Box(0.0, 1.0, (2,)), spaces.Box(-1.0, 1.0, (1,)), (-1.0, 0.5))
    assert hedger_for_env(env).params.reward_bounds == (-1.0, 0.5)
    unbounded = SpacesEnv(env.observation_space, env.action_space, (-np.inf, np.inf))
    assert hedger_for_env(unbounded).params.reward_bounds is None


def test_k_grows_with_the_inputs():
    env = SpacesEnv(spaces.Box(0.0, 1.0, (9,)), spaces.Box(-1.0, 1.0, (2,)))
    assert hedger_for_env(env).params.k == 9 + 2 + 2  # HEDGER's least k for 11 inputs


# ---- acting and learning on Gymnasium's own environments ----------------------------------
@pytest.mark.parametrize(
    ("env_id", "demonstrator"),
    [("MountainCarContinuous-v0", pump_mountain_car), ("Pendulum-v1", swing_up_pendulum)],
)
def test_agent_acts_inside_the_action_box_and_stores_one_point_per_experience(env_id, demonstrator):
    env = gym.make(env_id)
    env.reset(seed=0)
    # Noise of twice the action range: unclipped, most exploratory actions would leave the box.
    params = JaqlParams(epsilon=0.5, sigma=2 * float(env.action_space.high[0]))
    agent = make_agent(env, np.random.default_rng(0), params)
    fed, actors = [], []

    def on_step(experience, actor):
        fed.append(experience)
        actors.append(actor)

    for _ in range(3):
        run_learning_episode(env, agent, Phase.ONE, 40, demonstrator, on_step=on_step)
    demonstrated = len(fed)
    run_learning_episode(env, agent, Phase.TWO, 30, on_step=on_step)

    low, high = env.action_space.low, env.action_space.high
    for experience in fed:
        assert experience.action.shape == env.action_space.shape
        assert np.all(low <= experience.action) and np.all(experience.action <= high)
        assert env.action_space.contains(experience.action.astype(env.action_space.dtype))
    phase_two = set(actors[demonstrated:])
    assert phase_two <= {Actor.LEARNER, Actor.EXPLORATION}  # no supplied policy to fall back on
    assert Actor.EXPLORATION in phase_two  # the clipped noisy actions were among those checked
    assert len(agent.value_function) == len(fed) == agent.backups == 3 * 40 + 30


EVALUATION_STEPS = 100  # [steps] per greedy or random run
EVALUATION_STARTS = 6
NEAR_UPRIGHT = {"x_init": 0.3, "y_init": 0.3}  # starts within 0.3 rad and 0.3 rad/s of upright
DEMONSTRATIONS, DEMONSTRATION_STEPS = 40, 20
DEMONSTRATION_NOISE = 0.7  # [torque] std of the noise on the controller's actions


# Learning from a log, with Pendulum's rewards all <= 0: a "don't know" answer must be
# pessimistic. HEDGER's default of 0 is the best value Pendulum allows (and LWA's average
# barely depends on the action), so the greedy search seeks out unknown actions: with
# HEDGER's defaults the greedy policy cost 98-172 % of random actions' (seeds 0-3) and never
# kept the pendulum up. Pessimism alone (alpha 0.2, smoothing on) gave 0.1-93 % over seeds
# 0-15; deterministic dynamics allow full backups (alpha 1), and without smoothing (which at
# alpha 1 would overwrite the neighbours' values) 0.1-64 %.
PESSIMISTIC = HedgerParams(
    alpha=1.0,
    smoothing=False,
    use_lwa=False,
    default_q=PENDULUM_WORST_REWARD,
    reward_bounds=(PENDULUM_WORST_REWARD, 0.0),
    horizon=EVALUATION_STEPS,
)


def pendulum_greedy_and_random_returns(seed, params=PESSIMISTIC):
    """Returns of the greedy policy learned from the controller's recorded runs, and of
    uniformly random actions, from the same starts, shapes (EVALUATION_STARTS,)."""
    # The controller's runs, with noise on its actions: without it every visited state holds
    # one action and the greedy search has nothing to compare it with; the noise also shows
    # the controller recovering from states a slightly wrong action leads to. Many short runs
    # from many starts cover the starts the evaluation uses.
    recorder = gym.make("Pendulum-v1", max_episode_steps=DEMONSTRATION_STEPS)
    noisy = with_noise(swing_up_pendulum, np.random.default_rng(seed + 1), DEMONSTRATION_NOISE)
    demonstrations = record_transitions(
        recorder, noisy, DEMONSTRATIONS, seed=seed, options=NEAR_UPRIGHT
    )

    def evaluator():
        return gym.make("Pendulum-v1", max_episode_steps=EVALUATION_STEPS)

    agent = make_agent(evaluator(), np.random.default_rng(seed), hedger_params=params)
    assert learn_from_transitions(agent, demonstrations) == demonstrations.steps
    assert len(agent.value_function) == demonstrations.steps == DEMONSTRATIONS * DEMONSTRATION_STEPS

    def run(policy):
        return record_transitions(
            evaluator(), policy, EVALUATION_STARTS, seed=seed + 100, options=NEAR_UPRIGHT
        )

    greedy = run(greedy_policy(agent))
    random = run(uniform_actions(evaluator(), np.random.default_rng(seed + 200)))
    np.testing.assert_array_equal(episode_starts(greedy), episode_starts(random))
    return episode_returns(greedy), episode_returns(random)


GREEDY_COST_SHARE = 0.75  # the greedy policy's total cost is below this share of random's
BALANCED_RETURN = -20.0  # [reward over EVALUATION_STEPS] a run above this kept the pendulum up
BALANCED_STARTS = 4  # of EVALUATION_STARTS


def test_pendulum_greedy_policy_learned_from_a_controllers_recorded_runs_beats_random_actions():
    greedy, random = pendulum_greedy_and_random_returns(seed=0)
    # Seeds 0-15: the greedy policy's cost was 0.1-64 % of random actions' (median about
    # 30 %); it kept the pendulum up from 4 to 6 of the 6 starts, random actions from none.
    assert greedy.sum() > GREEDY_COST_SHARE * random.sum()
    assert np.sum(greedy > BALANCED_RETURN) >= BALANCED_STARTS
    assert np.sum(random > BALANCED_RETURN) == 0


# ---- learning from a log with no environment ----------------------------------------------
def transitions_of(experiences, ends):
    """Transitions from the experiences a live run learned from and its episode ends."""
    episode_ends = np.zeros(len(experiences), dtype=bool)
    episode_ends[ends] = True
    return Transitions(
        np.array([e.observation for e in experiences], dtype=float),
        np.array([e.action for e in experiences], dtype=float),
        np.array([e.reward for e in experiences]),
        np.array([e.next_observation for e in experiences], dtype=float),
        np.array([e.terminal for e in experiences], dtype=bool),
        episode_ends,
    )


MOUNTAIN_CAR_STEPS = 55  # [steps] an episode this long ends while the car coasts (reward 0)
MOUNTAIN_CAR_GOAL_STEPS = 130  # [steps] enough to reach the goal (about 115 from these starts)


def test_value_function_from_a_saved_log_predicts_bitwise_as_one_learned_live(tmp_path):
    env = gym.make("MountainCarContinuous-v0")
    env.reset(seed=3)
    live = make_agent(env, np.random.default_rng(0))
    experiences, stacked = [], []  # stacked: experiences on the reverse cache after each step

    def on_step(experience, actor):
        experiences.append(experience)
        stacked.append(len(live.cache))

    ends = []
    for steps in (MOUNTAIN_CAR_STEPS, MOUNTAIN_CAR_GOAL_STEPS, MOUNTAIN_CAR_STEPS):
        run_learning_episode(env, live, Phase.ONE, steps, pump_mountain_car, on_step=on_step)
        ends.append(len(experiences) - 1)
    path = tmp_path / "mountain-car.npz"
    save_transitions(path, transitions_of(experiences, ends))
    loaded = load_transitions(path)
    # The log exercises the reverse cache: stretches of reward 0 were stacked, the goal's
    # reward released one, and the short episodes ended with experiences on the stack.
    assert loaded.terminated.tolist().count(True) == 1 and loaded.rewards.max() > 0
    assert max(stacked) > 1 and stacked[ends[0]] > 0 and stacked[ends[2]] > 0
    assert loaded.steps == ends[2] + 1 < 2 * MOUNTAIN_CAR_STEPS + MOUNTAIN_CAR_GOAL_STEPS

    offline = make_agent(gym.make("MountainCarContinuous-v0"), np.random.default_rng(0))
    assert learn_from_transitions(offline, loaded) == loaded.steps

    x, v, a = np.meshgrid(
        np.linspace(-1.2, 0.6, 13), np.linspace(-0.07, 0.07, 9), np.linspace(-1.0, 1.0, 7)
    )
    states, actions = np.column_stack([x.ravel(), v.ravel()]), a.reshape(-1, 1)
    expected = live.value_function.predict(states, actions)
    found = offline.value_function.predict(states, actions)
    np.testing.assert_array_equal(found.values, expected.values)
    np.testing.assert_array_equal(found.source, expected.source)
    assert np.any(expected.source == 0)  # some predictions on the grid are confident
    np.testing.assert_array_equal(
        offline.value_function.greedy_many(states[:20]).actions,
        live.value_function.greedy_many(states[:20]).actions,
    )
    # The same points with the same values, stored in the same order: the same backups.
    n = loaded.steps
    np.testing.assert_array_equal(offline.value_function.values[:n], live.value_function.values[:n])
    np.testing.assert_array_equal(
        offline.value_function.tree.points, live.value_function.tree.points
    )


def test_the_log_without_its_episode_ends_learns_something_else(tmp_path):
    """The episode ends in a log change what is learned (the cache is flushed there): the
    bitwise test above would catch a learner that ignored them."""
    recorder = gym.make("MountainCarContinuous-v0")
    log = record_transitions(recorder, pump_mountain_car, 3, MOUNTAIN_CAR_STEPS, seed=3)
    ends_ignored = log._replace(episode_ends=np.zeros(log.steps, dtype=bool))
    agents = [make_agent(recorder, np.random.default_rng(0)) for _ in range(2)]
    learn_from_transitions(agents[0], log)
    learn_from_transitions(agents[1], ends_ignored)
    first, second = (agent.value_function for agent in agents)
    assert len(first) == len(second) == log.steps
    # The stored values differ: the backups came in another order.
    assert not np.array_equal(first.values[: log.steps], second.values[: log.steps])


def test_recorded_transitions_are_the_steps_a_live_episode_learns_from():
    live_env, recorder = gym.make("MountainCarContinuous-v0"), gym.make("MountainCarContinuous-v0")
    live_env.reset(seed=5)
    recorder.reset(seed=5)  # the runner resets without a seed: the same start sequence
    agent = make_agent(live_env, np.random.default_rng(0))
    experiences, ends, totals = [], [], []
    for steps in (30, 120):  # the second run reaches the goal (terminated) before its cap
        result = run_learning_episode(
            live_env,
            agent,
            Phase.ONE,
            steps,
            pump_mountain_car,
            on_step=lambda experience, actor: experiences.append(experience),
        )
        ends.append(len(experiences) - 1)
        totals.append(result.total_reward)
    recorded = [
        record_transitions(recorder, pump_mountain_car, 1, max_steps=steps) for steps in (30, 120)
    ]
    expected = transitions_of(experiences, ends)
    assert expected.terminated[-1] and expected.steps < 30 + 120
    for name in Transitions._fields:
        joined = np.concatenate([getattr(r, name) for r in recorded])
        np.testing.assert_array_equal(joined, getattr(expected, name), err_msg=name)
    found = np.concatenate([episode_returns(r) for r in recorded])
    np.testing.assert_allclose(found, totals, rtol=1e-12)


def test_episode_returns_sum_each_episode():
    rewards = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    ends = np.array([False, True, False, False, True])
    t = Transitions(
        np.zeros((5, 1)), np.zeros((5, 1)), rewards, np.zeros((5, 1)), ends.copy(), ends
    )
    np.testing.assert_array_equal(episode_returns(t), [3.0, 28.0])
    unfinished = t._replace(episode_ends=np.array([False, True, False, False, False]))
    unfinished = unfinished._replace(terminated=unfinished.episode_ends)
    np.testing.assert_array_equal(episode_returns(unfinished), [3.0, 28.0])


# ---- bad input ----------------------------------------------------------------------------
ACTIONS = spaces.Box(-1.0, 1.0, (1,))


def test_infinite_observation_bounds_name_the_dimension_and_the_fix():
    observations = spaces.Box(np.array([0.0, -np.inf]), np.array([1.0, np.inf]), dtype=np.float64)
    env = SpacesEnv(observations, ACTIONS)
    with pytest.raises(ValueError, match=r"observation dimension 1 .*observation_bounds"):
        hedger_for_env(env)
    hedger = hedger_for_env(env, observation_bounds=([0.0, -5.0], [1.0, 5.0]))
    np.testing.assert_array_equal(hedger.state_high, [1.0, 5.0])
    with pytest.raises(ValueError, match="observation_bounds must be two vectors of 2"):
        hedger_for_env(env, observation_bounds=([0.0], [1.0]))
    with pytest.raises(ValueError, match="observation_bounds dimension 1"):
        hedger_for_env(env, observation_bounds=([0.0, -np.inf], [1.0, 5.0]))


def test_cartpole_names_its_infinite_velocity_then_its_discrete_actions():
    env = gym.make("CartPole-v1")  # velocities unbounded, actions Discrete(2)
    with pytest.raises(ValueError, match="observation dimension 1 has infinite bounds"):
        make_agent(env, np.random.default_rng(0))
    bounds = ([-4.8, -10.0, -0.42, -10.0], [4.8, 10.0, 0.42, 10.0])
    with pytest.raises(ValueError, match=r"action space must be .*Box, got Discrete"):
        make_agent(env, np.random.default_rng(0), observation_bounds=bounds)


def test_discrete_and_image_spaces_are_named():
    with pytest.raises(ValueError, match=r"observation space must be .*Box, got Discrete"):
        hedger_for_env(SpacesEnv(spaces.Discrete(5), ACTIONS))
    with pytest.raises(ValueError, match=r"one-dimensional Box, got shape \(8, 8\)"):
        hedger_for_env(SpacesEnv(spaces.Box(0.0, 1.0, (8, 8)), ACTIONS))
    unbounded_actions = spaces.Box(-np.inf, np.inf, (1,))
    with pytest.raises(ValueError, match="action dimension 0 has infinite bounds"):
        hedger_for_env(SpacesEnv(spaces.Box(0.0, 1.0, (2,)), unbounded_actions))


def small_log(n=4):
    """n one-step episodes in a 2-D observation, 1-D action world."""
    rng = np.random.default_rng(0)
    ends = np.ones(n, dtype=bool)
    return Transitions(
        rng.uniform(0, 1, (n, 2)),
        rng.uniform(-1, 1, (n, 1)),
        rng.uniform(-1, 0, n),
        rng.uniform(0, 1, (n, 2)),
        np.zeros(n, dtype=bool),
        ends,
    )


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actions", np.zeros(4), "actions must be 2-D"),
        ("actions", np.zeros((3, 1)), "actions has 3 rows but observations has 4"),
        ("observations", np.zeros((4, 2, 1)), "observations must be 2-D"),
        ("next_observations", np.zeros((4, 3)), "next_observations has 3 columns"),
        ("rewards", np.zeros((4, 1)), r"rewards must have shape \(4,\)"),
        ("rewards", np.array([0.0, np.nan, 0.0, 0.0]), "rewards holds NaN or infinity at row 1"),
        ("observations", np.array([[0, 0], [0, 0], [0, np.inf], [0, 0]]), "observations holds"),
        ("terminated", np.array([0, 2, 0, 0]), "terminated must hold booleans"),
        ("episode_ends", np.ones(5, dtype=bool), r"episode_ends must have shape \(4,\)"),
        ("rewards", np.array(["a", "b", "c", "d"]), "rewards must be an array of numbers"),
    ],
)
def test_bad_transitions_name_the_field(field, value, message, tmp_path):
    bad = small_log()._replace(**{field: value})
    with pytest.raises(ValueError, match=message):
        save_transitions(tmp_path / "bad.npz", bad)
    agent = make_agent(SpacesEnv(spaces.Box(0.0, 1.0, (2,)), ACTIONS), np.random.default_rng(0))
    with pytest.raises(ValueError, match=message):
        learn_from_transitions(agent, bad)
    assert len(agent.value_function) == 0  # nothing learned from a rejected log


def test_a_terminated_step_must_end_its_episode():
    log = small_log()._replace(episode_ends=np.array([True, False, True, True]))
    log = log._replace(terminated=np.array([False, True, False, False]))
    agent = make_agent(SpacesEnv(spaces.Box(0.0, 1.0, (2,)), ACTIONS), np.random.default_rng(0))
    with pytest.raises(ValueError, match="episode_ends is False at row 1 where terminated"):
        learn_from_transitions(agent, log)


def test_transitions_must_fit_the_agent():
    agent = make_agent(SpacesEnv(spaces.Box(0.0, 1.0, (3,)), ACTIONS), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"observations has 2 columns but .* takes 3"):
        learn_from_transitions(agent, small_log())
    agent = make_agent(SpacesEnv(spaces.Box(0.0, 1.0, (2,)), ACTIONS), np.random.default_rng(0))
    outside = small_log()._replace(actions=np.array([[0.0], [1.5], [0.0], [0.0]]))
    with pytest.raises(ValueError, match=r"actions at row 1 \(\[1.5\]\) lie outside"):
        learn_from_transitions(agent, outside)
    wide = small_log()._replace(actions=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="actions has 2 columns but the agent acts in 1"):
        learn_from_transitions(agent, wide)
    assert len(agent.value_function) == 0


def test_saved_transitions_load_equal(tmp_path):
    log = small_log()
    save_transitions(tmp_path / "log.npz", log)
    loaded = load_transitions(tmp_path / "log.npz")
    for name in Transitions._fields:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(log, name), err_msg=name)
    assert loaded.terminated.dtype == bool and loaded.observations.dtype == np.float64


def test_bad_files_name_the_problem(tmp_path):
    arrays = dict(zip(Transitions._fields, small_log(), strict=True))
    del arrays["rewards"]
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(ValueError, match="has no 'rewards' array"):
        load_transitions(tmp_path / "missing.npz")
    arrays["rewards"] = np.array([{}, {}, {}, {}], dtype=object)  # needs pickle to load
    np.savez(tmp_path / "objects.npz", **arrays)
    with pytest.raises(ValueError, match="'rewards' cannot be read without pickle"):
        load_transitions(tmp_path / "objects.npz")
    np.save(tmp_path / "one.npy", np.zeros(3))
    with pytest.raises(ValueError, match="holds one array"):
        load_transitions(tmp_path / "one.npy")
    (tmp_path / "text.npz").write_text("not an archive")
    with pytest.raises(ValueError, match=r"text\.npz is not an \.npz file"):
        load_transitions(tmp_path / "text.npz")
    nan_rewards = dict(zip(Transitions._fields, small_log(), strict=True))
    nan_rewards["rewards"] = np.array([0.0, 0.0, np.nan, 0.0])
    np.savez(tmp_path / "nan.npz", **nan_rewards)
    with pytest.raises(ValueError, match="rewards holds NaN or infinity at row 2"):
        load_transitions(tmp_path / "nan.npz")


def test_recording_rejects_bad_policies_and_counts():
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        record_transitions(env, swing_up_pendulum, 0)
    with pytest.raises(ValueError, match="policy must return 1 finite action"):
        record_transitions(env, lambda observation: np.zeros(2), 1, max_steps=3)
    with pytest.raises(ValueError, match="policy must return 1 finite action"):
        record_transitions(env, lambda observation: np.array([np.nan]), 1, max_steps=3)
    no_limit = SpacesEnv(spaces.Box(0.0, 1.0, (2,)), ACTIONS)
    with pytest.raises(ValueError, match="pass it when the env has no time limit"):
        record_transitions(no_limit, lambda observation: np.zeros(1), 1)
    clipped = record_transitions(env, lambda observation: np.array([5.0]), 1, max_steps=3)
    np.testing.assert_array_equal(clipped.actions, [[2.0]] * 3)  # what Pendulum applied
