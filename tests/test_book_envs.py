"""Sutton & Barto's Example 6.6 (CliffWalking-v1) and 6.7 (maximization bias): kernels, parity, engines.

CliffWalking's kernel must reproduce Gymnasium's env step for step; its
slippery variant draws its slips from the agent's stream, so there the parity
is exact given the same uniforms (fed to Gymnasium's env in place of its own
generator) and distributional over the kernel's own draws.
"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env

import tdlab
from tdlab.streams import counter_uniform, draw_key, kernel_state, normal, uniform
from tdlab.envs import cliff_walking as cw
from tdlab.envs import maximization_bias as mb
from tdlab.envs.compiled import COMPILED_ENVS
from tdlab.envs.labels import action_names
from tdlab.errors import UserError

CLIFF = {
    "name": "cliff",
    "env": {"id": "CliffWalking-v1", "max_episode_steps": 1000},
    "features": {"kind": "discrete"},
    "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 1.0, "q_init": 0.0},
    "exploration": {"epsilon": 0.1},
    "episodes": 500, "seeds": 3, "test_episodes": 1,
}

MAXBIAS = {
    "name": "maxbias",
    "env": {"id": "tdlab/MaximizationBias-v0"},
    "features": {"kind": "discrete"},
    "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 1.0, "q_init": 0.0},
    "exploration": {"epsilon": 0.1},
    "episodes": 300, "seeds": 200, "test_episodes": 0,
}

COLUMNS = ["agent", "seed", "phase", "episode", "return", "length", "epsilon"]


# --- the random draws the kernels use ---------------------------------------------------------

def test_normal_draws_have_mean_zero_and_unit_spread_and_take_two_uniforms():
    s = kernel_state(1, 0)
    z = np.array([normal(s) for _ in range(200_000)])
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(z > 1.0) - 0.1587) < 0.004  # the tail of N(0, 1), not only its moments
    a, b = kernel_state(2, 0), kernel_state(2, 0)
    normal(a)
    uniform(b), uniform(b)
    assert np.array_equal(a, b)


def _splitmix64(seed: int, n: int) -> list[int]:
    """Steele, Lea & Flood's SplitMix64, transcribed with Python integers."""
    out, mask = [], (1 << 64) - 1
    for _ in range(n):
        seed = (seed + 0x9E3779B97F4A7C15) & mask
        z = seed
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out.append(z ^ (z >> 31))
    return out


def test_counter_uniforms_are_splitmix64_sequences_from_a_drawn_key():
    assert _splitmix64(0, 1)[0] == 0xE220A8397B1DCDAF  # the generator's published first output
    key = draw_key(kernel_state(3, 0))
    assert key == int(key) and 0 <= key < 2 ** 53
    expected = [(z >> 11) / 2 ** 53 for z in _splitmix64(int(key), 50)]
    assert [counter_uniform(key, k) for k in range(50)] == expected


# --- CliffWalking-v1 -------------------------------------------------------------------------

def test_cliff_walking_kernel_matches_gymnasium_step_for_step():
    env = gym.make("CliffWalking-v1").unwrapped
    params, state, obs = cw.make_params(), np.zeros(8), np.zeros(1)
    rng = kernel_state(0, 0)
    before = rng.copy()
    actions = np.random.default_rng(5)
    steps = falls = goals = 0
    for episode in range(60):
        gym_obs, _ = env.reset(seed=episode)
        cw.reset(params, state, rng)
        cw.observe(params, state, obs)
        assert obs[0] == gym_obs == 36
        for _ in range(400):
            a = int(actions.integers(4)) if episode % 2 else int(actions.choice([0, 1, 1, 2]))
            gym_obs, reward, terminated, truncated, _ = env.step(a)
            my_reward, my_terminated = cw.step(params, state, a)
            cw.observe(params, state, obs)
            steps += 1
            assert (obs[0], my_reward, my_terminated) == (gym_obs, reward, terminated), f"step {steps}"
            assert not truncated
            falls += reward == -100
            if terminated:
                goals += 1
                break
    assert np.array_equal(rng, before)  # not slippery: no draws
    assert steps > 5000 and falls > 100 and goals > 10


class _FixedUniforms:
    """Stands in for Gymnasium's ``np_random``: hands out given uniforms, in order."""

    def __init__(self):
        self.queue: list[float] = []

    def random(self):
        return self.queue.pop(0)


