"""How a learner treats the time limit, and potential-based shaping of the mountain car (Ng et al., 1999)."""

import json

import numpy as np
import pytest

import tdlab
from tdlab.api import prepare
from tdlab.engine import simulate
from tdlab.envs import mountain_car
from tdlab.envs.mountain_car import MountainCarHillsEnv
from tdlab.errors import UserError

from conftest import tiny_linear_study
from test_engine_reference import reference

CHAIN = {
    "name": "chain-truncation",
    "env": {"id": "tdlab/Chain-v0", "n_states": 8, "max_episode_steps": 6, "step_reward": -0.1},
    "learner": {"kind": "tabular", "alpha": 0.3, "gamma": 0.9},
    "exploration": {"epsilon": 0.4},
    "episodes": 60, "seeds": 2,
}


@pytest.mark.parametrize("rule", ["q_learning", "sarsa"])
def test_terminal_truncation_equals_the_reference_that_does_not_bootstrap_on_time_limits(rule):
    raw = tiny_linear_study(episodes=40, seeds=2, test_episodes=0, grid={},
                            env={"id": "CartPole-v1", "max_episode_steps": 12})
    raw["learner"].update(rule=rule, truncation="terminal")
    raw["exploration"] = {"epsilon": 0.3}
    prepared = prepare(raw)
    log = simulate(prepared.agents, prepared.compiled)
    for agent in prepared.agents:
        w_ref, returns_ref = reference(agent, agent.study, bootstrap_truncation=False)
        assert np.allclose(agent.w, w_ref, rtol=1e-10, atol=1e-12)
        assert np.array_equal(log.returns[agent.index, :40], returns_ref)
        w_bootstrap, _ = reference(agent, agent.study)
        assert not np.allclose(agent.w, w_bootstrap, rtol=1e-6)  # the key changes what is learned


def test_both_engines_treat_the_time_limit_alike_and_the_run_folder_records_it(tmp_path):
    for truncation in ("bootstrap", "terminal"):
        raw = {**CHAIN, "learner": {**CHAIN["learner"], "truncation": truncation}}
        compiled, python = tdlab.run(raw, engine="compiled"), tdlab.run(raw, engine="python")
        assert np.array_equal(compiled.learned["0/w"], python.learned["0/w"])
        assert compiled.run["learner_truncation"] == [truncation]
    terminal = tdlab.run({**CHAIN, "learner": {**CHAIN["learner"], "truncation": "terminal"}})
    bootstrap = tdlab.run(CHAIN)
    assert not np.array_equal(terminal.learned["0/w"], bootstrap.learned["0/w"])
    terminal.save(tmp_path / "run", plots=False)
    assert json.loads((tmp_path / "run" / "run.json").read_text())["learner_truncation"] == ["terminal"]


def _phi(env, state):
    return mountain_car.potential(env.params, state[0], state[1])


@pytest.mark.parametrize("terrain", ["mountaincar", "three-hills"])
def test_potential_shaping_adds_gamma_phi_next_minus_phi(terrain):
    gamma = 0.9
    shaped = MountainCarHillsEnv(terrain=terrain, reward="potential", potential_gamma=gamma)
    plain = MountainCarHillsEnv(terrain=terrain, reward="default")
    shaped.reset(seed=3)
    plain.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(150):
        a = int(rng.integers(3))
        before = shaped.state.copy()
        _, r_shaped, term, _, _ = shaped.step(a)
        _, r_plain, term_plain, _, _ = plain.step(a)
        assert term == term_plain and np.array_equal(shaped.state, plain.state)  # same dynamics
        phi_next = 0.0 if term else _phi(shaped, shaped.state)
        assert r_shaped == pytest.approx(r_plain + gamma * phi_next - _phi(shaped, before), abs=1e-12)
        if term:
            break


