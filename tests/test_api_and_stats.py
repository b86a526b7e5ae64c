"""The Python API, the run folder round trip, overrides, and the statistics."""

import numpy as np
import pandas as pd
import pytest

import tdlab
from tdlab.errors import UserError
from tdlab.experiment.study import apply_overrides, expand, parse_assignment
from tdlab.results.stats import bootstrap_ci, iqm, summarize

from conftest import tiny_linear_study


def test_run_returns_results_that_save_and_load(tmp_path, tiny_study):
    results = tdlab.run(tiny_study, seeds=2, episodes=8)
    assert isinstance(results, tdlab.Results)
    assert len(results.summary) == 2 and len(results.agents) == 4
    assert set(results.episodes["learner.alpha"]) == {0.001, 0.005}
    results.save(tmp_path / "run")
    loaded = tdlab.Results.load(tmp_path / "run")
    pd.testing.assert_frame_equal(loaded.episodes, results.episodes)
    assert loaded.config == results.config
    assert np.array_equal(loaded.learned["3/w"], results.learned["3/w"])
    with pytest.raises(UserError, match="not empty"):
        results.save(tmp_path / "run")


def test_cases_cross_the_grid_and_get_a_case_column():
    study = tiny_linear_study(cases=[{"label": "greedy", "exploration.epsilon": 0.0},
                                     {"label": "explore", "exploration.epsilon": 0.2}])
    _, configurations = expand(study)
    assert [c.label for c in configurations] == [
        "greedy, alpha=0.001", "greedy, alpha=0.005", "explore, alpha=0.001", "explore, alpha=0.005"]
    results = tdlab.run(study, seeds=1, episodes=3)
    assert list(results.episodes["case"].unique()) == ["greedy", "explore"]
    assert set(results.episodes["exploration.epsilon"]) == {0.0, 0.2}


def test_overrides_of_a_gridded_key_fix_it():
    raw = apply_overrides(tiny_linear_study(), dict([parse_assignment("learner.alpha=0.5")]))
    assert "learner.alpha" not in raw["grid"] and raw["learner"]["alpha"] == 0.5
    raw = apply_overrides(tiny_linear_study(), dict([parse_assignment("grid.learner.gamma=[0.9, 0.99]")]))
    assert raw["grid"] == {"learner.alpha": [0.001, 0.005], "learner.gamma": [0.9, 0.99]}


def test_iqm_and_bootstrap_ci():
    assert iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx(np.mean([3, 4, 5, 6]))
    rng = np.random.default_rng(0)
    samples = rng.normal(10.0, 2.0, size=(30, 4))
    low, high = bootstrap_ci(samples)
    mean = samples.mean(axis=0)
    assert np.all(low < mean) and np.all(mean < high)
    half_width = (high - low) / 2
    assert np.allclose(half_width, 1.96 * 2.0 / np.sqrt(30), rtol=0.35)
    assert summarize([5.0, 5.0, 5.0]) == {"mean": 5.0, "ci_low": 5.0, "ci_high": 5.0, "iqm": 5.0}
    assert summarize([3.0, np.nan, 5.0])["mean"] == 4.0
