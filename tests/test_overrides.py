"""Overrides never leave a label that lies: cases an override changes are relabelled, equal ones merged."""

import json
import os
import subprocess
import sys

import yaml

import tdlab
from tdlab.experiment.study import apply_overrides, expand, read_study

from conftest import tiny_linear_study


def _run_labels(raw, overrides):
    notices = []
    _, configurations = expand(apply_overrides(raw, overrides, notices), notices)
    return configurations, notices


def test_an_override_of_what_the_cases_set_relabels_them_and_merges_the_equal_ones():
    configurations, notices = _run_labels(read_study("cartpole-exploration"), {"exploration.epsilon": 0.05})
    # Every configuration runs ε = 0.05; two differ only in Q₀ (the other two cases set Q₀ = 0 too).
    assert [c.study.exploration.epsilon.value for c in configurations] == [0.05, 0.05]
    assert [c.study.learner.q_init for c in configurations] == [0.0, 50.0]
    assert [c.label for c in configurations] == ["q_init=0.0, epsilon=0.05", "q_init=50.0, epsilon=0.05"]
    for c in configurations:  # no trace of what the cases said before
        assert "0.2" not in c.label and "GLIE" not in c.label and "greedy" not in c.label
    assert any("'constant eps=0.2' → 'q_init=0.0, epsilon=0.05'" in n and "'GLIE b=2221'" in n for n in notices)
    assert any("3 configurations resolve to the same settings" in n for n in notices)


def test_a_label_describes_what_each_configuration_ran():
    """Whatever is overridden, each label's key=value parts agree with the resolved study."""
    raw = read_study("cartpole-exploration")
    for overrides in ({"learner.q_init": 5.0}, {"exploration.epsilon": {"kind": "glie", "b": 10}},
                      {"learner.alpha": 0.3}):
        configurations, _ = _run_labels(raw, overrides)
        for c in configurations:
            study = c.study.model_dump(mode="json")
            if "learner.q_init" in overrides:
                assert "q_init=5.0" in c.label and study["learner"]["q_init"] == 5.0
            if "exploration.epsilon" in overrides:
                assert "epsilon=glie b=10" in c.label
            if "learner.alpha" in overrides:  # the cases never set α: labels keep their words
                assert c.label in ("constant eps=0.2", "GLIE b=2221", "greedy, Q0=0", "greedy, Q0=50")


def test_an_override_inside_a_mapping_the_grid_varies_changes_that_part_only():
    raw = tiny_linear_study(grid={"exploration.epsilon": [0.0, {"kind": "exponential", "init": 0.1, "factor": 0.9}]})
    configurations, _ = _run_labels(raw, {"exploration.epsilon.init": 0.4})
    schedules = [c.study.exploration.epsilon for c in configurations]
    assert schedules[0].value == 0.0
    assert (schedules[1].init, schedules[1].factor) == (0.4, 0.9)
    assert "0.4" in configurations[1].label
    # A key below an overridden one leaves the grid: the override is what runs.
    raw = tiny_linear_study(grid={"exploration.epsilon.init": [0.1, 0.3]})
    configurations, _ = _run_labels(raw, {"exploration.epsilon": 0.2})
    assert len(configurations) == 1 and configurations[0].study.exploration.epsilon.value == 0.2


def test_the_cli_prints_the_notices_and_the_run_folder_keeps_them(tmp_path):
    raw = tiny_linear_study(grid={}, cases=[{"label": "eps 0.2", "exploration.epsilon": 0.2},
                                            {"label": "eps 0.0", "exploration.epsilon": 0.0}])
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(raw))
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--seeds", "1",
                             "--episodes", "3", "--no-plots", "--set", "exploration.epsilon=0.1"],
                            capture_output=True, text=True, env={**os.environ, "COLUMNS": "300"})
    assert result.returncode == 0, result.stderr
    err = " ".join(result.stderr.split())
    assert "'eps 0.2' → 'epsilon=0.1'" in err and "runs once" in err, err
    run = json.loads((out / "run.json").read_text())
    assert len(run["notices"]) == 2
    assert "eps 0.2" not in (out / "summary.csv").read_text()
    # The folder's config reruns the same (already relabelled and merged) configurations.
    assert [c.label for c in expand(yaml.safe_load((out / "config.yaml").read_text()))[1]] == ["epsilon=0.1"]
    assert tdlab.Results.load(out).summary["label"].tolist() == ["epsilon=0.1"]
