"""Destroying on purpose: every command that writes, aimed at a user's files, leaves them byte for byte.

Each case runs against a temporary home folder full of a user's things (a
``.git`` folder, notes, subfolders, the study file itself, a symbolic link to a
folder outside with files in it) with ``HOME`` and the current folder set to
it, hashes the whole tree before and after, and checks that every user file is
still there, unchanged, and that the message says what happened.
"""

from __future__ import annotations

import hashlib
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
from tdlab.cli import app
from tdlab.errors import UserError
from tdlab.experiment.study import read_study
from tdlab.results import rundir
from tdlab.results.lock import lock_file
from tdlab.results.results import Results

from conftest import tiny_linear_study

runner = CliRunner()
STUDY = tiny_linear_study(episodes=2, seeds=1, grid={}, test_episodes=1)


def tree(root: Path) -> dict[str, tuple]:
    """Every entry under ``root`` (links not followed): a file's hash, a link's target, a folder's presence."""
    found: dict[str, tuple] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            key = str(path.relative_to(root))
            if path.is_symlink():
                found[key] = ("link", os.readlink(path))
            elif path.is_dir():
                found[key] = ("folder",)
            elif not path.is_file():  # a pipe: reading it would wait for a writer
                found[key] = ("special", path.stat().st_mode)
            else:
                found[key] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
    return found


@pytest.fixture
def home(tmp_path, monkeypatch):
    """``tmp/home/project`` (the current folder) inside ``tmp/home`` (HOME), and ``tmp/outside`` a link points to."""
    outside = tmp_path / "outside"
    (outside / "deep").mkdir(parents=True)
    (outside / "precious.txt").write_text("not in the project, reached through a link")
    (outside / "deep" / "learning_curves.png").write_bytes(b"\x89PNG the user's own figure")
    user_home = tmp_path / "home"
    project = user_home / "project"
    (project / ".git" / "objects" / "ab").mkdir(parents=True)
    (project / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (project / ".git" / "objects" / "ab" / "cdef").write_bytes(os.urandom(64))
    (project / "thesis.tex").write_text("\\chapter{Years of work}")
    (project / "notes").mkdir()
    (project / "notes" / "ideas.md").write_text("# ideas")
    (project / "data").mkdir()
    (project / "data" / "measurements.csv").write_text("a,b\n1,2\n")
    (project / "linked").symlink_to(outside, target_is_directory=True)
    (project / "study.yaml").write_text(yaml.safe_dump(STUDY))
    (user_home / ".bashrc").write_text("export PATH")
    monkeypatch.setenv("HOME", str(user_home))
    monkeypatch.chdir(project)
    return tmp_path


def invoke(*args: str):
    return runner.invoke(app, list(args), env={"COLUMNS": "400"})


def refused_and_untouched(root: Path, *args: str) -> str:
    """Run the command; it must exit 2 without a traceback and leave the whole tree exactly as it was."""
    before = tree(root)
    result = invoke(*args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert tree(root) == before, "the refused command changed files"
    message = " ".join(result.output.split())
    for claim in ("run folder:", "wrote ", "figures:"):
        assert claim not in message, message  # a refusal never claims to have written anything
    return message


@pytest.mark.parametrize("out, named", [
    (".", "is the current folder"),
    ("", "is the current folder"),
    ("..", "holds the current folder"),
    ("../..", "holds the current folder"),
    ("linked/..", "holds the current folder"),  # the link's parent spelt through it: still the place above us
    ("/", "the root folder"),
])
@pytest.mark.parametrize("force", [[], ["--force"]])
def test_run_never_writes_over_the_current_folder_its_ancestors_or_root(home, out, named, force):
    message = refused_and_untouched(home, "run", "study.yaml", "--out", out, "--no-plots", *force)
    assert named in message and "nothing was written" not in message


def test_run_never_writes_over_the_home_folder(home, monkeypatch):
    monkeypatch.chdir(home / "outside")  # home is not above the current folder here
    message = refused_and_untouched(home, "run", str(home / "home" / "project" / "study.yaml"), "--out",
                                    str(home / "home"), "--force", "--no-plots")
    assert "is your home folder" in message


def test_run_refuses_a_home_or_current_folder_reached_through_a_link(home):
    (home / "home" / "project" / "notes" / "up").symlink_to(home / "home", target_is_directory=True)
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "notes/up/project", "--force")
    assert "is the current folder" in message


def test_force_refuses_a_folder_holding_files_tdlab_did_not_write(home, monkeypatch):
    project = home / "home" / "project"
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "notes", "--force", "--no-plots")
    assert "did not write (ideas.md)" in message and "nothing was changed" in message
    # The project itself from its parent: named by its first foreign entries.
    message = refused_and_untouched(home, "run", "study.yaml", "--out", str(project), "--force")
    assert "is the current folder" in message
    monkeypatch.chdir(home)
    message = refused_and_untouched(home, "run", str(project / "study.yaml"), "--out", str(project), "--force")
    assert "did not write (.git/, data/, linked@ and 3 more)" in message


