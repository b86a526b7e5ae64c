"""The compiled CartPole kernel reproduces Gymnasium's CartPole to the last bit."""

import gymnasium as gym
import numpy as np
import pytest

from tdlab.streams import kernel_state
from tdlab.envs import cartpole


@pytest.mark.parametrize("env_id", ["CartPole-v1", "CartPole-v0"])
@pytest.mark.parametrize("sutton_barto_reward", [False, True])
def test_state_sequence_is_bit_identical_to_gymnasium(env_id, sutton_barto_reward):
    env = gym.make(env_id, sutton_barto_reward=sutton_barto_reward).unwrapped
    params = cartpole.make_params(sutton_barto_reward)
    actions = np.random.default_rng(3)
    steps = 0
    for episode in range(60):
        obs, _ = env.reset(seed=episode)
        state = np.array(env.state, dtype=np.float64)
        mine = np.zeros(4)
        cartpole.observe(state, mine)
        assert np.array_equal(mine, obs.astype(np.float64))
        terminated = False
        while not terminated:
            a = int(actions.integers(2))
            obs, reward, terminated, _, _ = env.step(a)
            my_reward, my_terminated = cartpole.step(params, state, a)
            cartpole.observe(state, mine)
            steps += 1
            assert np.array_equal(state, env.state), f"state differs at step {steps}"
            assert np.array_equal(mine, obs.astype(np.float64))
            assert my_reward == reward and my_terminated == terminated
    assert steps > 500


def test_reset_draws_each_variable_in_the_start_interval():
    rng = kernel_state(0, 0)
    state = np.zeros(8)
    draws = []
    for _ in range(2000):
        cartpole.reset(cartpole.make_params(), state, rng)
        draws.append(state[:4].copy())
    draws = np.array(draws)
    assert np.all(np.abs(draws) < 0.05)
    assert np.allclose(draws.mean(axis=0), 0.0, atol=0.005)
    assert draws.std(axis=0).min() > 0.025  # uniform on (-0.05, 0.05) has std 0.0289


def test_terminates_outside_the_thresholds():
    state = np.array([2.39, 1.0, 0.0, 0.0, 0, 0, 0, 0])
    _, terminated = cartpole.step(cartpole.make_params(), state, 1)  # x → 2.39 + 0.02
    assert terminated
    state = np.array([0.0, 0.0, 0.2090, 0.01, 0, 0, 0, 0])
    _, terminated = cartpole.step(cartpole.make_params(), state, 0)
    assert not terminated  # 0.2090 + 0.0002 < 0.20944
    state = np.array([0.0, 0.0, 0.2090, 1.0, 0, 0, 0, 0])
    _, terminated = cartpole.step(cartpole.make_params(), state, 0)
    assert terminated
