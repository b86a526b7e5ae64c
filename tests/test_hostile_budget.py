"""Refuse before allocating: a run that cannot fit is refused at once, naming the keys behind its cost."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import tdlab
from tdlab.api import prepare
from tdlab.cli import app
from tdlab.engine import configuration_spaces
from tdlab.errors import UserError
from tdlab.experiment import budget
from tdlab.experiment.budget import MAX_CONFIGURATIONS, estimate, parse_size
from tdlab.experiment.study import expand

from conftest import tiny_linear_study

runner = CliRunner()


def refused(args: list[str], env: dict | None = None) -> str:
    result = runner.invoke(app, args, env=env)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    message = result.output.strip()
    assert message.startswith("error:") and len(message) < 320, message
    return message


def no_agent_is_built(monkeypatch):
    """Make building agents fail: a refusal before allocating must come before it."""
    import tdlab.experiment.study

    def refuse(*args, **kwargs):
        raise AssertionError("agents were built before the budget refused the run")

    monkeypatch.setattr(tdlab.api, "build_agents", refuse)


def tiny_file(tmp_path, **changes):
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(tiny_linear_study(**changes)))
    return str(path)


def test_a_hundred_million_seeds_are_refused_before_any_agent_is_built(tmp_path, monkeypatch):
    no_agent_is_built(monkeypatch)
    message = refused(["run", "cartpole-exploration", "--seeds", "100000000", "--out", str(tmp_path / "r")])
    assert "seeds=100000000" in message and "episodes=20000" in message
    # Hundreds of TiB: the engine's record arrays (the records themselves stream to disk).
    assert "TiB of memory" in message and "TDLAB_MEMORY_LIMIT" in message
    assert not (tmp_path / "r").exists()


def test_a_table_of_a_trillion_states_is_refused_naming_features_bins(monkeypatch):
    no_agent_is_built(monkeypatch)
    message = refused(["run", "cartpole-exploration", "--seeds", "1", "--set", "features.bins=[1000, 1000, 1000, 1000]"])
    assert "features.bins=[1000, 1000, 1000, 1000]" in message and "TiB of memory" in message


def test_a_step_cap_that_cannot_be_reached_in_months_is_refused(tmp_path):
    message = refused(["run", tiny_file(tmp_path), "--set", "env.max_episode_steps=1000000000000000"])
    assert "env.max_episode_steps=1000000000000000" in message and "agent-steps" in message


def test_a_grid_of_ten_billion_configurations_is_refused_before_expanding(monkeypatch):
    import tdlab.experiment.study

    def refuse(*args, **kwargs):
        raise AssertionError("the grid was expanded")

    monkeypatch.setattr(tdlab.experiment.study, "expand", refuse)  # what tdlab.api.prepare resolves with
    grid = {f"learner.{k}": [0.1] * 10 for k in ("alpha", "gamma")}
    grid.update({f"env.k{i}": list(range(10)) for i in range(8)})
    with pytest.raises(UserError, match=f"grid: expands to 10,000,000,000 configurations .* limit of {MAX_CONFIGURATIONS:,}"):
        prepare(tiny_linear_study(grid=grid))


def test_the_estimate_is_printed_at_the_start_of_every_run(tmp_path):
    result = runner.invoke(app, ["run", tiny_file(tmp_path), "--out", str(tmp_path / "r"), "--no-plots"])
    assert result.exit_code == 0, result.output
    first = result.output.splitlines()[0]
    assert "2 configurations × 3 seeds = 6 agents" in first
    assert "of memory" in first and "on disk" in first and "agent-steps" in first


def test_the_estimate_covers_what_the_run_allocates():
    study = tiny_linear_study(snapshots=[0, "end"], test_episodes=2)
    prepared = prepare(study)
    b = prepared.budget
    weights = sum(a.w.nbytes for a in prepared.agents)
    units = sum(a.unit_W.nbytes + a.unit_b.nbytes for a in prepared.agents)
    parts = {p.name: p.bytes for p in b.memory}
    assert parts["weights"] == 2 * weights  # the agents' arrays and the engine's stacked copy
    assert parts["random features"] >= units
    assert parts["snapshots"] == 2 * weights
    n_rows = sum(a.study.episodes + a.study.test_episodes for a in prepared.agents)
    assert parts["episode records"] >= n_rows * 3 * 8
    assert b.agent_steps == n_rows * 50
    results = tdlab.api.execute(prepared)
    assert results.run["agent_steps"] <= b.agent_steps
    assert sum(a.nbytes for a in results.snapshots.values()) <= parts["snapshots"]
    assert results.run["budget"]["memory_bytes"] == b.memory_bytes


def test_a_tabular_estimate_counts_every_state_and_action():
    raw = {"name": "t", "env": {"id": "CartPole-v1", "max_episode_steps": 10},
           "features": {"kind": "bins", "bins": [3, 4, 5, 6], "low": [-1] * 4, "high": [1] * 4},
           "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "episodes": 7, "seeds": 3}
    _, configurations = expand(raw)
    spaces = [configuration_spaces(c.study) for c in configurations]
    b = estimate(configurations, spaces)
    assert {p.name: p.bytes for p in b.memory}["Q-tables"] == 2 * 3 * (2 * 3 * 4 * 5 * 6) * 8
    assert b.agent_steps == 3 * 7 * 10


def test_memory_is_checked_against_this_machine_and_the_override_replaces_it(tmp_path, monkeypatch):
    monkeypatch.setattr(budget, "available_memory", lambda: 1000)
    message = refused(["run", tiny_file(tmp_path), "--out", str(tmp_path / "r")])
    assert "of this machine's available memory" in message
    result = runner.invoke(app, ["run", tiny_file(tmp_path), "--out", str(tmp_path / "r"), "--no-plots"],
                           env={"TDLAB_MEMORY_LIMIT": "1GiB"})
    assert result.exit_code == 0, result.output
    message = refused(["run", tiny_file(tmp_path)], env={"TDLAB_MEMORY_LIMIT": "lots"})
    assert "TDLAB_MEMORY_LIMIT: expected a size" in message


def test_records_are_checked_against_the_free_disk_of_the_output_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(budget, "free_disk", lambda target: 10_000)
    message = refused(["run", tiny_file(tmp_path), "--out", str(tmp_path / "r")])
    assert "free on the disk of" in message and "choose another --out" in message
    assert not (tmp_path / "r").exists()
    monkeypatch.setenv("TDLAB_DISK_LIMIT", "none")
    assert runner.invoke(app, ["run", tiny_file(tmp_path), "--out", str(tmp_path / "r"), "--no-plots"]).exit_code == 0


def test_free_disk_is_measured_on_the_nearest_existing_folder(tmp_path):
    assert budget.free_disk(tmp_path / "not" / "yet" / "there") > 0


@pytest.mark.parametrize("text, expected", [("64GiB", 64 * 2**30), ("500GB", 500 * 10**9), ("2T", 2 * 10**12),
                                            ("1e6", 10**6), (" 12 mib ", 12 * 2**20)])
def test_sizes_are_read_as_people_write_them(text, expected):
    assert parse_size(text) == expected


@pytest.mark.parametrize("text", ["lots", "-1G", "12 parsecs", "1e999"])
def test_bad_sizes_are_refused(text):
    with pytest.raises(UserError):
        parse_size(text, "TDLAB_MEMORY_LIMIT")


def test_an_environment_without_a_step_cap_must_be_given_one(tmp_path):
    study = {"name": "cliff", "env": {"id": "CliffWalking-v1"}, "features": {"kind": "discrete"},
             "learner": {"kind": "tabular", "alpha": 0.5, "gamma": 1.0}, "exploration": {"epsilon": 0.0},
             "episodes": 3, "seeds": 2}
    with pytest.raises(UserError, match="env.max_episode_steps: CliffWalking-v1 has no step cap of its own"):
        prepare(study)
    # With a cap, a greedy agent that never reaches the goal ends every episode at the cap.
    study["env"]["max_episode_steps"] = 15
    results = tdlab.run(study)
    train = results.episodes[results.episodes["phase"] == "train"]
    assert len(train) == 6 and (train["length"] == 15).all()
    assert np.isfinite(results.summary["final_return_mean"]).all()


def test_more_snapshot_moments_than_the_limit_are_refused_by_the_schema():
    with pytest.raises(UserError, match="snapshots: List should have at most 10000 items"):
        prepare(tiny_linear_study(snapshots=[0] * 10_001))