def test_force_refuses_a_link_to_a_folder_and_never_follows_it(home):
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "linked", "--force", "--no-plots")
    assert "is a symbolic link" in message
    (home / "home" / "project" / "dangling").symlink_to(home / "nowhere")
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "dangling", "--no-plots")
    assert "is a symbolic link" in message


def test_force_replaces_a_tdlab_run_folder_but_not_one_the_user_put_things_in(home):
    project = home / "home" / "project"
    first = invoke("run", "study.yaml", "--out", "runs/a", "--no-plots")
    assert first.exit_code == 0, first.output
    assert json.loads((project / "runs" / "a" / rundir.RUN_FILE).read_text())[rundir.SIGNATURE_KEY] == rundir.SIGNATURE
    (project / "runs" / "a" / "my-notes.txt").write_text("about this run")
    (project / "runs" / "a" / "out").symlink_to(home / "outside", target_is_directory=True)
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "runs/a", "--force", "--no-plots")
    assert "did not write (my-notes.txt, out@)" in message
    (project / "runs" / "a" / "my-notes.txt").unlink()
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "runs/a", "--force", "--no-plots")
    assert "did not write (out@)" in message
    (project / "runs" / "a" / "out").unlink()
    before = tree(home)
    forced = invoke("run", "study.yaml", "--out", "runs/a", "--force")
    assert forced.exit_code == 0, forced.output
    after = tree(home)
    mine = {k: v for k, v in before.items() if not k.startswith("home/project/runs")}
    assert {k: after.get(k) for k in mine} == mine
    assert (project / "runs" / "a" / "plots" / "learning_curves.png").is_file()
    assert not [p for p in (project / "runs").iterdir() if p.name != "a"]  # no lock file, no staging folder left


def test_a_run_folder_without_tdlab_s_signature_is_not_replaced(home):
    project = home / "home" / "project"
    assert invoke("run", "study.yaml", "--out", "runs/a", "--no-plots").exit_code == 0
    run_json = project / "runs" / "a" / rundir.RUN_FILE
    record = json.loads(run_json.read_text())
    del record[rundir.SIGNATURE_KEY]
    run_json.write_text(json.dumps(record))  # a copy someone made, or a folder that only looks like a run
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "runs/a", "--force", "--no-plots")
    assert "did not write (agents.csv, config.yaml, episodes.parquet and 3 more)" in message


def test_the_python_api_follows_the_same_rules(home):
    project = home / "home" / "project"
    before = tree(home)
    for out in (".", "", "..", str(home / "home"), "notes", "linked", str(project)):
        with pytest.raises(UserError):
            tdlab.run(STUDY, out=out, force=True, plots=False)
    results = tdlab.run(STUDY)
    for out in (".", "notes", "linked"):
        with pytest.raises(UserError):
            results.save(out, force=True, plots=False)
    assert tree(home) == before
    results.save("runs/b", plots=False)
    results.save("runs/b", force=True, plots=False)  # tdlab's own folder: replaced
    assert rundir.is_signed_run_folder(project / "runs" / "b")


