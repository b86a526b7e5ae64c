"""The command line answers at once: ``tdlab --help``, ``tdlab presets`` and a refused input load no heavy library.

Each case runs in a fresh interpreter (what is loaded depends on the whole
process), and asserts which modules are loaded when the command has answered,
never how long it took (``benchmarks/bench_cli_startup.py`` measures the CPU
seconds).  Also: ``import tdlab`` stays light, yet numba's cache folder is
tdlab's and Gymnasium knows tdlab's environments, whichever is imported first.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import tiny_linear_study

#: What only work needs: none of it may be loaded by a command that only answers or refuses.
HEAVY = ("numba", "pandas", "pyarrow", "matplotlib", "scipy", "gymnasium", "tdlab.engine.build", "tdlab.engine.agents",
         "tdlab.api")

PROBE = """
import json, sys
watched = json.loads(sys.argv[2])
sys.argv = ["tdlab"] + json.loads(sys.argv[1])
import tdlab.cli
try:
    tdlab.cli.main()
except SystemExit as exc:
    status = exc.code
else:
    status = 0
heavy = [name for name in watched if name in sys.modules]
print("PROBE " + json.dumps({"status": status, "heavy": heavy}))
"""


def probe(args: list[str], cwd: Path) -> dict:
    """Run the CLI with ``args`` in a fresh interpreter; its exit status and the heavy modules it loaded."""
    done = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args), json.dumps(HEAVY)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stdout.splitlines() if line.startswith("PROBE ")]
    assert lines, done.stdout + done.stderr
    return json.loads(lines[-1][len("PROBE "):])


@pytest.mark.parametrize("args", [["--help"], ["presets"], ["run", "--help"], ["plot", "--help"]],
                         ids=["help", "presets", "run-help", "plot-help"])
def test_help_and_presets_load_no_heavy_library(args, tmp_path):
    result = probe(args, tmp_path)
    assert result["status"] in (0, None)
    assert result["heavy"] == []


def refused_inputs(tmp_path: Path) -> dict[str, list[str]]:
    (tmp_path / "boolean.yaml").write_text(yaml.safe_dump(tiny_linear_study(episodes=True)))
    (tmp_path / "unknown-key.yaml").write_text(yaml.safe_dump(tiny_linear_study(learner={"kind": "linear",
                                                                                         "alhpa": 0.1})))
    (tmp_path / "not-yaml.yaml").write_text("episodes: [1, 2\n")
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(tiny_linear_study()))
    return {
        "missing file": ["run", str(tmp_path / "missing.yaml")],
        "unknown preset": ["run", "no-such-preset"],
        "boolean for a number": ["run", str(tmp_path / "boolean.yaml")],
        "unknown key": ["run", str(tmp_path / "unknown-key.yaml")],
        "not YAML": ["run", str(tmp_path / "not-yaml.yaml")],
        "bad --set": ["run", str(good), "--set", "learner.alpha=fast"],
        "--out is the current folder": ["run", str(good), "--out", "."],
        "bad --engine": ["run", str(good), "--engine", "gpu"],
        "bad --threads": ["run", str(good), "--threads", "0"],
        "bad --executor": ["run", str(good), "--executor", "cloud"],
        "--shards without ray": ["run", str(good), "--shards", "2"],
        "plot of no run folder": ["plot", str(tmp_path)],
    }


def test_a_refused_input_is_answered_before_any_heavy_library_loads(tmp_path):
    for what, args in refused_inputs(tmp_path).items():
        result = probe(args, tmp_path)
        assert result["status"] == 2, what
        assert result["heavy"] == [], what
    assert not (tmp_path / "runs").exists()


def test_importing_tdlab_is_light_and_sets_numba_cache_and_gymnasium_ids_whatever_comes_first(tmp_path):
    check = """
import json, os, sys
order = sys.argv[1]
if order == "numba-first":
    import numba, gymnasium
import tdlab
light = not any(m in sys.modules for m in ("numba", "gymnasium", "pandas", "matplotlib"))
import numba, gymnasium
print(json.dumps({"light": light, "cache": numba.config.CACHE_DIR,
                  "registered": "tdlab/MountainCarHills-v0" in gymnasium.envs.registry,
                  "fingerprint": tdlab._compile_cache.SOURCE_FINGERPRINT, "run": callable(tdlab.run)}))
"""
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    for order in ("tdlab-first", "numba-first"):
        done = subprocess.run([sys.executable, "-c", check, order], capture_output=True, text=True, timeout=120,
                              env=env)
        assert done.returncode == 0, done.stderr
        seen = json.loads(done.stdout.strip().splitlines()[-1])
        assert seen["light"] == (order == "tdlab-first")
        assert seen["registered"] and seen["run"]
        assert seen["cache"].startswith(str(tmp_path / "cache" / "tdlab" / "numba-"))
        assert seen["cache"].endswith(seen["fingerprint"])
