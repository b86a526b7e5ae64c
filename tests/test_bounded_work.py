"""Bounded work, not only bounded input (issue 20, point 5).

The run estimate covers the per-step cost that inputs control, step sizes and
exponents where the arithmetic explodes are bounded, a policy file is read in
memory proportional to its size, and a Ray address is checked before anything
runs.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import tracemalloc

import pytest
import yaml
from typer.testing import CliRunner

from tdlab import runtime
from tdlab.api import prepare
from tdlab.cli import app
from tdlab.engine import configuration_spaces
from tdlab.errors import UserError
from tdlab.executors import ray_address
from tdlab.experiment.budget import MAX_WORK, step_operations
from tdlab.experiment.study import expand

from conftest import tiny_linear_study

runner = CliRunner()


def no_agent_is_built(monkeypatch):
    import tdlab.api

    def refuse(*args, **kwargs):
        raise AssertionError("agents were built before the run was refused")

    monkeypatch.setattr(tdlab.api, "build_agents", refuse)


def refused(args: list[str], env: dict | None = None) -> str:
    result = runner.invoke(app, args, env=env)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    message = " ".join(result.output.split())
    assert message.startswith("error:") and len(message) <= 310, message
    return message


def operations(study: dict) -> tuple[int, str]:
    _, configurations = expand(study, [])
    c = configurations[0]
    return step_operations(c.study, configuration_spaces(c.study))


# ------------------------------------------------------------------ the estimate covers the work of a step
def test_a_ray_step_that_makes_one_step_take_hours_is_refused_naming_it(monkeypatch):
    no_agent_is_built(monkeypatch)
    message = refused(["run", "robot-collision-avoidance", "--set", "env.ray_step=1.0e-9"])
    assert "env.ray_step" in message and "3e+11 samples per ray" in message


def test_the_work_of_ray_marching_is_in_the_estimate_and_refused_over_the_limit(monkeypatch):
    no_agent_is_built(monkeypatch)
    message = refused(["run", "robot-collision-avoidance", "--set", "env.ray_step=0.003", "--episodes", "10000000"])
    assert "env.ray_step=0.003" in message and "operations" in message and "TDLAB_MAX_WORK" in message
    assert "agent-step" in message


def test_ray_samples_and_feature_families_drive_the_operations_of_a_step():
    robot = {"name": "r", "env": {"id": "tdlab/CollisionAvoidance-v0", "ray_step": 4.0},
             "features": {"kind": "bins", "preset": "thesis"}, "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9},
             "exploration": {"epsilon": 0.1}, "episodes": 2}
    coarse, _ = operations(robot)
    fine, keys = operations({**robot, "env": {"id": "tdlab/CollisionAvoidance-v0", "ray_step": 0.04}})
    assert fine - coarse == 3 * (7500 - 75) and keys.startswith("env.ray_step")
    poly = {**tiny_linear_study(grid={}), "features": {"kind": "polynomial", "order": 2}}
    low, _ = operations(poly)
    high, keys = operations({**poly, "features": {"kind": "polynomial", "order": 8}})
    assert high > 100 * low and keys == "features.order"
    fourier = {**tiny_linear_study(grid={}), "features": {"kind": "fourier", "order": 10}}
    assert operations(fourier)[0] > operations({**fourier, "features": {"kind": "fourier", "order": 2}})[0] * 100


def test_the_work_limit_can_be_set_and_turned_off(tmp_path, monkeypatch):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    message = refused(["run", str(study), "--out", str(tmp_path / "r")], env={"TDLAB_MAX_WORK": "1000"})
    assert "operations" in message and "TDLAB_MAX_WORK" in message and not (tmp_path / "r").exists()
    monkeypatch.setenv("TDLAB_MAX_WORK", "none")
    b = prepare(tiny_linear_study(grid={}, seeds=1, episodes=2)).budget
    assert 0 < b.work < MAX_WORK and b.step_work * b.agent_steps >= b.work
    assert "operations" in b.describe() and b.as_dict()["operations"] == b.work


# ------------------------------------------------------------------ a Ray address is checked first
def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_auto_with_a_recorded_cluster_that_is_gone_is_refused_at_once(tmp_path, monkeypatch):
    port = closed_port()
    (tmp_path / "ray").mkdir()
    (tmp_path / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{port}\n")
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    started = time.monotonic()
    with pytest.raises(UserError, match=rf"--address auto: no Ray cluster answers at auto \(127.0.0.1:{port}, "
                                        r"recorded in .*ray_current_cluster\)"):
        ray_address.check_reachable("auto")
    assert time.monotonic() - started < ray_address.REACH_SECONDS + 1


def test_ray_address_in_the_environment_is_the_address_that_is_checked(tmp_path, monkeypatch):
    port = closed_port()
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path))  # no record there
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    with pytest.raises(UserError, match=rf"at RAY_ADDRESS=127.0.0.1:{port}"):
        ray_address.check_reachable("auto")
    with pytest.raises(UserError, match=rf"ray://10.0.0.1:10001: no Ray cluster answers at RAY_ADDRESS="):
        ray_address.check_reachable("ray://10.0.0.1:10001")
    monkeypatch.delenv("RAY_ADDRESS")
    ray_address.check_reachable("auto")  # nothing recorded: left to Ray, which answers at once
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        ray_address.check_reachable(f"ray://127.0.0.1:{listening.getsockname()[1]}")  # something answers


def test_the_cli_refuses_an_unreachable_auto_before_building_anything(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    no_agent_is_built(monkeypatch)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    message = refused(["run", str(study), "--out", str(tmp_path / "r"), "--executor", "ray", "--address", "auto"],
                      env={"RAY_ADDRESS": f"127.0.0.1:{closed_port()}"})
    assert "--address auto: no Ray cluster answers at RAY_ADDRESS=127.0.0.1:" in message
    assert not (tmp_path / "r").exists()