def test_slippery_cliff_walking_matches_gymnasium_given_the_same_uniforms():
    env = gym.make("CliffWalking-v1", is_slippery=True).unwrapped
    params, state = cw.make_params(is_slippery=True), np.zeros(8)
    rng = kernel_state(4, 0)
    actions = np.random.default_rng(6)
    slips = np.zeros(3)
    for episode in range(40):
        env.reset(seed=episode)
        cw.reset(params, state, rng)
        fixed = _FixedUniforms()
        env.np_random = fixed
        for k in range(300):
            a = int(actions.integers(4))
            u = counter_uniform(state[cw.S_KEY], k)  # the kernel's k-th slip draw of the episode
            fixed.queue.append(u)
            gym_obs, reward, terminated, _, _ = env.step(a)
            my_reward, my_terminated = cw.step(params, state, a)
            assert (state[cw.S_CELL], my_reward, my_terminated) == (gym_obs, reward, terminated)
            assert state[cw.S_STEP] == k + 1
            slips[0 if u < 1 / 3 else 1 if u < 2 / 3 else 2] += 1
            if terminated:
                break
    assert slips.min() > 0.3 * slips.sum()
    # The boundaries are categorical_sample's own: the cumulative sums of three thirds.
    assert (cw.CUMULATIVE_1, cw.CUMULATIVE_2) == tuple(np.cumsum([1 / 3] * 3)[:2])
    assert [cw.slip(1, u) for u in (0.0, np.nextafter(1 / 3, 0), 1 / 3, 0.5, cw.CUMULATIVE_2, 0.999)] == \
        [0, 0, 1, 1, 2, 2]


def test_slippery_kernel_slips_a_third_of_the_time_each_way_from_the_agents_stream():
    params, state = cw.make_params(is_slippery=True), np.zeros(8)
    rng = kernel_state(5, 0)
    moved = {"up": 0, "right": 0, "down": 0}
    keys = set()
    for _ in range(3000):
        cw.reset(params, state, rng)
        keys.add(state[cw.S_KEY])
        state[cw.S_CELL] = 13  # row 1, column 1: every move is possible; action right
        cw.step(params, state, cw.RIGHT)
        moved[{1: "up", 14: "right", 25: "down"}[int(state[cw.S_CELL])]] += 1
    assert len(keys) == 3000  # a fresh key every episode
    for count in moved.values():
        assert abs(count / 3000 - 1 / 3) < 0.03  # 4 standard errors


def test_cliff_walking_rewards_and_termination_on_hand_made_moves():
    params, state = cw.make_params(), np.zeros(8)
    cw.reset(params, state, kernel_state(0, 0))
    assert cw.step(params, state, cw.RIGHT) == (-100.0, False) and state[0] == 36  # into the cliff
    assert cw.step(params, state, cw.LEFT) == (-1.0, False) and state[0] == 36  # off the grid
    assert cw.step(params, state, cw.DOWN) == (-1.0, False) and state[0] == 36
    assert cw.step(params, state, cw.UP) == (-1.0, False) and state[0] == 24
    for _ in range(11):
        assert cw.step(params, state, cw.RIGHT) == (-1.0, False)
    assert state[0] == 35
    assert cw.step(params, state, cw.DOWN) == (-1.0, True) and state[0] == 47  # the 13-step path
    assert action_names("CliffWalking-v1", 4) == ["up", "right", "down", "left"]  # Gymnasium's order


def test_cliff_walking_runs_the_same_on_both_engines():
    study = dict(CLIFF, episodes=60, test_episodes=2)
    compiled, python = tdlab.run(study, engine="compiled"), tdlab.run(study, engine="python")
    assert compiled.run["engine"] == ["compiled"] and python.run["engine"] == ["python"]
    assert compiled.episodes[COLUMNS].equals(python.episodes[COLUMNS])
    for k in range(3):
        assert np.array_equal(compiled.learned[f"{k}/w"], python.learned[f"{k}/w"])
    assert (compiled.episodes["return"] < -100).any()  # someone fell


def test_q_learning_finds_the_books_optimal_13_step_path():
    results = tdlab.run(CLIFF)
    assert results.run["engine"] == ["compiled"]
    test = results.episodes[results.episodes["phase"] == "test"]
    assert (test["return"] == -13).all() and (test["length"] == 13).all()
    # Example 6.6: while exploring, Q-learning walks the cliff's edge and falls now and then.
    train = results.episodes[(results.episodes["phase"] == "train") & (results.episodes["episode"] >= 400)]
    assert (train["return"] < -100).any()
    assert train["return"].mean() < -13


