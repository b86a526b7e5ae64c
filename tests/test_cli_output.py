"""What ``tdlab run`` prints survives a pipe, and the compile time is told apart from the throughput."""

import json
import os
import subprocess
import sys

import yaml

from conftest import tiny_linear_study


def test_a_piped_summary_keeps_every_column_and_compile_time_is_apart(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(tiny_linear_study(name="a-study-with-a-rather-long-name-for-its-labels")))
    out = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}  # no width hint: a plain pipe
    result = subprocess.run([sys.executable, "-m", "tdlab.cli", "run", str(study), "--out", str(out), "--seeds", "2",
                             "--episodes", "5", "--no-plots"], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    header = next(line for line in result.stdout.splitlines() if "configuration" in line and "seeds" in line
                  and "per configuration" not in line)
    for column in ("seeds", "return, last 10% (mean [95% CI])", "IQM", "greedy test return", "diverged"):
        assert column in header, (column, header)  # one line each, nothing cut or folded
    for line in result.stdout.splitlines():
        if "alpha=0.001" in line:
            assert line.count("[") == 2  # both confidence intervals whole on the row
    run = json.loads((out / "run.json").read_text())
    assert run["compile_seconds"] >= 0 and run["simulation_seconds"] > 0
    assert run["seconds"] >= run["compile_seconds"]
    rate = run["agent_steps"] / run["simulation_seconds"]
    assert abs(run["agent_steps_per_second"] - rate) / rate < 0.01
    assert "of simulation" in result.stdout