def test_phi_is_zero_at_rest_at_the_bottom_and_the_scale_at_rest_on_the_goal():
    env = MountainCarHillsEnv(terrain="mountaincar", reward="potential", potential_scale=10.0)
    bottom = -np.pi / 6  # sin(3x) = −1: the valley's lowest point
    assert _phi(env, [bottom, 0.0]) == pytest.approx(0.0, abs=1e-6)
    assert _phi(env, [0.5, 0.0]) == pytest.approx(10.0)
    assert _phi(env, [bottom, 0.05]) > 0  # kinetic energy counts


def test_shaping_telescopes_over_an_episode_that_ends_at_the_goal():
    """Σ_t γ^t F_t = −Φ(S_0) when the episode terminates (Φ = 0 there): F only moves value around."""
    gamma = 0.9
    shaped = MountainCarHillsEnv(terrain="mountaincar", reward="potential", potential_gamma=gamma)
    plain = MountainCarHillsEnv(terrain="mountaincar", reward="default")
    shaped.reset(seed=1)
    plain.reset(seed=1)
    phi_0 = _phi(shaped, shaped.state)
    total, discount, term = 0.0, 1.0, False
    while not term:  # energy pumping: push with the velocity
        a = 2 if shaped.state[1] >= 0 else 0
        _, r_shaped, term, _, _ = shaped.step(a)
        _, r_plain, _, _, _ = plain.step(a)
        total += discount * (r_shaped - r_plain)
        discount *= gamma
    assert total == pytest.approx(-phi_0, abs=1e-9)


def test_the_engines_fill_in_the_learners_gamma_and_refuse_another():
    raw = {"name": "mc", "env": {"id": "MountainCar-v0", "reward": "potential"},
           "features": {"kind": "bins", "bins": [6, 6], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
           "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.95}, "episodes": 3, "seeds": 1}
    compiled, python = tdlab.run(raw, engine="compiled"), tdlab.run(raw, engine="python")
    for results in (compiled, python):  # the default reward pays whole numbers; F does not
        assert (results.episodes["return"] % 1 != 0).all()
    assert prepare(raw).configurations[0].study.env_kwargs()["potential_gamma"] == 0.95
    assert np.isfinite(compiled.episodes["return"]).all() and np.isfinite(python.episodes["return"]).all()
    with pytest.raises(UserError, match="env.potential_gamma"):
        tdlab.run({**raw, "env": {"id": "MountainCar-v0", "reward": "potential", "potential_gamma": 0.5}})


def test_a_goal_that_does_not_end_the_episode_pays_on_every_step_there():
    env = MountainCarHillsEnv(terrain="mountaincar", reward="shaped", terminate_at_goal=False)
    env.reset(seed=0)
    env.state[:] = [0.55, 0.02]
    _, reward, terminated, _, _ = env.step(2)
    assert not terminated and reward == pytest.approx(env.state[0] + 0.5 + 1.0)
    ends = MountainCarHillsEnv(terrain="mountaincar", reward="shaped")
    ends.reset(seed=0)
    ends.state[:] = [0.55, 0.02]
    assert ends.step(2)[2]  # the default: the goal ends the episode
    with pytest.raises(UserError, match="env.terminate_at_goal"):
        MountainCarHillsEnv(terminate_at_goal="no")


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_without_termination_at_the_goal_episodes_run_to_the_cap_and_success_still_counts(engine):
    raw = {"name": "hills", "env": {"id": "tdlab/MountainCarHills-v0", "terrain": "three-hills",
                                    "terminate_at_goal": False, "max_episode_steps": 300},
           "features": {"kind": "bins", "bins": [20, 20], "low": [-1.2, -0.09], "high": [4.0, 0.09]},
           "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "exploration": {"epsilon": 0.5},
           "episodes": 150, "seeds": 2, "seed": 0}
    results = tdlab.run(raw, engine=engine)
    e = results.episodes
    assert (e["length"] == 300).all()
    goal = 3.6  # the three-hills goal: the last peak
    assert e["success"].any()  # reached without ending the episode
    assert (e.loc[e["success"], "max_position"] >= goal).all()
    assert (e.loc[~e["success"], "max_position"] < goal).all()
