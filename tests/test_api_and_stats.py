"""The Python API, the run folder round trip, overrides, and the statistics."""

from pathlib import Path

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


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 10, 31, 64, 65, 200])
def test_the_summarys_iqm_and_interval_are_scipys(n):
    """IQM is scipy's trim_mean to the bit; the summary's interval is scipy's bootstrap up to rounding."""
    from scipy import stats

    values = np.random.default_rng(n).normal(0.0, 50.0, size=n)
    assert iqm(values) == float(stats.trim_mean(values, 0.25))
    summary = summarize(values)
    low, high = bootstrap_ci(values[:, None])
    assert summary["ci_low"] == pytest.approx(low[0], rel=1e-12, abs=1e-12)
    assert summary["ci_high"] == pytest.approx(high[0], rel=1e-12, abs=1e-12)


def test_a_run_and_its_summary_never_import_scipy_stats(tmp_path):
    """scipy.stats costs a second and a half of CPU: neither a run nor its summary table loads it."""
    import subprocess
    import sys

    check = ("import sys, tdlab; from tests_conftest import study; tdlab.run(study, out=sys.argv[1], plots=False); "
             "print('scipy.stats' in sys.modules)")
    (tmp_path / "tests_conftest.py").write_text(
        "import sys\nsys.path.insert(0, %r)\nfrom conftest import tiny_linear_study\n"
        "study = tiny_linear_study(episodes=3, seeds=2, test_episodes=1)\n" % str(Path(__file__).parent))
    done = subprocess.run([sys.executable, "-c", check, str(tmp_path / "run")], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "run" / "summary.csv").is_file()


def test_redrawing_a_linear_cartpole_folder_never_loads_numba_or_scipy_stats(tmp_path):
    """``tdlab plot`` of a Study-1-like folder draws from its tables alone: no engine, no scipy.stats."""
    import subprocess
    import sys

    tdlab.run(tiny_linear_study(episodes=3, seeds=2, test_episodes=1), out=tmp_path / "run", plots=False)
    check = ("import runpy, sys; sys.argv = ['tdlab', 'plot', sys.argv[1]]\n"
             "try:\n    runpy.run_module('tdlab.cli', run_name='__main__')\nexcept SystemExit as exit:\n"
             "    assert not exit.code, exit.code\n"
             "print(sorted(m for m in ('numba', 'scipy.stats', 'tdlab.engine.agents') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", check, str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "run" / "plots" / "learning_curves.png").is_file()
