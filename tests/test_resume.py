"""Resuming an interrupted run, with either executor, ends with the uninterrupted run's folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import tdlab
from tdlab.api import execute, prepare
from tdlab.cli import app
from tdlab.executors import ExecutorOptions
from tdlab.executors.resume import LOCAL_PIECE, MANIFEST_FILE
from tdlab.experiment.study import read_study
from tdlab.results import rundir

from conftest import tiny_linear_study
from run_figures import assert_figures_agree
from run_folders import assert_same_run_folder, interrupt_after

runner = CliRunner()


def tiny_tabular_study() -> dict:
    return dict(read_study("mountaincar"), episodes=40, seeds=3, test_episodes=2, snapshots=[0, 1, "half", "end"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted runs' folders."""
    base = tmp_path_factory.mktemp("reference")
    tdlab.run(tiny_tabular_study(), out=base / "tabular")
    tdlab.run(tiny_linear_study(), out=base / "linear")
    return base


def kept_files(out: Path) -> list[str]:
    return sorted(p.name for p in (out / rundir.KEPT_DIR).iterdir())


@pytest.mark.parametrize("study", ["tabular", "linear"])
def test_a_local_run_resumes_from_its_last_block_to_the_uninterrupted_folder(reference, tmp_path, study):
    make = tiny_tabular_study if study == "tabular" else tiny_linear_study
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(make(), out=out, checkpoint_every=0, progress=interrupt_after(25))
    assert not rundir.is_run_folder(out) and rundir.holds_kept_work(out)
    assert kept_files(out) == [rundir.KEPT_MARKER, LOCAL_PIECE, MANIFEST_FILE, "study.yaml"]
    episodes = []
    results = tdlab.run(make(), out=out, resume=True, progress=lambda e, s: episodes.append(e))
    resumed = results.run["executor"]["resumed"]
    assert 0 < resumed["episodes"] < sum(episodes) and episodes[0] == resumed["episodes"]  # kept work not rerun
    assert sum(episodes) == len(results.episodes)  # the bar ends at the total
    assert_same_run_folder(reference / study, out)
    assert not (out / rundir.KEPT_DIR).exists()


def test_a_ray_run_keeps_finished_shards_cancels_the_rest_and_resumes(ray_instance, reference, tmp_path):
    out = tmp_path / "run"
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_tabular_study(), sort_keys=False))  # the key order of the reference

    def interrupt_when_a_shard_is_done(text: str) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        execute(prepare(str(study)), executor=ExecutorOptions("ray", shards=3), out=out,
                status=interrupt_when_a_shard_is_done)
    assert not rundir.is_run_folder(out)
    pieces = [name for name in kept_files(out) if name.startswith("agents-")]
    assert len(pieces) == 1
    deadline = time.monotonic() + 20  # Ctrl-C cancels the tasks still running
    while time.monotonic() < deadline and shard_workers():
        time.sleep(0.2)
    assert not shard_workers()
    resumed = runner.invoke(app, ["run", str(study), "--out", str(out), "--executor", "ray", "--shards", "3",
                                  "--resume"], env={"COLUMNS": "300"})
    assert resumed.exit_code == 0, resumed.output
    run = assert_figures_agree(resumed.output, out)  # the bar, the summary line, run.json: this resume's figures
    assert run["executor"]["resumed"]["finished_agents"] >= 1
    assert 0 < run["agent_steps_this_run"] < run["agent_steps"]
    assert len(run["executor"]["shards"]) == 3
    assert_same_run_folder(reference / "tabular", out)


def test_kept_work_moves_between_executors(ray_instance, reference, tmp_path):
    """A local run interrupted mid-block resumes on Ray, and kept Ray shards resume locally."""
    out = tmp_path / "local-then-ray"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(tiny_tabular_study(), out=out, checkpoint_every=0, progress=interrupt_after(10))
    tdlab.run(tiny_tabular_study(), out=out, resume=True, executor="ray", shards=2)
    assert_same_run_folder(reference / "tabular", out)

    out = tmp_path / "ray-then-local"
    with pytest.raises(KeyboardInterrupt):
        execute(prepare(tiny_tabular_study()), executor=ExecutorOptions("ray", shards=2), out=out,
                status=lambda text: (_ for _ in ()).throw(KeyboardInterrupt))
    tdlab.run(tiny_tabular_study(), out=out, resume=True)
    assert_same_run_folder(reference / "tabular", out)


