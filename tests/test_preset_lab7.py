"""The Study 1 preset says what the study says, and its best cos setting learns."""

import tdlab
from tdlab.experiment.study import expand, read_study


def test_preset_covers_the_study_design():
    study, configurations = expand(read_study("lab7-linear-cartpole"))
    assert study.env.id == "CartPole-v1" and study.env.max_episode_steps == 100
    assert study.features.scales == [5.0, 2.0, 1.0, 0.5] and study.features.units_per_scale == 100
    assert study.learner.kind == "linear" and study.seeds == 10
    grid = read_study("lab7-linear-cartpole")["grid"]
    assert grid["features.activation"] == ["cos", "sigmoid", "tanh"]
    assert len(grid["learner.alpha"]) >= 4
    epsilons = grid["exploration.epsilon"]
    assert 0.0 in epsilons and 0.1 in epsilons
    assert {"kind": "exponential", "init": 0.1, "factor": 0.99, "min": 0.001} in epsilons
    assert len(configurations) == 3 * len(grid["learner.alpha"]) * 3


def test_best_cos_setting_reaches_the_cap():
    """The preset's best cos setting averages ≥ 95 of 100 steps over its last 50 episodes."""
    results = tdlab.run("lab7-linear-cartpole", seeds=4, test_episodes=0,
                        set={"features.activation": "cos",
                             "exploration.epsilon": {"kind": "exponential", "init": 0.1, "factor": 0.99, "min": 0.001}})
    train = results.episodes
    n = results.config["episodes"]
    last = train[train["episode"] >= n - 50].groupby("learner.alpha")["return"].mean()
    assert last.max() >= 95, last
