"""The Ray executor on a real local Ray instance: the same run folder as a local run, faults reported."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import tdlab
from tdlab.api import execute, prepare
from tdlab.errors import RunFailed
from tdlab.executors import ExecutorOptions
from tdlab.executors.shards import balanced_cuts, plan_shards
from tdlab.experiment.study import read_study
from tdlab.results import rundir

from conftest import tiny_linear_study
from run_figures import assert_figures_agree
from run_folders import assert_same_run_folder


def tiny_tabular_study() -> dict:
    """Tabular MountainCar, default vs shaped reward: snapshots, a per-episode statistic, random Q₀."""
    return dict(read_study("mountaincar"), episodes=12, seeds=3, test_episodes=2, snapshots=[0, 1, "half", "end"])


@pytest.fixture(scope="module")
def local_folders(tmp_path_factory):
    """Each study's run folder from the local engine (the reference)."""
    base = tmp_path_factory.mktemp("local")
    folders = {}
    for name, study in (("linear", tiny_linear_study()), ("tabular", tiny_tabular_study())):
        tdlab.run(study, out=base / name)
        folders[name] = base / name
    return folders


@pytest.mark.parametrize("shards", [1, 2, 5])
@pytest.mark.parametrize("study", ["linear", "tabular"])
def test_a_ray_run_writes_the_local_run_folder(ray_instance, local_folders, tmp_path, study, shards):
    make = tiny_linear_study if study == "linear" else tiny_tabular_study
    out = tmp_path / "ray"
    results = tdlab.run(make(), executor="ray", shards=shards, out=out)
    assert_same_run_folder(local_folders[study], out)
    executor = results.run["executor"]
    assert executor["executor"] == "ray" and executor["ray"] == ray_instance.__version__
    assert len(executor["shards"]) == shards
    covered = [a for s in executor["shards"] for a in range(s["agents"][0], s["agents"][1] + 1)]
    assert covered == list(range(len(results.agents)))  # contiguous shards in the global order
    assert all(s["threads"] == max(1, 2 // shards) for s in executor["shards"])  # threads = the task's CPUs
    assert executor["nodes"] and all(node["cpu"] for node in executor["nodes"])
    assert not (out / rundir.KEPT_DIR).exists()


def test_shards_are_contiguous_non_empty_and_balanced_by_cost():
    costs = np.array([8.0, 1, 1, 1, 1, 1, 1, 1, 1])
    cuts = balanced_cuts(costs, 2)
    assert [c.tolist() for c in cuts] == [[0], [1, 2, 3, 4, 5, 6, 7, 8]]
    for n in range(1, 12):
        cuts = balanced_cuts(np.ones(9), n)
        assert np.concatenate(cuts).tolist() == list(range(9)) and all(c.size for c in cuts)
        assert max(c.size for c in cuts) - min(c.size for c in cuts) <= 1

    # 400 random units per agent cost far more than a table: the linear agents get more shards.
    linear = tiny_linear_study(grid={}, seeds=2, features={"kind": "random_units", "scales": [1.0], "units_per_scale": 400})
    tabular = dict(read_study("mountaincar"), episodes=30, seeds=6, grid={}, env={"id": "MountainCar-v0",
                                                                             "max_episode_steps": 100})
    tabular["episodes"] = linear["episodes"]
    prepared_a, prepared_b = prepare(linear), prepare(tabular)
    agents = prepared_a.agents + prepared_b.agents
    compiled = prepared_a.compiled + prepared_b.compiled
    for k, agent in enumerate(agents):
        agent.index = k
    shards = plan_shards(agents, compiled, np.zeros(len(agents), dtype=np.int64), 2)
    assert [s.agents.tolist() for s in shards] == [[0], [1, 2, 3, 4, 5, 6, 7]]


def test_a_shard_that_raises_fails_the_run_naming_it(ray_instance, tmp_path):
    """A map file that a node cannot read: the shard holding that configuration fails, the run says which."""
    thesis = Path(tdlab.__file__).parent / "envs" / "maps" / "thesis.yaml"
    here, gone = tmp_path / "here.yaml", tmp_path / "gone.yaml"
    shutil.copy(thesis, here)
    shutil.copy(thesis, gone)
    study = dict(read_study("robot-collision-avoidance"), episodes=4, seeds=2, test_episodes=1,
                 env={"id": "tdlab/CollisionAvoidance-v0", "max_episode_steps": 30},
                 grid={"env.map": [str(here), str(gone)]})
    prepared = prepare(study)
    gone.unlink()  # after the driver read it, before the workers do
    out = tmp_path / "run"
    with pytest.raises(RunFailed) as failure:
        execute(prepared, executor=ExecutorOptions("ray", shards=2), out=out)
    message = str(failure.value)
    assert "shard 2 of 2 (agents 2–3: configuration 1" in message
    assert "gone.yaml" in message and "no map file found" in message
    assert "the 1 finished shard(s) are kept" in message
    assert not rundir.is_run_folder(out)  # nothing looks complete
    assert [p.name for p in (out / rundir.KEPT_DIR).glob("*.npz")] == ["agents-0000000-0000001.npz"]


def test_a_shard_whose_worker_is_killed_is_retried_and_the_run_is_unchanged(ray_instance, local_folders, tmp_path):
    """SIGKILL the worker process running a shard: Ray runs the shard again, the folder is the local one."""
    killed: list[int] = []

    def kill_a_shard_worker(episodes: int, steps: int) -> None:
        if killed:
            return
        for proc in Path("/proc").iterdir():
            try:
                title = (proc / "cmdline").read_bytes().split(b"\0")[0]
            except OSError:
                continue
            if title.startswith(b"ray::run_shard"):
                os.kill(int(proc.name), signal.SIGKILL)
                killed.append(int(proc.name))
                return

    study = tiny_tabular_study()
    study["episodes"] = 12_000  # ~2 s a shard: still running when the first progress report comes
    reference = tmp_path / "local"
    tdlab.run(study, out=reference, plots=False)
    out = tmp_path / "ray"
    tdlab.run(study, executor="ray", shards=2, out=out, progress=kill_a_shard_worker, plots=False)
    assert killed, "no running shard worker was found to kill"
    assert_same_run_folder(reference, out)


def test_without_ray_installed_the_ray_executor_is_a_one_line_error(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    code = ("import sys; sys.modules['ray'] = None\n"  # what an environment without Ray gives: ImportError
            "from tdlab.cli import main; sys.argv = ['tdlab'] + sys.argv[1:]; main()")
    result = subprocess.run([sys.executable, "-c", code, "run", str(study), "--out", str(tmp_path / "run"),
                             "--executor", "ray"], capture_output=True, text=True,
                            env={**os.environ, "COLUMNS": "300"})
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'tdlab[ray]'" in lines[0], result.stderr
    assert not (tmp_path / "run").exists()


def test_run_json_records_the_ray_provenance(ray_instance, tmp_path):
    out = tmp_path / "run"
    tdlab.run(tiny_linear_study(), executor="ray", shards=3, out=out)
    run = json.loads((out / rundir.RUN_FILE).read_text())
    executor = run["executor"]
    assert executor["ray"] == ray_instance.__version__ and executor["cluster_cpus"] == 2
    assert [s["shard"] for s in executor["shards"]] == [0, 1, 2]
    assert sum(s["n_agents"] for s in executor["shards"]) == run["agents"]
    assert sum(s["agent_steps"] for s in executor["shards"]) == run["agent_steps"]


@pytest.mark.parametrize("options, named", [
    (["--shards", "2"], "--shards: only with --executor ray"),
    (["--address", "auto"], "--address: only with --executor ray"),
    (["--executor", "ray", "--shards", "0"], "--shards: needs at least 1 (got 0)"),
    (["--executor", "ray", "--cpus-per-shard", "64"], "--cpus-per-shard: 64 is more than the largest node has (2)"),
    (["--executor", "dask"], "--executor: must be one of local, ray (got 'dask')"),
])
def test_bad_executor_options_exit_2_naming_the_option(ray_instance, tmp_path, options, named):
    from typer.testing import CliRunner

    from tdlab.cli import app

    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    result = CliRunner().invoke(app, ["run", str(study), "--out", str(tmp_path / "run"), *options],
                                env={"COLUMNS": "300"})
    assert result.exit_code == 2, result.output
    assert named in " ".join(result.output.split())
    assert not rundir.is_run_folder(tmp_path / "run")


def test_the_command_line_runs_on_ray_with_the_local_folder(ray_instance, local_folders, tmp_path):
    from typer.testing import CliRunner

    from tdlab.cli import app

    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(), sort_keys=False))  # the key order of the API's run
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(study), "--out", str(out), "--executor", "ray", "--shards", "4"],
                                env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert "on Ray" in result.output and "4/4 shards, 6/6 agents done" in result.output
    assert_same_run_folder(local_folders["linear"], out)
    # The bar's last figures, the summary line and run.json: one throughput, over one definition of seconds
    # (from the first shard simulating: Ray's start-up and the first compile are not simulation).
    run = assert_figures_agree(result.output, out)
    assert run["agent_steps_this_run"] == run["agent_steps"] == sum(s["agent_steps"] for s in run["executor"]["shards"])
    assert 0 < run["executor"]["startup_seconds"] < run["seconds"]