def shard_workers() -> list[int]:
    """Processes running a shard task right now (Ray titles a busy worker after its task)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if (proc / "cmdline").read_bytes().startswith(b"ray::run_shard"):
                found.append(int(proc.name))
        except OSError:
            continue
    return found


@pytest.fixture
def interrupted(tmp_path):
    """A study file and the folder of its interrupted local run."""
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study()))
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(tiny_linear_study(), out=out, checkpoint_every=0, progress=interrupt_after(5))
    return study, out


@pytest.mark.parametrize("extra, named", [
    (["--seeds", "2"], "seeds=3 (seeds per configuration), this run asks for seeds=2"),
    (["--set", "seed=1"], "seed=7 (root seed), this run asks for seed=1"),
    (["--set", "learner.gamma=0.9"], "another study: learner.gamma (kept 0.99, now 0.9)"),
    (["--episodes", "31"], "another study: episodes (kept 30, now 31)"),
    (["--engine", "python"], "engine='6 compiled, 0 python' (engine), this run asks for engine='0 compiled, 6 python'"),
    (["--set", "description=another line"], None),  # changes no number: the resume goes on
])
def test_a_resume_of_other_work_is_refused_naming_the_difference(interrupted, extra, named):
    study, out = interrupted
    before = kept_files(out)
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--resume", "--no-plots", *extra],
                           env={"COLUMNS": "400"})
    if named is None:
        assert result.exit_code == 0, result.output
        assert rundir.is_run_folder(out)
        return
    assert result.exit_code == 2
    assert named in " ".join(result.output.split())
    assert kept_files(out) == before and not rundir.is_run_folder(out)


def test_a_resume_by_another_tdlab_version_is_refused(interrupted):
    study, out = interrupted
    manifest = out / rundir.KEPT_DIR / MANIFEST_FILE
    manifest.write_text(json.dumps({**json.loads(manifest.read_text()), "tdlab": "0.0.9"}))
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--resume"], env={"COLUMNS": "400"})
    assert result.exit_code == 2
    assert f"made by tdlab 0.0.9, this is tdlab {tdlab.__version__}" in " ".join(result.output.split())


def test_kept_work_is_neither_overwritten_by_mistake_nor_taken_for_a_run(interrupted):
    study, out = interrupted
    result = runner.invoke(app, ["run", str(study), "--out", str(out)], env={"COLUMNS": "400"})
    assert result.exit_code == 2 and "pass --resume to continue it" in " ".join(result.output.split())
    result = runner.invoke(app, ["plot", str(out)], env={"COLUMNS": "400"})
    assert result.exit_code == 2 and "an unfinished run" in " ".join(result.output.split())
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--resume", "--force"], env={"COLUMNS": "400"})
    assert result.exit_code == 2 and "choose one" in result.output
    assert rundir.holds_kept_work(out)
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--force", "--no-plots"])
    assert result.exit_code == 0 and rundir.is_run_folder(out) and not rundir.holds_kept_work(out)
    result = runner.invoke(app, ["run", str(study), "--out", str(out), "--resume"], env={"COLUMNS": "400"})
    assert result.exit_code == 2 and "a finished run folder; there is nothing to resume" in " ".join(result.output.split())


def test_ctrl_c_on_the_command_line_keeps_the_work_and_resume_finishes_it(tmp_path):
    """A real SIGINT to `tdlab run`, then `tdlab run --resume`: the folder of the uninterrupted run."""
    study = tmp_path / "study.yaml"
    # About 2 s of simulation: the SIGINT comes right after the first kept piece (0.2 s), well before the end.
    long_study = dict(tiny_tabular_study(), episodes=40_000)
    study.write_text(yaml.safe_dump(long_study))
    out = tmp_path / "run"
    command = [sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--no-plots"]
    env = {**os.environ, "COLUMNS": "200"}
    process = subprocess.Popen([*command, "--checkpoint-every", "0.2"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=env)
    piece = out / rundir.KEPT_DIR / LOCAL_PIECE
    deadline = time.monotonic() + 120
    while not piece.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert piece.exists(), "the run kept nothing before it ended"
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "--resume" in stderr and not rundir.is_run_folder(out)
    resumed = subprocess.run([*command, "--resume"], capture_output=True, text=True, env=env)
    assert resumed.returncode == 0, resumed.stderr
    uninterrupted = tmp_path / "uninterrupted"
    tdlab.run(str(study), out=uninterrupted, plots=False)  # the same file, so config.yaml keeps its key order
    assert_same_run_folder(uninterrupted, out)
    # One number for one thing: the summary line says the steps this resume simulated, at run.json's rate.
    run = json.loads((out / rundir.RUN_FILE).read_text())
    assert 0 < run["agent_steps_this_run"] < run["agent_steps"]
    assert run["agent_steps_per_second"] == round(run["agent_steps_this_run"] / run["simulation_seconds"], 1) or \
        abs(run["agent_steps_per_second"] * run["simulation_seconds"] - run["agent_steps_this_run"]) < 1e-3 * run[
            "agent_steps_this_run"]
    line = " ".join(resumed.stdout.split())
    assert (f"{run['agent_steps_this_run']:,} agent-steps in {run['simulation_seconds']:.1f} s of simulation "
            f"({run['agent_steps_per_second']:,.0f} per second) (of {run['agent_steps']:,} in all") in line, line
    assert_figures_agree(resumed.stderr + resumed.stdout, out)  # the bar's last figures are the same
