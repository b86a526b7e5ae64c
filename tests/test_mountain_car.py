"""MountainCar kernels: parity with Gymnasium, the hills terrain, rewards, the Gymnasium env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tdlab  # noqa: F401  (registers tdlab's environments)
from tdlab.envs import mountain_car as mc
from tdlab.envs import terrain
from tdlab.errors import UserError


def run_pair(gym_env, params, episodes=30, seed=0):
    """Step Gymnasium and the kernel side by side from the same start, with random actions."""
    actions = np.random.default_rng(seed)
    steps = 0
    for episode in range(episodes):
        obs, _ = gym_env.reset(seed=episode)
        state = np.array(gym_env.unwrapped.state, dtype=np.float64)
        mine = np.zeros(2)
        for _ in range(300):
            a = int(actions.integers(3))
            obs, reward, terminated, _, _ = gym_env.step(a)
            my_reward, my_terminated = mc.step(params, state, a)
            mc.observe(state, mine)
            steps += 1
            assert np.array_equal(state, np.asarray(gym_env.unwrapped.state, dtype=np.float64))
            assert np.array_equal(mine, obs.astype(np.float64))
            assert my_reward == reward and my_terminated == terminated
            if terminated:
                break
    return steps


def test_kernel_is_bit_identical_to_gymnasium_mountain_car():
    env = gym.make("MountainCar-v0").unwrapped
    assert run_pair(env, mc.make_v0_params()) > 5000


def test_kernel_matches_gymnasium_when_the_goal_is_reached():
    """Push in the direction of the velocity: reaches the goal (and the left wall) quickly."""
    env = gym.make("MountainCar-v0").unwrapped
    params = mc.make_v0_params()
    reached = 0
    for episode in range(20):
        env.reset(seed=100 + episode)
        state = np.array(env.unwrapped.state, dtype=np.float64)
        for _ in range(200):
            a = 2 if state[1] >= 0 else 0
            _, reward, terminated, _, _ = env.step(a)
            my_reward, my_terminated = mc.step(params, state, a)
            assert np.array_equal(state, np.asarray(env.state, dtype=np.float64))
            assert (my_reward, my_terminated) == (reward, terminated)
            if terminated:
                reached += 1
                break
    assert reached == 20


def test_standard_terrain_reduces_the_hills_env_to_mountain_car_v0():
    hills = gym.make("tdlab/MountainCarHills-v0", terrain="mountaincar", min_position=-1.2, max_position=0.6,
                     max_speed=0.07, goal_position=0.5, reward="gymnasium", max_episode_steps=200)
    reference = gym.make("MountainCar-v0")
    actions = np.random.default_rng(4)
    for episode in range(20):
        a_obs, _ = hills.reset(seed=episode)
        b_obs, _ = reference.reset(seed=episode)
        assert np.array_equal(a_obs, b_obs)
        for _ in range(200):
            a = int(actions.integers(3))
            a_step, b_step = hills.step(a), reference.step(a)
            assert np.array_equal(a_step[0], b_step[0]) and a_step[1:4] == b_step[1:4]
            if a_step[2] or a_step[3]:
                break
    assert np.array_equal(hills.observation_space.low, reference.observation_space.low)


def test_hills_env_passes_gymnasiums_checker():
    env = gym.make("tdlab/MountainCarHills-v0").unwrapped
    check_env(env, skip_render_check=True)
    assert env.observation_space.high[0] == pytest.approx(4.0) and env.observation_space.high[1] == pytest.approx(0.09)
    assert env.params[mc.P_GOAL_POSITION] == terrain.NAMED_TERRAINS[terrain.DEFAULT_HILLS][-1][0]


@pytest.mark.parametrize("name", list(terrain.NAMED_TERRAINS))
def test_terrain_height_and_slope_are_continuous(name):
    kind, hills = terrain.parse_terrain(name)
    block = terrain.terrain_params(kind, hills)
    xs = np.linspace(-1.2, 4.0, 200001)
    h = np.array([terrain.height(block, x) for x in xs])
    s = np.array([terrain.slope_factor(block, x) for x in xs])
    dx = xs[1] - xs[0]
    assert np.abs(np.diff(h)).max() < 1e-3  # no jumps in height …
    assert np.abs(np.diff(s)).max() < 1e-3  # … nor in slope (hill edges included)
    # The slope factor is the derivative of the height over 1.35.
    numeric = np.gradient(h, dx) / terrain.SLOPE_SCALE
    assert np.allclose(numeric[1:-1], s[1:-1], atol=1e-4)
    for c, height, _ in hills:
        assert terrain.height(block, c) == pytest.approx(height)


def test_standard_terrain_slope_is_gymnasiums_cosine():
    block = terrain.terrain_params("mountaincar", [])
    for x in np.linspace(-1.2, 0.6, 101):
        assert terrain.slope_factor(block, x) == np.cos(3 * x)
        assert terrain.height(block, x) == pytest.approx(np.sin(3 * x) * 0.45 + 0.55)


def test_shaped_and_default_rewards_on_hand_made_states():
    shaped = mc.make_v0_params(reward="shaped")
    state = np.array([0.2, 0.01])
    reward, terminated = mc.step(shaped, state, 1)
    assert not terminated and reward == pytest.approx(state[0] + 0.5)
    state = np.array([0.49, 0.02])
    reward, terminated = mc.step(shaped, state, 2)
    assert terminated and reward == pytest.approx(state[0] + 0.5 + 1.0)
    default = mc.make_v0_params(reward="default")
    assert mc.step(default, np.array([0.49, 0.02]), 2) == (0.0, True)
    assert mc.step(default, np.array([-0.5, 0.0]), 2) == (-1.0, False)
    assert mc.step(mc.make_v0_params(), np.array([0.49, 0.02]), 2) == (-1.0, True)  # Gymnasium's


@pytest.mark.parametrize("kwargs, named", [
    ({"terrain": []}, "env.terrain"),
    ({"terrain": [[0.0, 0.5, 1.0], [1.0, 0.5, 0.5]]}, "overlap"),
    ({"terrain": [[0.0, float("nan"), 1.0]]}, "finite"),
    ({"terrain": [[0.0, -1.0, 1.0]]}, "height"),
    ({"terrain": "alps"}, "alps"),
    ({"goal_position": 7.0}, "goal_position"),
    ({"reward": "sparse"}, "sparse"),
    ({"max_speed": 0}, "max_speed"),
])
def test_bad_terrains_and_settings_name_the_value(kwargs, named):
    with pytest.raises(UserError, match=named):
        mc.make_hills_params(**kwargs)


def test_episode_statistics_on_both_engines():
    study = {
        "name": "mc", "env": {"id": "MountainCar-v0", "reward": "default"},
        "features": {"kind": "bins", "bins": [20, 20], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
        "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.99, "q_init": 0.0},
        "exploration": {"epsilon": 0.0}, "episodes": 1500, "seeds": 2,
    }
    episodes = tdlab.run(study).episodes
    assert {"success", "max_position"} <= set(episodes.columns)
    assert episodes["success"].dtype == bool
    assert (episodes["max_position"] >= -0.6).all() and (episodes["max_position"] <= 0.6).all()
    # An episode without success ran to the cap (200); a success costs 0 on its last step.
    assert (episodes.loc[~episodes["success"], "length"] == 200).all()
    assert (episodes.loc[episodes["length"] < 200, "success"]).all()
    assert (episodes.loc[episodes["success"], "return"] == -(episodes.loc[episodes["success"], "length"] - 1)).all()
    assert episodes["success"].any()  # Q0 = 0 is optimistic here: the goal is found
    # The python path takes tdlab's reward variant too (through the hills env on the standard terrain).
    python = tdlab.run(dict(study, episodes=30), engine="python").episodes
    assert (python.loc[~python["success"], "length"] == 200).all()
    assert (python["max_position"] >= -0.6).all()


def test_python_path_env_of_mountain_car_with_a_reward_variant():
    from tdlab.engine.python_runner import make_env
    from tdlab.experiment.study import validate

    study = validate({"name": "x", "env": {"id": "MountainCar-v0", "reward": "default"},
                      "features": {"kind": "bins", "bins": [2, 2], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
                      "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "episodes": 1})
    env = make_env(study)
    reference = gym.make("MountainCar-v0")
    obs, _ = env.reset(seed=3)
    ref_obs, _ = reference.reset(seed=3)
    assert np.array_equal(obs, ref_obs) and env.spec.max_episode_steps == 200
    rewards = []
    while True:
        a = 2 if obs[1] >= 0 else 0  # push along the velocity: reaches the goal
        obs, reward, terminated, truncated, _ = env.step(a)
        ref_obs, *_ = reference.step(a)
        assert np.array_equal(obs, ref_obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    assert terminated and rewards[-1] == 0.0 and set(rewards[:-1]) == {-1.0}