def test_slippery_kernel_and_gymnasium_give_the_same_returns_to_a_fixed_policy():
    """Always "right", 60 steps an episode, each with its own random source: the slips of the kernel
    (the agent's stream) and of Gymnasium's env (its np_random) give the same mean return."""
    env = gym.make("CliffWalking-v1", is_slippery=True).unwrapped
    params, state = cw.make_params(is_slippery=True), np.zeros(8)
    rng = kernel_state(6, 0)
    mine, theirs = [], []
    env.reset(seed=0)
    for _ in range(1500):
        env.reset()
        cw.reset(params, state, rng)
        for returns, take in ((mine, lambda: cw.step(params, state, cw.RIGHT)),
                              (theirs, lambda: env.step(cw.RIGHT)[1:3])):
            G = 0.0
            for _ in range(60):
                reward, terminated = take()
                G += reward
                if terminated:
                    break
            returns.append(G)
    mine, theirs = np.array(mine), np.array(theirs)
    error = np.hypot(mine.std(), theirs.std()) / np.sqrt(len(mine))
    assert abs(mine.mean() - theirs.mean()) < 4 * error
    assert -3000 < mine.mean() < -100  # neither the plain grid's −6000 (every step a fall) nor safe


def test_slippery_cliff_walking_learns_alike_on_both_engines():
    """Q-learning on the slippery grid: the mean return of the last 50 episodes per agent agrees between
    the engines (within 4 standard errors over agents), and is far below the plain grid's."""
    study = dict(CLIFF, env={"id": "CliffWalking-v1", "is_slippery": True, "max_episode_steps": 200},
                 episodes=150, seeds=8, test_episodes=0)

    def final(results):
        train = results.episodes[results.episodes["episode"] >= 100]
        return train.groupby("agent")["return"].mean().to_numpy()

    compiled, python = final(tdlab.run(study, engine="compiled")), final(tdlab.run(study, engine="python"))
    assert abs(compiled.mean() - python.mean()) < 4 * np.hypot(compiled.std(), python.std()) / np.sqrt(8)
    plain = final(tdlab.run(dict(study, env={"id": "CliffWalking-v1", "max_episode_steps": 200})))
    assert plain.mean() > -60 and compiled.mean() < plain.mean() - 30


def test_cliff_walking_has_no_step_cap_of_its_own_on_the_compiled_engine_either():
    study = dict(CLIFF, env={"id": "CliffWalking-v1"})
    with pytest.raises(UserError, match="env.max_episode_steps: CliffWalking-v1 has no step cap"):
        tdlab.run(study, engine="compiled")
    with pytest.raises(UserError, match="env.is_slippery"):
        tdlab.run(dict(CLIFF, env={"id": "CliffWalking-v1", "max_episode_steps": 9, "is_slippery": "yes"}))


# --- tdlab/MaximizationBias-v0 ----------------------------------------------------------------

def test_maximization_bias_env_passes_gymnasiums_checker():
    for kwargs in ({}, {"n_actions_b": 1, "b_std": 0.0}, {"n_actions_b": 7, "b_mean": 0.3}):
        env = gym.make("tdlab/MaximizationBias-v0", **kwargs).unwrapped
        check_env(env, skip_render_check=True)
        assert env.observation_space == gym.spaces.Discrete(3)
        assert env.action_space == gym.spaces.Discrete(max(2, kwargs.get("n_actions_b", 10)))
    assert gym.spec("tdlab/MaximizationBias-v0").max_episode_steps == 100


@pytest.mark.parametrize("action, left", [(0, True), (1, False), (2, True), (7, False), (8, True), (9, False)])
def test_even_actions_in_a_go_left_to_b_and_odd_ones_right_to_the_end(action, left):
    params, state, stats = mb.make_params(), np.zeros(8), np.zeros(1)
    mb.reset(params, state, kernel_state(0, 0))
    mb.stats_reset(params, state, stats)
    reward, terminated = mb.step(params, state, action)
    mb.stats_update(params, state, terminated, stats)
    assert reward == 0.0 and terminated is not left
    assert state[mb.S_POSITION] == (mb.B if left else mb.TERMINAL)
    assert stats[0] == (1.0 if left else 0.0)
    if left:
        reward, terminated = mb.step(params, state, action)
        mb.stats_update(params, state, terminated, stats)
        assert terminated and reward == state[mb.S_REWARD_B] and state[mb.S_POSITION] == mb.TERMINAL
        assert stats[0] == 1.0  # still: the action from A was left


def test_rewards_from_b_are_normal_with_the_books_mean_and_spread():
    params, state = mb.make_params(), np.zeros(8)
    rng = kernel_state(7, 0)
    rewards = []
    for _ in range(40_000):
        mb.reset(params, state, rng)
        mb.step(params, state, 0)
        rewards.append(mb.step(params, state, int(rng[0] % np.uint64(10)))[0])
    rewards = np.array(rewards)
    assert abs(rewards.mean() + 0.1) < 0.02 and abs(rewards.std() - 1.0) < 0.02
    params = mb.make_params(n_actions_b=3, b_mean=2.0, b_std=0.0)
    before = rng.copy()
    mb.reset(params, state, rng)
    assert np.array_equal(rng, before)  # a deterministic B draws nothing
    mb.step(params, state, 2)
    assert mb.step(params, state, 1) == (2.0, True)


