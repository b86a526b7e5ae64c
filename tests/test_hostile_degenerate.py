"""Runs that degenerate still finish: a complete run folder, every figure that has data, a note of the rest."""

from __future__ import annotations

import os
import subprocess
import sys

import pandas as pd
import yaml
from typer.testing import CliRunner

from tdlab.cli import app
from tdlab.results import rundir

from conftest import tiny_linear_study

runner = CliRunner()
FOLDER_FILES = ("config.yaml", "episodes.parquet", "agents.csv", "summary.csv", "learned.npz", "run.json")


def run_cli(args: list[str]):
    result = runner.invoke(app, args, env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert result.exception is None, result.exception
    return result


def complete(folder) -> dict[str, str]:
    """Assert ``folder`` is a complete run folder; return its skipped figures (name → why)."""
    for name in FOLDER_FILES:
        assert (folder / name).is_file(), name
    assert not list(folder.parent.glob(f".{folder.name}.partial-*"))
    note = folder / "plots" / "skipped.txt"
    return dict(line.split(": ", 1) for line in note.read_text().splitlines()) if note.exists() else {}


def test_every_agent_diverging_in_its_first_episode_gives_a_complete_folder_that_says_so(tmp_path):
    # The example, through the installed command: learner.alpha=1e300 used to end in a plotting traceback.
    out = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-m", "tdlab.cli", "run", "lab7-linear-cartpole", "--seeds", "2", "--episodes", "5",
         "--set", "learner.alpha=1e300", "--set", "grid={}", "--out", str(out)],
        capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"})
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert "2 of 2 agents diverged" in result.stdout
    skipped = complete(out)
    assert set(skipped) == {"learning_curves.png", "final_returns.png", "windowed_returns.png"}
    assert "every agent diverged" in skipped["learning_curves.png"]
    assert "not drawn: learning_curves.png" in result.stdout
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["diverged"] == 2).all() and summary["final_return_mean"].isna().all()
    agents = pd.read_csv(out / "agents.csv")
    assert (agents["diverged_episode"] == 0).all()
    assert not list((out / "plots").glob("*.png"))
    redraw = run_cli(["plot", str(out)])  # redrawing says the same
    assert "not drawn: final_returns.png" in redraw.output


def test_some_agents_diverging_keeps_every_figure(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(grid={"learner.alpha": [0.001, 1e300]}, episodes=8)))
    out = tmp_path / "run"
    result = run_cli(["run", str(study), "--out", str(out)])
    assert "3 of 6 agents diverged" in result.output
    assert complete(out) == {}
    assert {p.name for p in (out / "plots").glob("*.png")} == {"learning_curves.png", "final_returns.png",
                                                              "windowed_returns.png"}
    summary = pd.read_csv(out / "summary.csv").set_index("learner.alpha")
    assert summary.loc[1e300, "diverged"] == 3 and summary.loc[0.001, "diverged"] == 0


def robot_study(**changes) -> dict:
    study = {"name": "robot", "env": {"id": "tdlab/CollisionAvoidance-v0", "max_episode_steps": 30},
             "features": {"kind": "bins", "preset": "thesis"},
             "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.8}, "exploration": {"epsilon": 0.1},
             "episodes": 6, "seeds": 2, "test_episodes": 2}
    study.update(changes)
    return study


def test_a_robot_study_without_test_episodes_notes_the_missing_test_figure(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(robot_study(test_episodes=0)))
    out = tmp_path / "run"
    run_cli(["run", str(path), "--out", str(out)])
    skipped = complete(out)
    assert skipped == {"test_success_rate.png": "the study has no test episodes (test_episodes: 0)"}
    assert (out / "plots" / "cumulative_successes.png").is_file()


def test_a_robot_whose_every_agent_diverges_notes_every_figure(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(robot_study(grid={"learner.alpha": [1e300, 2e300]})))
    out = tmp_path / "run"
    result = run_cli(["run", str(path), "--out", str(out)])
    assert "4 of 4 agents diverged" in result.output
    skipped = complete(out)
    assert "test_success_rate.png" in skipped and "cumulative_successes.png" in skipped
    assert "— / —" in result.output  # the success column of the summary has no rate to show


