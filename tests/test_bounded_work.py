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
    message = refused(["run", str(study), "--out", str(tmp_path / "r")],
                      env={"TDLAB_MAX_WORK": "1000", "TDLAB_MAX_AGENT_STEPS": "none"})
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
    import ray  # the test extra installs it; --executor ray needs it to get this far

    no_agent_is_built(monkeypatch)
    # A `tdlab run` process starts without Ray; this one may hold the suite's local instance (tests share it).
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    message = refused(["run", str(study), "--out", str(tmp_path / "r"), "--executor", "ray", "--address", "auto"],
                      env={"RAY_ADDRESS": f"127.0.0.1:{closed_port()}"})
    assert "--address auto: no Ray cluster answers at RAY_ADDRESS=127.0.0.1:" in message
    assert not (tmp_path / "r").exists()


# ------------------------------------------------------------------ policies: exponents and memory
def tabular_policy(n_states: int, q_table) -> dict:
    return {"format": "tdlab-policy", "version": 1, "tdlab_version": "0", "env_id": "X", "study": "s", "agent": 0,
            "observation": ["x"], "n_actions": 3, "action_names": ["a", "b", "c"],
            "features": {"kind": "bins", "bins": [n_states], "low": [0.0], "high": [1.0]}, "q_table": q_table}


def polynomial_policy(exponents) -> dict:
    return {"format": "tdlab-policy", "version": 1, "tdlab_version": "0", "env_id": "X", "study": "s", "agent": 0,
            "observation": ["x", "y"], "n_actions": 2, "action_names": ["l", "r"],
            "features": {"kind": "polynomial", "exponents": exponents},
            "weights": [[0.5] * len(exponents), [-0.5] * len(exponents)]}


def test_a_polynomial_exponent_that_takes_a_minute_per_action_is_refused(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(polynomial_policy([[0, 0], [1, 0], [0, 10**9]])))
    started = time.monotonic()
    with pytest.raises(runtime.PolicyError, match=r"features\.exponents\[2\]\[1\]: must be at most 64"):
        runtime.Policy.load(path)
    assert time.monotonic() - started < 5
    highest = runtime.Policy.from_dict(polynomial_policy([[0, 0], [64, 0]]))
    assert highest.q_values([0.5, 0.0]) == [0.5 + 0.5 * 0.5 ** 64, -0.5 - 0.5 * 0.5 ** 64]
    with pytest.raises(UserError, match="features.order"):  # the study schema bounds the degree too
        expand({**tiny_linear_study(grid={}), "features": {"kind": "polynomial", "order": 10**9}}, [])


def peak_while(call) -> int:
    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_policy_file_is_read_in_a_few_times_its_size(tmp_path):
    """Worst case for the tables: one-character numbers (``0,``), 8 bytes each once read."""
    n = 60_000
    path = tmp_path / "big.json"
    path.write_text(json.dumps(tabular_policy(n, [[0, 0, 0]] * (n - 1) + [[0, 0, 1]]), separators=(",", ":")))
    size = path.stat().st_size
    policies = []
    peak = peak_while(lambda: policies.append(runtime.Policy.load(path)))
    assert peak <= 6 * size + (2 << 20), f"peak {peak:,} bytes for a file of {size:,}"
    assert policies[0].act([1.0]) == 2 and policies[0].act([0.5]) == 0 and policies[0].q_values([1.0]) == [0, 0, 1]


def test_values_outside_the_tables_are_bounded_before_they_are_parsed(tmp_path):
    data = tabular_policy(2, [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    data["notes"] = [0] * 1_000_000  # readers ignore other keys, but not at any size
    path = tmp_path / "hostile.json"
    path.write_text(json.dumps(data, separators=(",", ":")))
    size = path.stat().st_size
    refusals = []

    def load():
        with pytest.raises(runtime.PolicyError, match="JSON values outside its tables") as caught:
            runtime.Policy.load(path)
        refusals.append(str(caught.value))

    peak = peak_while(load)
    assert refusals and peak <= 6 * size + (2 << 20), f"peak {peak:,} bytes for a file of {size:,}"


def test_compact_tables_read_the_same_numbers_as_the_json_parser(tmp_path):
    import random

    rng = random.Random(3)
    n = 3000
    data = tabular_policy(n, [[rng.uniform(-1e3, 1e3), rng.random() * 1e-300, float(rng.randint(-9, 9))]
                              for _ in range(n)])
    data["label"] = 'a string that looks like a table: [[1, 2], [3, 4]] \\" ]] [['
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data, indent=2))  # white space around every row, as tdlab export writes it
    compact, plain = runtime.Policy.load(path), runtime.Policy.from_dict(json.loads(path.read_text()))
    assert compact.label == data["label"]
    for s in range(0, n, 7):
        x = (s + 0.5) / n
        assert compact.q_values([x]) == plain.q_values([x]) == data["q_table"][s]
    bad = dict(data, q_table=data["q_table"][:-1] + [[0.0, "1", 0.0]])
    path.write_text(json.dumps(bad))
    with pytest.raises(runtime.PolicyError, match=rf"q_table\[{n - 1}\]\[1\]: must be a number"):
        runtime.Policy.load(path)