def test_plot_replaces_only_tdlab_s_figures(home):
    project = home / "home" / "project"
    assert invoke("run", "study.yaml", "--out", "run", "--no-plots").exit_code == 0
    plots = project / "run" / rundir.PLOTS_DIR
    plots.symlink_to(home / "outside" / "deep", target_is_directory=True)
    assert "is a symbolic link" in refused_and_untouched(home, "plot", "run")
    plots.unlink()
    plots.mkdir()
    (plots / "learning_curves.png").symlink_to(home / "outside" / "deep" / "learning_curves.png")
    assert "learning_curves.png@" in refused_and_untouched(home, "plot", "run")
    (plots / "learning_curves.png").unlink()
    (plots / "final_returns.png").mkdir()
    assert "final_returns.png/" in refused_and_untouched(home, "plot", "run")
    (plots / "final_returns.png").rmdir()
    (plots / "my-sketch.txt").write_text("kept")
    drawn = invoke("plot", "run")
    assert drawn.exit_code == 0, drawn.output
    assert (plots / "my-sketch.txt").read_text() == "kept" and (plots / "learning_curves.png").stat().st_size > 1000


@pytest.mark.parametrize("command, name", [
    (["export", "--agent", "0"], "policy.json"),
    (["report"], "report.html"),
    (["render", "--agent", "0"], "video.gif"),
])
def test_file_writers_replace_only_a_regular_file(home, command, name):
    """--force on a file: never a folder, a link, or what a link points to; refused before any work."""
    project = home / "home" / "project"
    head, extra = command[0], command[1:]
    folder = project / "notes"  # any folder: the refusals come before the run folder is read
    (project / name).symlink_to(home / "outside" / "precious.txt")
    message = refused_and_untouched(home, head, str(folder), *extra, "--out", name, "--force")
    assert "is a symbolic link" in message
    (project / name).unlink()
    (project / name).mkdir()
    (project / name / "inside.txt").write_text("mine")
    assert "is a folder" in refused_and_untouched(home, head, str(folder), *extra, "--out", name, "--force")
    (project / name / "inside.txt").unlink()
    (project / name).rmdir()
    os.mkfifo(project / name)
    assert "not a regular file" in refused_and_untouched(home, head, str(folder), *extra, "--out", name, "--force")


# ---------------------------------------------------------------------------- one writer per folder
HOLDER = """
import sys, time
from tdlab.results.lock import folder_lock
with folder_lock(sys.argv[1], command="tdlab run held-by-test"):
    print("held", flush=True)
    time.sleep(600)
"""


def _env() -> dict:
    return {**os.environ, "COLUMNS": "400"}


