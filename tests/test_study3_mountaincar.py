"""Study 3: the MountainCar presets, their figures, and reloading a trained agent."""

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import tdlab
from tdlab.agent import load_agent
from tdlab.cli import app
from tdlab.experiment.study import expand, read_study
from tdlab.features.bins import bin_index
from tdlab.plots.windowed import window_stats


def test_mountaincar_preset_is_the_studys_design():
    study, configurations = expand(read_study("mountaincar"))
    assert study.env.id == "MountainCar-v0"
    assert study.features.bins == [20, 20] and study.features.low == [-1.2, -0.07]
    assert (study.learner.alpha, study.learner.gamma, study.exploration.epsilon.value) == (0.1, 0.9, 0.5)
    assert study.learner.q_init.kind == "uniform" and (study.learner.q_init.low, study.learner.q_init.high) == (-2, 0)
    assert study.episodes == 8000 and study.seeds == 10
    assert sorted(c.study.env.kwargs["reward"] for c in configurations) == ["default", "shaped"]


def test_hills_preset_has_two_terrains_and_both_rewards():
    study, configurations = expand(read_study("mountaincar-hills"))
    assert study.env.id == "tdlab/MountainCarHills-v0"
    assert study.features.low == [-1.2, -0.09] and study.features.high == [4.0, 0.09]
    terrains = {c.study.env.kwargs["terrain"] for c in configurations}
    rewards = {c.study.env.kwargs["reward"] for c in configurations}
    assert len(terrains) >= 2 and rewards == {"default", "shaped"}


def test_window_stats_on_hand_made_returns():
    table = pd.DataFrame({"episode": [0, 1, 2, 3, 0, 1, 2, 3], "return": [1, 5, -2, 0, 3, 3, 10, 4.0]})
    stats = window_stats(table, 2)
    assert list(stats.index) == [0, 2]
    assert stats.loc[0].tolist() == [3.0, 1.0, 5.0]
    assert stats.loc[2].tolist() == [3.0, -2.0, 10.0]


@pytest.fixture(scope="module")
def mountaincar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "run"
    result = CliRunner().invoke(app, ["run", "mountaincar", "--out", str(out), "--seeds", "2", "--episodes", "300",
                                      "--set", "test_episodes=3", "--set", "plots.window=50"])
    assert result.exit_code == 0, result.output
    return out


def test_mountaincar_run_draws_the_studys_figures(mountaincar_run):
    plots = {p.name for p in (mountaincar_run / "plots").iterdir()}
    assert {"windowed_returns.png", "max_position.png", "learning_curves.png"} <= plots
    assert {"q_values_00_reward-default.png", "q_values_01_reward-shaped.png"} <= plots
    episodes = pd.read_parquet(mountaincar_run / "episodes.parquet")
    assert {"success", "max_position", "env.reward"} <= set(episodes.columns)


def test_a_reloaded_agent_acts_greedily_on_its_learned_table(mountaincar_run):
    agent = load_agent(mountaincar_run, 1)
    results = tdlab.Results.load(mountaincar_run)
    Q = results.learned["1/w"]
    study = agent.study
    low, high = np.array(study.features.low), np.array(study.features.high)
    count = np.array(study.features.bins)
    rng = np.random.default_rng(0)
    for _ in range(500):
        obs = rng.uniform([-1.3, -0.08], [0.7, 0.08]).astype(np.float32)
        s = bin_index(obs.astype(np.float64), low, high, count)
        assert agent.act(obs) == int(np.argmax(Q[:, s]))
        assert np.array_equal(agent.q_values(obs), Q[:, s])
    G, t = agent.run_episode(agent.make_env(), seed=0)
    assert 1 <= t <= 200 and G <= 0
    with pytest.raises(tdlab.UserError, match="--agent: 4 is out of range"):
        load_agent(mountaincar_run, 4)


@pytest.mark.parametrize("assignment, named", [
    ("env.terrain=[]", "env.terrain"),
    ("env.terrain=[[0.0, 0.5, 1.0], [1.0, 0.5, 0.5]]", "overlap"),
    ("env.terrain=[[0.0, .nan, 1.0]]", "finite"),
    ("env.goal_position=9.0", "9.0"),
    ("env.reward=sparse", "sparse"),
    ("env.terrain=alps", "alps"),
])
def test_bad_hills_settings_exit_2_and_write_nothing(tmp_path, assignment, named):
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", "mountaincar-hills", "--out", str(out), "--set", assignment])
    assert result.exit_code == 2, result.output
    assert named in result.output and "Traceback" not in result.output
    assert not out.exists() and list(tmp_path.iterdir()) == []
