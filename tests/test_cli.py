"""The command line: presets, runs, run folders, plots, and refusals of bad input."""

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from tdlab.cli import app

from conftest import tiny_linear_study
from run_figures import assert_figures_agree

runner = CliRunner()


def write_study(path: Path, study: dict) -> Path:
    path.write_text(yaml.safe_dump(study))
    return path


def test_presets_lists_every_preset_with_a_description():
    result = runner.invoke(app, ["presets"])
    assert result.exit_code == 0
    assert "lab7-linear-cartpole" in result.output
    assert "linear Q-learning on CartPole" in result.output


def test_run_writes_a_complete_run_folder_and_plot_redraws_it(tmp_path):
    study = write_study(tmp_path / "study.yaml", tiny_linear_study())
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--seeds", "2",
         "--episodes", "12", "--set", "learner.gamma=0.95", "--set", "exploration.epsilon=0.2"],
        capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"},
    )
    assert result.returncode == 0, result.stderr
    assert "final performance" in result.stdout and str(out / "plots") in result.stdout
    assert "episodes" in result.stderr and "agent-steps/s" in result.stderr  # the progress bar
    assert_figures_agree(result.stderr + result.stdout, out)  # its figures are the summary's and run.json's
    for name in ["config.yaml", "episodes.parquet", "summary.csv", "agents.csv", "learned.npz", "run.json",
                 "plots/learning_curves.png", "plots/final_returns.png"]:
        assert (out / name).is_file(), name
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert {"agent", "seed", "phase", "episode", "return", "length", "epsilon", "learner.alpha"} <= set(episodes.columns)
    assert len(episodes) == 2 * 2 * (12 + 3)  # configs × seeds × (train + test)
    assert set(episodes["phase"]) == {"train", "test"}
    assert (episodes.loc[episodes["phase"] == "train", "epsilon"] == 0.2).all()
    assert (episodes.loc[episodes["phase"] == "test", "epsilon"] == 0.0).all()
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["seeds"] == 2 and config["learner"]["gamma"] == 0.95 and config["episodes"] == 12
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 2
    assert {"final_return_mean", "final_return_ci_low", "final_return_ci_high", "final_return_iqm",
            "test_return_mean", "diverged"} <= set(summary.columns)
    assert (summary["final_return_ci_low"] <= summary["final_return_mean"]).all()
    assert (summary["final_return_mean"] <= summary["final_return_ci_high"]).all()

    for png in (out / "plots").iterdir():
        png.unlink()
    redraw = runner.invoke(app, ["plot", str(out)])
    assert redraw.exit_code == 0, redraw.output
    assert (out / "plots" / "learning_curves.png").stat().st_size > 10_000

    # The same config.yaml reruns the same study.
    again = tmp_path / "again"
    rerun = runner.invoke(app, ["run", str(out / "config.yaml"), "--out", str(again)])
    assert rerun.exit_code == 0, rerun.output
    pd.testing.assert_frame_equal(episodes, pd.read_parquet(again / "episodes.parquet"))


def test_a_non_empty_folder_is_refused_and_force_replaces_only_a_tdlab_run_folder(tmp_path):
    study = write_study(tmp_path / "study.yaml", tiny_linear_study(episodes=5, seeds=1))
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for extra in ([], ["--force"]):  # a folder with the user's files in it: refused, with --force too
        refused = runner.invoke(app, ["run", str(study), "--out", str(out), "--no-plots", *extra])
        assert refused.exit_code == 2
        assert "not empty" in refused.output and "notes.txt" in refused.output
        assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    first = runner.invoke(app, ["run", str(study), "--out", str(out), "--no-plots"])
    assert first.exit_code == 0, first.output
    refused = runner.invoke(app, ["run", str(study), "--out", str(out), "--no-plots"])
    assert refused.exit_code == 2 and "a tdlab run folder" in refused.output and "--force" in refused.output
    forced = runner.invoke(app, ["run", str(study), "--out", str(out), "--force", "--no-plots"])
    assert forced.exit_code == 0, forced.output
    assert (out / "episodes.parquet").is_file()


BAD_INPUTS = [
    (["--set", "learner.alfa=0.1"], "learner.alfa: unknown key"),
    (["--set", "colour=red"], "colour: unknown key"),
    (["--set", "learner.alpha=0"], "learner.alpha"),
    (["--set", "learner.alpha=-1"], "-1"),
    (["--set", "learner.alpha=fast"], "fast"),
    (["--set", "learner.gamma=1.5"], "learner.gamma"),
    (["--set", "exploration.epsilon=2"], "exploration.epsilon"),
    (["--set", "exploration.epsilon={kind: exponential, init: 0.1, factor: 1.5}"], "factor"),
    (["--episodes", "0"], "episodes"),
    (["--seeds", "0"], "seeds"),
    (["--set", "env.id=NoSuchEnv-v9"], "NoSuchEnv-v9"),
    (["--set", "learner.alpha"], "KEY=VALUE"),
    (["--set", "grid={learner.alpha: [0.1, -3]}"], "-3"),
    (["--set", "features.activation=relu"], "relu"),
    (["--set", "env.gravity=3"], "env.gravity"),
    (["--engine", "gpu"], "gpu"),
]


@pytest.mark.parametrize("args, named", BAD_INPUTS)
def test_bad_input_exits_2_naming_the_value_and_writes_nothing(tmp_path, args, named):
    study = write_study(tmp_path / "study.yaml", tiny_linear_study())
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(study), "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    assert named in result.output
    assert "Traceback" not in result.output
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["study.yaml"]


@pytest.mark.parametrize("content, named", [
    ("name: [unclosed", "not valid YAML"),
    ("- just\n- a list\n", "must be a YAML mapping"),
    ("!!python/object:os.system {}", "not valid YAML"),
])
def test_unreadable_study_files_are_refused(tmp_path, content, named):
    study = tmp_path / "bad.yaml"
    study.write_text(content)
    result = runner.invoke(app, ["run", str(study), "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert named in result.output


def test_unknown_preset_and_missing_file(tmp_path):
    result = runner.invoke(app, ["run", "no-such-preset", "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "no-such-preset" in result.output and "lab7-linear-cartpole" in result.output
    result = runner.invoke(app, ["run", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "missing.yaml" in result.output


def test_the_installed_command_prints_no_traceback(tmp_path):
    tdlab = str(Path(sys.executable).parent / "tdlab")
    result = subprocess.run([tdlab, "run", "lab7-linear-cartpole", "--out", str(tmp_path / "r"),
                             "--set", "learner.gamma=7"], capture_output=True, text=True)
    assert result.returncode == 2
    assert "learner.gamma" in result.stderr and "7" in result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_an_interrupted_run_leaves_no_folder_that_looks_complete(tmp_path, monkeypatch):
    import tdlab.results.results as results_module
    from tdlab.results import rundir

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(results_module.np, "savez_compressed", interrupt)  # interrupt while writing the folder
    study = write_study(tmp_path / "study.yaml", tiny_linear_study(episodes=5, seeds=1))
    result = runner.invoke(app, ["run", str(study), "--out", str(tmp_path / "run")])
    assert result.exit_code == 130
    assert "no run folder was written" in result.output and "--resume" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "study.yaml"]  # no staging folder
    assert not rundir.is_run_folder(tmp_path / "run") and rundir.holds_kept_work(tmp_path / "run")