def test_python_path_agents_run_on_ray_with_the_local_results(ray_instance, tmp_path):
    """Agents of the python path (Gymnasium itself) run inside the shards too, with the same results."""
    study = dict(tiny_linear_study(), episodes=8)
    tdlab.run(study, engine="python", out=tmp_path / "local", plots=False)
    results = tdlab.run(study, engine="python", executor="ray", shards=3, out=tmp_path / "ray", plots=False)
    assert results.run["engine"] == ["python"]
    assert_same_run_folder(tmp_path / "local", tmp_path / "ray")


def test_an_address_where_no_cluster_answers_is_a_one_line_error(tmp_path):
    """Ray would retry for minutes; tdlab checks the address first (a fresh process: no Ray running in it)."""
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    result = subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(tmp_path / "run"),
                             "--executor", "ray", "--address", "127.0.0.1:1"], capture_output=True, text=True,
                            env={**os.environ, "COLUMNS": "300"}, timeout=120)
    assert result.returncode == 2
    assert "error: --address 127.0.0.1:1: no Ray cluster answers there" in result.stderr
    assert "Traceback" not in result.stderr and not rundir.is_run_folder(tmp_path / "run")


def test_env_import_reaches_the_ray_workers(ray_instance):
    """A user's own environment (``env.import``) runs on Ray tasks as it runs locally: every episode equal."""
    from test_spaces_and_imports import GRID_WALK

    study = {**GRID_WALK, "episodes": 30, "evaluation": {"every": 10, "episodes": 2}}
    local = tdlab.run(study)
    remote = tdlab.run(study, executor="ray", shards=2)
    assert remote.run["executor"]["executor"] == "ray"
    assert local.episodes.equals(remote.episodes)
    for key, w in local.learned.items():
        np.testing.assert_array_equal(w, remote.learned[key], err_msg=key)


