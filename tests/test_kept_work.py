"""A finished simulation is never lost: whatever fails after it, its work stays kept and --resume writes the folder.

Also: damaged kept work is refused in one line naming the file, and SIGTERM
stops a run like Ctrl-C (the --resume hint, exit 143).  The real-process kill
tests are in tests/test_kill_resume.py.
"""

from __future__ import annotations

import errno
import os
import signal

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import tdlab
import tdlab.plots
import tdlab.results.results as results_module
from tdlab.cli import app
from tdlab.errors import FiguresFailed, WorkKept
from tdlab.executors.resume import LOCAL_PIECE, MANIFEST_FILE
from tdlab.results import rundir

from conftest import tiny_linear_study
from run_folders import assert_same_run_folder, interrupt_after

runner = CliRunner()
COLUMNS = {"COLUMNS": "400"}


def small_study() -> dict:
    return tiny_linear_study(episodes=12, seeds=2)


@pytest.fixture(scope="module")
def study_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "study.yaml"
    path.write_text(yaml.safe_dump(small_study()))
    return path


@pytest.fixture(scope="module")
def reference(study_file, tmp_path_factory):
    """The uninterrupted run's folder, with and without figures."""
    base = tmp_path_factory.mktemp("reference")
    tdlab.run(str(study_file), out=base / "plain", plots=False)
    tdlab.run(str(study_file), out=base / "figures")
    return base


def one_line(text: str) -> str:
    return " ".join(text.split())


def full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def cli_run(study_file, out, *extra):
    return runner.invoke(app, ["run", str(study_file), "--out", str(out), "--no-plots", *extra], env=COLUMNS)


def assert_only_kept_work(out):
    assert rundir.holds_kept_work(out) and not rundir.is_run_folder(out)
    assert not list(out.parent.glob(f".{out.name}.partial-*"))  # the staged files are gone


def assert_resumes_without_simulating(study_file, out, reference_folder, monkeypatch, plots=False):
    """``--resume`` of a finished simulation's kept work: no agent-step, the uninterrupted folder."""
    import tdlab.executors.local as local

    def no_simulation(*args, **kwargs):
        raise AssertionError("the resume simulated again")

    monkeypatch.setattr(local, "run_local", no_simulation)
    steps = []
    results = tdlab.run(str(study_file), out=out, resume=True, plots=plots, progress=lambda e, s: steps.append(s))
    assert sum(steps) == 0
    executor = results.run["executor"]
    assert executor["nothing_left_to_run"] and executor["resumed"]["finished_agents"] == len(results.agents)
    assert_same_run_folder(reference_folder, out)
    assert not rundir.holds_kept_work(out)


def test_a_full_disk_in_the_final_write_keeps_the_simulation_and_says_so(study_file, reference, tmp_path,
                                                                          monkeypatch):
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(results_module.np, "savez_compressed", full_disk)  # learned.npz, inside the staged write
        result = cli_run(study_file, out, "--checkpoint-every", "3600")  # no checkpoint is due before the end
    text = one_line(result.output)
    assert result.exit_code == 1, text
    assert "writing the run folder failed (No space left on device" in text
    assert f"kept in {out / rundir.KEPT_DIR}" in text and "same command and --resume" in text
    assert "nothing was written" not in text and "Traceback" not in text
    assert len(text[text.index("run failed:"):]) <= 320  # one short message (the 300 of the text and its tag)
    assert_only_kept_work(out)
    assert LOCAL_PIECE in os.listdir(out / rundir.KEPT_DIR)  # kept when the simulation ended, not on a timer
    result = cli_run(study_file, out, "--resume")
    assert result.exit_code == 0, result.output
    assert_same_run_folder(reference / "plain", out)


def test_the_python_api_raises_a_kept_work_error_and_a_resume_does_no_agent_step(study_file, reference, tmp_path,
                                                                                  monkeypatch):
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(results_module.np, "savez_compressed", full_disk)
        with pytest.raises(WorkKept) as raised:
            tdlab.run(str(study_file), out=out, plots=False, checkpoint_every=3600)
    assert "No space left on device" in str(raised.value) and "resume=True" in str(raised.value)
    assert raised.value.kept == out / rundir.KEPT_DIR
    assert_only_kept_work(out)
    assert_resumes_without_simulating(study_file, out, reference / "plain", monkeypatch)


def test_a_failure_while_gathering_the_results_keeps_the_simulation(study_file, reference, tmp_path, monkeypatch):
    import tdlab.api as api

    def broken(*args, **kwargs):
        raise RuntimeError("a statistic could not be computed")

    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(api, "summary_table", broken)
        result = cli_run(study_file, out, "--checkpoint-every", "3600")
    text = one_line(result.output)
    assert result.exit_code == 1, text
    assert "gathering the results failed (RuntimeError: a statistic could not be computed)" in text
    assert "--resume" in text
    assert_only_kept_work(out)
    assert_resumes_without_simulating(study_file, out, reference / "plain", monkeypatch)


def test_a_failure_in_the_figures_keeps_the_written_folder_and_tdlab_plot_draws_them(study_file, reference, tmp_path,
                                                                                     monkeypatch):
    def broken(results, folder):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "learning_curves.png").write_bytes(b"half a figure")
        raise RuntimeError("the plotting library broke")

    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(tdlab.plots, "plot_results", broken)
        result = runner.invoke(app, ["run", str(study_file), "--out", str(out)], env=COLUMNS)
        text = one_line(result.output)
        assert result.exit_code == 1, text
        assert "final performance per configuration" in text and f"run folder: {out}" in text
        assert "drawing its figures failed (RuntimeError: the plotting library broke)" in text
        assert f"tdlab plot {out}" in text
        assert rundir.is_run_folder(out) and not rundir.holds_kept_work(out)
        assert not (out / rundir.PLOTS_DIR).exists()  # no half-drawn figure left
        with pytest.raises(FiguresFailed):
            tdlab.run(str(study_file), out=tmp_path / "api")
        assert rundir.is_run_folder(tmp_path / "api")
    assert runner.invoke(app, ["plot", str(out)]).exit_code == 0
    assert_same_run_folder(reference / "figures", out)


