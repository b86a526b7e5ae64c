"""The output folder: a study's name never leads outside runs/, and an unwritable --out is refused before training."""

from __future__ import annotations

import os

import yaml
from typer.testing import CliRunner

from tdlab.cli import app
from tdlab.results.target import default_folder, folder_name

from conftest import tiny_linear_study

runner = CliRunner()


def test_a_study_name_becomes_one_safe_folder_name():
    assert folder_name("lab7-linear-cartpole") == "lab7-linear-cartpole"
    assert folder_name("/home/user") == "home-user"
    assert folder_name("../../etc") == "etc"
    assert folder_name("Study 1: α sweep") == "Study-1-sweep"
    assert folder_name("...") == "study" and len(folder_name("x" * 10_000)) == 100
    assert default_folder("/tmp/evil").parts == ("runs", "tmp-evil")


def test_the_default_run_folder_stays_inside_runs_whatever_the_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    outside = tmp_path / "precious"
    outside.mkdir()
    (outside / "thesis.tex").write_text("years of work")
    study = tiny_linear_study(name=str(outside), episodes=2, seeds=1, grid={})
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(study))
    result = runner.invoke(app, ["run", "s.yaml", "--force", "--no-plots"])
    assert result.exit_code == 0, result.output
    assert (outside / "thesis.tex").read_text() == "years of work"
    assert (tmp_path / "runs" / folder_name(str(outside)) / "summary.csv").is_file()


def refused(args):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    return result.output


def test_an_output_folder_that_cannot_be_written_is_refused_before_training(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(episodes=2, seeds=1)))
    long = tmp_path / ("b" * 300)
    assert "too long for this file system" in refused(["run", str(study), "--out", str(long)])
    assert "is a file, not a folder" in refused(["run", str(study), "--out", str(study / "x")])
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert "is not writable" in refused(["run", str(study), "--out", str(locked / "run")])
    assert not list(tmp_path.glob(".*partial*"))


def test_a_failure_to_write_the_run_folder_is_one_message_and_leaves_only_the_kept_work(tmp_path, monkeypatch):
    import tdlab.results.results as results_module
    from tdlab.results import rundir

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results_module.np, "savez_compressed", full_disk)
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(episodes=2, seeds=1)))
    result = runner.invoke(app, ["run", str(study), "--out", str(tmp_path / "run"), "--no-plots"])
    assert result.exit_code == 1 and isinstance(result.exception, SystemExit), result.output
    output = " ".join(result.output.split())
    assert "writing the run folder failed (No space left on device)" in output and "--resume" in output
    assert "nothing was written" not in output  # the kept work stays, and the message says where
    assert not rundir.is_run_folder(tmp_path / "run") and rundir.holds_kept_work(tmp_path / "run")
    assert not list(tmp_path.glob(".*partial*"))


def test_an_output_folder_whose_name_looks_like_markup_is_printed_as_it_is(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(episodes=2, seeds=1, grid={})))
    out = tmp_path / "a[/]b [bold]"
    result = runner.invoke(app, ["run", str(study), "--out", str(out)], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert f"run folder: {out}" in result.output and (out / "summary.csv").is_file()
    redraw = runner.invoke(app, ["plot", str(out)], env={"COLUMNS": "300"})
    assert redraw.exit_code == 0 and str(out / "plots" / "learning_curves.png") in redraw.output
