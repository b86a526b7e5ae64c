"""The mountaincar-linear preset: the notebook's set-up, beside the Fourier and RBF families, and its figures."""

import numpy as np

import tdlab
from tdlab.experiment.study import expand, read_study
from tdlab.plots import plot_results


def test_the_preset_is_the_notebooks_set_up():
    study, configurations = expand(read_study("mountaincar-linear"))
    notebook = configurations[0].study
    f = notebook.features
    assert (f.kind, f.scales, f.units_per_scale, f.activation, f.rbf_sampler_scale) == \
        ("random_units", [5.0, 2.0, 1.0, 0.5], 100, "cos", True)
    assert (f.normalize.kind, f.normalize.samples) == ("standardize", 10_000)
    assert (notebook.learner.alpha, notebook.learner.gamma, notebook.exploration.epsilon.value) == (0.01, 1.0, 0.0)
    assert notebook.env.id == "MountainCar-v0" and notebook.env.max_episode_steps == 1000
    assert [c.study.features.kind for c in configurations] == ["random_units", "random_units", "fourier", "rbf"]
    assert configurations[1].study.features.normalize.kind == "none"
    assert study.seeds >= 20


def test_a_short_run_learns_with_scaled_features_and_draws_its_figures(tmp_path):
    results = tdlab.run("mountaincar-linear", seeds=2, episodes=30, set={"test_episodes": 0})
    last = results.episodes[results.episodes["episode"] >= 20].groupby("config")["length"].mean()
    for config in (0, 2, 3):  # the notebook's features, Fourier, RBF: the goal well under the cap
        assert last[config] < 400, last
    assert last[1] > max(last[0], last[2], last[3])  # Study 1's units on the raw observation learn the slowest
    results.save(tmp_path / "run", plots=plot_results)
    plots = tmp_path / "run" / "plots"
    assert (plots / "steps_per_episode.png").stat().st_size > 10_000
    assert (plots / "cost_to_go.png").stat().st_size > 10_000


def test_the_rbf_sampler_factor_is_a_rescaled_step_size():
    """x·f with α equals x with α f² (w scales by 1/f): the factor only changes what α means."""
    raw = {"name": "f", "env": {"id": "MountainCar-v0", "max_episode_steps": 200},
           "features": {"kind": "random_units", "units_per_scale": 50, "rbf_sampler_scale": True,
                        "normalize": "standardize"},
           "learner": {"kind": "linear", "alpha": 0.01, "gamma": 1.0}, "exploration": {"epsilon": 0.0},
           "episodes": 5, "seeds": 1}
    scaled = tdlab.run(raw)
    plain = tdlab.run({**raw, "features": {**raw["features"], "rbf_sampler_scale": False},
                       "learner": {**raw["learner"], "alpha": 0.01 * 2 / 50}})
    factor = np.sqrt(2 / 50)
    assert np.allclose(scaled.learned["0/w"], plain.learned["0/w"] / factor, rtol=1e-6, atol=1e-9)