def test_the_gymnasium_class_is_the_kernel():
    env = gym.make("tdlab/MaximizationBias-v0", n_actions_b=4).unwrapped
    params, state, obs = mb.make_params(n_actions_b=4), np.zeros(8), np.zeros(1)
    generator, _ = seeding.np_random(11)
    rng = generator.integers(0, 2 ** 64, size=4, dtype=np.uint64)
    actions = np.random.default_rng(8)
    rewards = set()
    for episode in range(300):
        gym_obs, _ = env.reset(seed=11) if episode == 0 else env.reset()
        mb.reset(params, state, rng)
        mb.observe(params, state, obs)
        assert obs[0] == gym_obs == mb.A
        while True:
            a = int(actions.integers(4))
            gym_obs, reward, terminated, truncated, _ = env.step(a)
            my_reward, my_terminated = mb.step(params, state, a)
            mb.observe(params, state, obs)
            assert (obs[0], my_reward, my_terminated) == (gym_obs, reward, terminated) and not truncated
            rewards.add(reward)
            if terminated:
                break
    assert len(rewards) > 100  # B's rewards were drawn, and drawn alike


@pytest.mark.parametrize("kwargs, named", [
    ({"n_actions_b": 0}, "n_actions_b"), ({"n_actions_b": 2.5}, "n_actions_b"), ({"n_actions_b": True}, "n_actions_b"),
    ({"b_std": -1.0}, "b_std"), ({"b_mean": float("nan")}, "b_mean"), ({"b_mean": "low"}, "b_mean"),
])
def test_bad_settings_name_the_value(kwargs, named):
    with pytest.raises(UserError, match=named):
        mb.make_params(**kwargs)


def test_the_action_count_follows_n_actions_b():
    spec = COMPILED_ENVS["tdlab/MaximizationBias-v0"]
    assert [spec.action_count({"n_actions_b": n}) for n in (1, 2, 3, 10)] == [2, 2, 3, 10]
    assert spec.action_count({}) == 10
    results = tdlab.run(dict(MAXBIAS, env={"id": "tdlab/MaximizationBias-v0", "n_actions_b": 3}, seeds=1,
                             episodes=5))
    assert results.learned["0/w"].shape == (3, 3)  # actions × (A, B, terminal)


def test_left_from_a_is_the_episodes_left_turn_on_both_engines():
    study = dict(MAXBIAS, seeds=6, episodes=40, exploration={"epsilon": 0.5})
    for engine in ("compiled", "python"):
        episodes = tdlab.run(study, engine=engine).episodes
        assert episodes["left_from_a"].dtype == float
        assert set(episodes["left_from_a"]) == {0.0, 1.0}
        went_left = episodes["left_from_a"] == 1.0
        assert (episodes.loc[went_left, "length"] == 2).all() and (episodes.loc[~went_left, "length"] == 1).all()
        assert (episodes.loc[~went_left, "return"] == 0.0).all()
        assert (episodes.loc[went_left, "return"] != 0.0).all()  # a normal draw is never exactly 0


def test_a_deterministic_maximization_bias_runs_the_same_on_both_engines():
    study = dict(MAXBIAS, env={"id": "tdlab/MaximizationBias-v0", "b_std": 0.0, "b_mean": 0.5}, seeds=4,
                 episodes=50, test_episodes=3, exploration={"epsilon": 0.3})
    compiled, python = tdlab.run(study, engine="compiled"), tdlab.run(study, engine="python")
    columns = COLUMNS + ["left_from_a"]
    assert compiled.episodes[columns].equals(python.episodes[columns])
    for k in range(4):
        assert np.array_equal(compiled.learned[f"{k}/w"], python.learned[f"{k}/w"])
    test = compiled.episodes[compiled.episodes["phase"] == "test"]
    assert (test["left_from_a"] == 1.0).all() and (test["return"] == 0.5).all()  # left pays here


def test_q_learning_shows_the_maximization_bias_of_figure_6_5():
    """Q-learning goes left far more often than ε-greedy on the true values would (5%) for tens of
    episodes, then learns that left is worse; the stochastic rewards look alike on both engines."""
    episodes = tdlab.run(MAXBIAS).episodes
    left = episodes.groupby("episode")["left_from_a"].mean()
    assert 0.4 < left.iloc[0] < 0.6  # ties at the start: half left, half right
    assert left.iloc[10:30].mean() > 0.8
    assert left.iloc[250:].mean() < 0.25
    assert left.iloc[250:].mean() > 0.05  # still biased after 250 episodes
    python = tdlab.run(dict(MAXBIAS, seeds=40, episodes=30), engine="python").episodes
    python_left = python.groupby("episode")["left_from_a"].mean()
    assert python_left.iloc[10:30].mean() > 0.8