def test_a_second_run_on_a_held_folder_is_refused_and_a_killed_holder_leaves_no_lock(tmp_path):
    out = tmp_path / "run"
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(STUDY))
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True, env=_env())
    try:
        assert holder.stdout.readline().strip() == "held"
        command = [sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--no-plots"]
        for extra in ([], ["--force"], ["--resume"]):
            second = subprocess.run([*command, *extra], capture_output=True, text=True, env=_env(), timeout=120)
            assert second.returncode == 2, second.stderr
            message = " ".join(second.stderr.split())
            assert f"another tdlab run is writing this folder (pid {holder.pid}," in message, message
            assert "tdlab run held-by-test" in message and "Traceback" not in message
        with pytest.raises(UserError, match=f"pid {holder.pid}"):
            tdlab.run(STUDY, out=out, force=True, plots=False)
        assert not out.exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert lock_file(out).exists()  # the killed holder could not remove its file, but its lock died with it
    again = subprocess.run([*command, "--force"], capture_output=True, text=True, env=_env(), timeout=300)
    assert again.returncode == 0, again.stderr
    assert rundir.is_signed_run_folder(out) and not lock_file(out).exists()


def test_two_real_runs_on_one_folder_the_second_is_refused_at_once(tmp_path):
    out = tmp_path / "run"
    study = tmp_path / "study.yaml"
    long_study = dict(read_study("mountaincar"), episodes=3_000_000, seeds=1, test_episodes=0, record={"every": 1000})
    study.write_text(yaml.safe_dump(long_study))  # minutes of training: killed as soon as the second is refused
    command = [sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--no-plots",
               "--checkpoint-every", "3600"]
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and first.poll() is None:
            if lock_file(out).is_file() and f'"pid": {first.pid}' in lock_file(out).read_text():
                break
            time.sleep(0.1)
        else:
            pytest.fail("the first run never took the lock")
        second = subprocess.run([*command, "--force"], capture_output=True, text=True, env=_env(), timeout=120)
        assert first.poll() is None, "the first run ended before the second was refused (make it longer)"
        assert second.returncode == 2, second.stderr
        assert f"(pid {first.pid}, started" in " ".join(second.stderr.split())
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()


# ---------------------------------------------------------------------------- what a killed write leaves
def test_the_next_run_tidies_a_killed_final_write_and_nothing_else(tmp_path):
    out = tmp_path / "run"
    partial = tmp_path / ".run.partial-abcd1234"  # a staging folder, killed while episodes.parquet was written
    (partial / rundir.PLOTS_DIR).mkdir(parents=True)
    (partial / rundir.STAGE_MARKER).write_text("")
    (partial / rundir.CONFIG_FILE).write_text("name: tiny")
    (partial / rundir.EPISODES_FILE).write_bytes(b"PAR1 half")
    not_ours = [tmp_path / ".run.partial-mine", tmp_path / ".run.partial-zzzz9999", tmp_path / ".other.partial-abcd1234"]
    for folder in not_ours:
        folder.mkdir()
        (folder / "thesis.tex").write_text("mine")
    linked = tmp_path / ".run.partial-link0000"
    linked.mkdir()
    (linked / rundir.STAGE_MARKER).write_text("")
    (linked / "away").symlink_to(not_ours[0], target_is_directory=True)
    mine = {k: v for k, v in tree(tmp_path).items() if not k.startswith(".run.partial-abcd1234")}
    tdlab.run(STUDY, out=out, plots=False)
    assert not partial.exists() and rundir.is_signed_run_folder(out)
    after = tree(tmp_path)
    assert {k: after.get(k) for k in mine} == mine  # the user's look-alikes, and one holding a link, stay


def test_a_folder_set_aside_just_before_the_new_one_arrived_is_put_back(tmp_path):
    """Killed between the two renames of the final write: the kept work is back in place, so --resume works."""
    out = tmp_path / "run"
    aside = tmp_path / ".run.replaced-abcd1234"
    kept = rundir.mark_kept_work(aside / rundir.KEPT_DIR)
    (kept / "manifest.json").write_text("{}")
    stage = tmp_path / ".run.partial-efgh5678"
    stage.mkdir()
    (stage / rundir.RUN_FILE).write_text("{}")
    with rundir.sole_writer(out):
        pass
    assert (out / rundir.KEPT_DIR / "manifest.json").read_text() == "{}"
    assert not aside.exists() and not stage.exists()


def test_removing_tdlab_s_own_folder_never_follows_a_link_inside(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "precious.txt").write_text("mine")
    kept = rundir.mark_kept_work(tmp_path / "run" / rundir.KEPT_DIR)
    (kept / "link").symlink_to(outside, target_is_directory=True)
    assert rundir.foreign_entries(tmp_path / "run") == [rundir.KEPT_DIR + "/"]  # a link inside: not tdlab's
    rundir.remove_owned(tmp_path / "run")
    assert (outside / "precious.txt").read_text() == "mine"


def test_force_discards_tdlab_s_kept_work_but_not_a_look_alike(home):
    project = home / "home" / "project"
    fake = project / "fake" / rundir.KEPT_DIR
    fake.mkdir(parents=True)
    (fake / "manifest.json").write_text("{}")  # a folder of that name, without tdlab's marker
    message = refused_and_untouched(home, "run", "study.yaml", "--out", "fake", "--force", "--no-plots")
    assert f"did not write ({rundir.KEPT_DIR}/)" in message
    calls = [0]

    def interrupt(done: int, steps: int) -> None:  # Ctrl-C in the fifth block of episodes
        calls[0] += 1
        if calls[0] == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tdlab.run(tiny_linear_study(), out="kept", checkpoint_every=0, progress=interrupt, plots=False)
    assert rundir.holds_own_kept_work(project / "kept")
    forced = invoke("run", "study.yaml", "--out", "kept", "--force", "--no-plots")
    assert forced.exit_code == 0, forced.output
    assert rundir.is_signed_run_folder(project / "kept") and not rundir.holds_kept_work(project / "kept")