def test_the_issue_11_rules_on_ray_shards_write_the_local_run_folder(ray_instance, tmp_path):
    """Double Q-learning's Q2 (an agent array) and the trace rules travel in shards and come back unchanged."""
    study = {"name": "rules-on-ray", "env": {"id": "CliffWalking-v1", "max_episode_steps": 60},
             "learner": {"kind": "tabular", "rule": "double_q", "alpha": 0.5, "gamma": 0.9},
             "exploration": {"epsilon": 0.2}, "episodes": 20, "seeds": 3, "test_episodes": 1,
             "cases": [{"label": "double"},
                       {"label": "sarsa-lambda", "learner.rule": "sarsa", "learner.lambda": 0.9,
                        "learner.traces": "replacing"},
                       {"label": "watkins", "learner.rule": "q_learning", "learner.lambda": 0.8}]}
    tdlab.run(study, out=tmp_path / "local")
    tdlab.run(study, executor="ray", shards=3, out=tmp_path / "ray")
    assert_same_run_folder(tmp_path / "local", tmp_path / "ray")
    learned = np.load(tmp_path / "ray" / "learned.npz")
    assert "0/w2" in learned and "3/w2" not in learned


def test_env_import_finds_a_module_in_the_drivers_folder_on_the_ray_workers(ray_instance, tmp_path, monkeypatch):
    """The folder the command runs in is importable on the workers too (they run in folders of their own)."""
    name = f"cwd_ray_envs_{abs(hash(str(tmp_path))) % 10**8}"
    (tmp_path / f"{name}.py").write_text(
        "import gymnasium as gym\n"
        f"gym.register('cwdray/{name}-v0', entry_point='gymnasium.envs.classic_control:CartPoleEnv', "
        "max_episode_steps=20)\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", str(tmp_path))])
    study = tiny_linear_study(env={"id": f"cwdray/{name}-v0", "import": name}, grid={}, seeds=2, episodes=3,
                              test_episodes=1)
    local = tdlab.run(study)
    remote = tdlab.run(study, executor="ray", shards=2)
    assert local.episodes.equals(remote.episodes)