def test_episodes_that_all_end_at_the_cap_without_reaching_the_goal_draw_every_figure(tmp_path):
    # MountainCar capped at 5 steps: no agent ever completes an episode (reaches the goal) within its cap.
    path = tmp_path / "s.yaml"
    study = {"name": "car", "env": {"id": "MountainCar-v0", "max_episode_steps": 5},
             "features": {"kind": "bins", "bins": [4, 4], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
             "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "episodes": 4, "seeds": 2,
             "test_episodes": 1, "snapshots": [0, "end"]}
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "run"
    run_cli(["run", str(path), "--out", str(out)])
    assert complete(out) == {}
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert (episodes["length"] == 5).all() and not episodes["success"].any()
    names = {p.name for p in (out / "plots").glob("*.png")}
    assert {"learning_curves.png", "max_position.png", "cumulative_successes.png", "test_success_rate.png"} <= names
    assert any(n.startswith("value_heatmaps_") for n in names) and any(n.startswith("q_values_") for n in names)


def test_diverged_snapshots_skip_only_their_own_heatmaps(tmp_path):
    path = tmp_path / "s.yaml"
    study = {"name": "car", "env": {"id": "MountainCar-v0", "max_episode_steps": 20},
             "features": {"kind": "bins", "bins": [4, 4], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
             "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9, "q_init": 0.0}, "episodes": 4, "seeds": 2,
             "snapshots": ["end"], "grid": {"learner.alpha": [0.1, 1e308]}, "plots": {}}
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "run"
    run_cli(["run", str(path), "--out", str(out)])
    skipped = complete(out)
    assert any(k.startswith("value_heatmaps_01") for k in skipped), skipped
    assert any(p.name.startswith("value_heatmaps_00") for p in (out / "plots").glob("*.png"))
    assert rundir.is_run_folder(out)


def test_finite_values_too_large_to_draw_are_noted_not_drawn(tmp_path):
    # Q₀ = 1e308 is finite (no divergence) but beyond what matplotlib's axes can scale.
    path = tmp_path / "s.yaml"
    study = {"name": "car", "env": {"id": "MountainCar-v0", "max_episode_steps": 5},
             "features": {"kind": "bins", "bins": [3, 3], "low": [-1.2, -0.07], "high": [0.6, 0.07]},
             "learner": {"kind": "tabular", "alpha": 1e-300, "gamma": 0.9, "q_init": 1e308}, "episodes": 2,
             "seeds": 1, "snapshots": [0, "end"]}
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "run"
    run_cli(["run", str(path), "--out", str(out)])
    skipped = complete(out)
    assert "too large to draw" in skipped["value_heatmaps_00_car.png"]
    assert "learning_curves.png" not in skipped and (out / "plots" / "learning_curves.png").is_file()
    # Returns beyond ±1e300 (a hostile reward) are noted the same way.
    chain = {"name": "chain", "env": {"id": "tdlab/Chain-v0", "n_states": 3, "goal_reward": 1e305,
                                      "max_episode_steps": 10},
             "features": {"kind": "discrete"}, "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 0.9},
             "episodes": 3, "seeds": 2}
    path.write_text(yaml.safe_dump(chain))
    run_cli(["run", str(path), "--out", str(tmp_path / "chain")])
    skipped = complete(tmp_path / "chain")
    assert "cannot be drawn" in skipped["learning_curves.png"] and "cannot be drawn" in skipped["final_returns.png"]


def test_plot_hints_are_validated_like_every_other_key(tmp_path):
    from tdlab.errors import UserError
    from tdlab.experiment.study import validate

    base = tiny_linear_study()
    for hints, expected in [({"window": 0}, "plots.window"), ({"window": "wide"}, "plots.window"),
                            ({"colour": "red"}, "plots.colour: unknown key"),
                            ({"learning_curves": {"rows": ["a"]}}, "plots.learning_curves.rows")]:
        try:
            validate({**base, "plots": hints})
        except UserError as exc:
            assert str(exc).startswith(expected), str(exc)
        else:
            raise AssertionError(f"{hints} was accepted")
    binned = {"name": "b", "env": {"id": "CartPole-v1"}, "episodes": 1,
              "features": {"kind": "bins", "bins": [2, 2, 2, 2], "low": [-1] * 4, "high": [1] * 4},
              "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}}
    for hints, expected in [({"x": 4}, "plots.value_heatmap.x: the observation has dimensions 0 … 3"),
                            ({"x": 2}, "plots.value_heatmap: x and y must be two different dimensions")]:
        try:
            validate({**binned, "plots": {"value_heatmap": hints}})
        except UserError as exc:
            assert expected in str(exc), str(exc)
        else:
            raise AssertionError(f"{hints} was accepted")


def test_names_and_labels_are_shown_as_text_never_as_markup_or_mathtext(tmp_path):
    # Rich markup in the terminal and matplotlib's mathtext in figures would both fail on these.
    study = tiny_linear_study(name="m[/]x $\\frac{$", episodes=3, seeds=1, grid={},
                              cases=[{"label": "a[/]b", "learner.alpha": 0.01}, {"label": "$x^$", "learner.alpha": 0.02}])
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    out = tmp_path / "run"
    result = run_cli(["run", str(path), "--out", str(out)])
    assert "a[/]b" in result.output and "$x^$" in result.output
    assert complete(out) == {} and (out / "plots" / "learning_curves.png").is_file()
