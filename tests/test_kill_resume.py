"""Real `tdlab run` processes killed with SIGKILL (no handler runs) at several moments, then `--resume`.

The moments: during the simulation after a checkpoint; right after the
simulation (its final state kept, nothing written yet); inside the final write
(some files staged).  Each resume ends in the folder of an uninterrupted run.
The last two moments are reached exactly with the test-only environment
variable ``TDLAB_TEST_PAUSE_AT`` (:func:`tdlab.stopping.pause_for_test`): the
process says so on stderr and sleeps until it is killed.  SIGTERM, which runs
tdlab's handler, is sent to a real process too (exit 143 and the hint).  That
a fresh run keeps its final state before it writes anything is checked
without a process in tests/test_kept_work.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import tdlab
from tdlab.executors.resume import LOCAL_PIECE
from tdlab.experiment.study import read_study
from tdlab.results import rundir
from tdlab.stopping import PAUSE_VARIABLE

from run_folders import assert_same_run_folder

#: CI's second command runs this module (real processes killed at every moment of a run: no faster
#: equivalent; pyproject.toml, marker ``ci``).
pytestmark = pytest.mark.ci

#: Long enough (about two seconds of simulation since the engine of issue 23) that checkpoints come well before the end.
STUDY = dict(read_study("mountaincar"), episodes=60_000, seeds=2, test_episodes=2, snapshots=[0, "half", "end"])


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("kill") / "study.yaml"
    path.write_text(yaml.safe_dump(STUDY))
    return path


@pytest.fixture(scope="module")
def uninterrupted(study_file, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("uninterrupted") / "run"
    tdlab.run(str(study_file), out=out, plots=False)  # the same file, so config.yaml keeps its key order
    return out


def start(study_file: Path, out: Path, *extra: str, pause: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "COLUMNS": "200"}
    env.pop(PAUSE_VARIABLE, None)
    if pause is not None:
        env[PAUSE_VARIABLE] = pause
    return subprocess.Popen([sys.executable, "-m", "tdlab.cli", "run", str(study_file), "--out", str(out),
                             "--no-plots", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)


def wait_for(condition, process: subprocess.Popen, seconds: float = 120) -> None:
    deadline = time.monotonic() + seconds
    while not condition() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if not condition():
        process.kill()
        _, stderr = process.communicate()
        raise AssertionError(f"the moment never came (exit {process.returncode}): {stderr[-500:]}")


def kill_when_paused(process: subprocess.Popen, moment: str) -> None:
    """Read stderr until the pause line of ``moment``, then SIGKILL the process."""
    line = ""
    for line in process.stderr:
        if f"tdlab test pause: {moment}" in line:
            break
    else:
        process.wait()
        raise AssertionError(f"no pause at {moment} (exit {process.returncode}); last line: {line!r}")
    process.kill()
    process.communicate()
    assert process.returncode == -signal.SIGKILL


def finish(study_file: Path, out: Path) -> None:
    resumed = subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study_file), "--out", str(out),
                              "--no-plots", "--resume"], capture_output=True, text=True,
                             env={k: v for k, v in os.environ.items() if k != PAUSE_VARIABLE})
    assert resumed.returncode == 0, resumed.stderr[-1000:]


def inode(path: Path) -> int | None:
    try:
        return path.stat().st_ino
    except FileNotFoundError:
        return None


def test_sigkill_and_sigterm_at_every_moment_end_in_the_uninterrupted_folder(study_file, uninterrupted, tmp_path):
    """One run stopped four times, each resume starting from the state the stop before left.

    (One chain rather than one test per moment: each step is a process start, seconds each.)
    """
    out = tmp_path / "run"
    piece = out / rundir.KEPT_DIR / LOCAL_PIECE
    # 1. SIGKILL during the simulation, after a checkpoint.
    process = start(study_file, out, "--checkpoint-every", "0.2")
    wait_for(piece.exists, process)
    process.kill()
    process.communicate()
    assert process.returncode == -signal.SIGKILL
    assert rundir.holds_kept_work(out) and not rundir.is_run_folder(out)
    # 2. SIGTERM during the resumed simulation, once it has kept a checkpoint of its own (a new file).
    kept_before = inode(piece)
    process = start(study_file, out, "--resume", "--checkpoint-every", "0.2")
    wait_for(lambda: inode(piece) not in (None, kept_before), process)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    text = " ".join(stderr.split())
    assert process.returncode == 143, stderr[-1000:]
    assert "stopped by SIGTERM: no run folder was written" in text
    assert f"kept in {out / rundir.KEPT_DIR}" in text and "--resume" in text
    # 3. The next resume runs the rest, keeps the final state, and is killed inside the final write.
    kill_when_paused(start(study_file, out, "--resume", pause="final-write"), "final-write")
    assert rundir.holds_kept_work(out) and not rundir.is_run_folder(out)
    assert list(out.parent.glob(f".{out.name}.partial-*")), "the killed write leaves its staging folder"
    # 4. The next has nothing left to simulate: killed between the simulation and the write.
    kill_when_paused(start(study_file, out, "--resume", pause="simulation-end"), "simulation-end")
    # 5. And the last writes the folder.
    finish(study_file, out)
    assert_same_run_folder(uninterrupted, out)
    # The resumes tidied what the killed writes left beside the folder: only the folders themselves remain.
    assert not list(out.parent.glob(f".{out.name}.*")), sorted(p.name for p in out.parent.iterdir())