def test_an_interrupt_while_drawing_says_the_folder_is_written(study_file, tmp_path, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tdlab.plots, "plot_results", interrupt)
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(study_file), "--out", str(out)], env=COLUMNS)
    text = one_line(result.output)
    assert result.exit_code == 130
    assert "while drawing the figures" in text and f"tdlab plot {out}" in text
    assert "no run folder was written" not in text
    assert rundir.is_run_folder(out) and not (out / rundir.PLOTS_DIR).exists()


def test_sigterm_stops_a_run_like_ctrl_c_and_leaves_the_default_handler_after(study_file, reference, tmp_path):
    out = tmp_path / "run"
    calls = [0]

    def terminate(episodes, steps):
        calls[0] += 1
        if calls[0] == 3:
            os.kill(os.getpid(), signal.SIGTERM)

    # The CLI's run with a progress callback that sends SIGTERM to this very process mid-simulation.
    import tdlab.api as api

    execute = api.execute

    def execute_with(prepared, progress=None, **kwargs):
        def both(episodes, steps):
            progress(episodes, steps)
            terminate(episodes, steps)

        return execute(prepared, both, **kwargs)

    previous = signal.getsignal(signal.SIGTERM)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(api, "execute", execute_with)
        result = cli_run(study_file, out, "--checkpoint-every", "0")
    text = one_line(result.output)
    assert result.exit_code == 143, text
    assert "stopped by SIGTERM: no run folder was written" in text
    assert f"kept in {out / rundir.KEPT_DIR}" in text and "--resume" in text
    assert signal.getsignal(signal.SIGTERM) is previous  # installed only while the run ran
    assert_only_kept_work(out)
    result = cli_run(study_file, out, "--resume")
    assert result.exit_code == 0, result.output
    assert_same_run_folder(reference / "plain", out)


# ------------------------------------------------------------------ damaged kept work
@pytest.fixture
def interrupted(study_file, tmp_path):
    """The folder of an interrupted run: local.npz, its manifest and its record parts."""
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        tdlab.run(str(study_file), out=out, checkpoint_every=0, progress=interrupt_after(4))
    assert (out / rundir.KEPT_DIR / LOCAL_PIECE).is_file()
    assert list((out / rundir.KEPT_RECORDS_DIR).glob("part-*.parquet"))
    return out


def truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def damage(out, how: str):
    kept = out / rundir.KEPT_DIR
    if how == "truncated local.npz":
        target = kept / LOCAL_PIECE
        truncate(target)
    elif how == "empty local.npz":
        target = kept / LOCAL_PIECE
        target.write_bytes(b"")
    elif how == "garbage record part":
        target = sorted((out / rundir.KEPT_RECORDS_DIR).glob("part-*.parquet"))[0]
        target.write_bytes(b"not parquet at all " * 20)
    elif how == "missing record part":
        target = sorted((out / rundir.KEPT_RECORDS_DIR).glob("part-*.parquet"))[0]
        target.unlink()
    elif how == "garbage manifest":
        target = kept / MANIFEST_FILE
        target.write_text("[1, 2")
    elif how == "manifest not a mapping":
        target = kept / MANIFEST_FILE
        target.write_text("[1, 2]")
    elif how == "no manifest":
        target = kept / MANIFEST_FILE
        target.unlink()
    else:  # an array of another length than the agents
        target = kept / LOCAL_PIECE
        with np.load(target) as data:
            arrays = {k: data[k] for k in data.files}
        arrays["next_episode"] = arrays["next_episode"][:1]
        np.savez(target, **arrays)
    return target


@pytest.mark.parametrize("how", ["truncated local.npz", "empty local.npz", "garbage record part",
                                 "missing record part", "garbage manifest", "manifest not a mapping", "no manifest",
                                 "inconsistent local.npz"])
def test_damaged_kept_work_is_refused_in_one_line_naming_the_file(study_file, interrupted, how):
    out = interrupted
    target = damage(out, how)
    before = sorted(p.name for p in (out / rundir.KEPT_DIR).iterdir())
    result = cli_run(study_file, out, "--resume")
    text = one_line(result.output)
    assert result.exit_code == 2, text
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert f"the kept file {target} is damaged" in text and "--force" in text and "start over" in text
    assert "Traceback" not in text and "Aborted" not in text
    assert len(text[text.index("error:"):]) <= 310  # one message (300 characters and its tag)
    assert sorted(p.name for p in (out / rundir.KEPT_DIR).iterdir()) == before  # refused: nothing touched
    result = cli_run(study_file, out, "--force")
    assert result.exit_code == 0 and rundir.is_run_folder(out)


def test_a_ray_run_whose_folder_fails_resumes_locally_without_simulating(ray_instance, study_file, reference,
                                                                         tmp_path, monkeypatch):
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(results_module.np, "savez_compressed", full_disk)
        with pytest.raises(WorkKept):
            tdlab.run(str(study_file), out=out, plots=False, executor="ray", shards=2)
    assert_only_kept_work(out)
    assert len(list((out / rundir.KEPT_DIR).glob("agents-*.npz"))) == 2  # every shard kept as it finished
    assert_resumes_without_simulating(study_file, out, reference / "plain", monkeypatch)
