"""The core install without the render extra: studies run and draw their figures; rendering says what to install.

Each case runs in a fresh interpreter whose import system refuses pygame and
imageio-ffmpeg, as an environment where ``pip install tdlab`` left them out
(a finder that raises ModuleNotFoundError, what Python raises for a module
that is not there).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import tdlab

WITHOUT_RENDER_EXTRA = """
import sys

class RenderExtraNotInstalled:
    \"\"\"Refuses the render extra's modules, as Python does for a package that is not installed.\"\"\"

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pygame", "imageio_ffmpeg"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, RenderExtraNotInstalled())
for loaded in [m for m in sys.modules if m.split(".")[0] in ("pygame", "imageio_ffmpeg")]:
    del sys.modules[loaded]
"""

CLI = WITHOUT_RENDER_EXTRA + """
import tdlab.cli
sys.argv = ["tdlab"] + sys.argv[1:]
tdlab.cli.main()
"""

INSTALL = "pip install 'tdlab[render]'"


def without_render_extra(code: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "400", "SDL_VIDEODRIVER": "dummy"}
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


def tiny(env_id: str, features: dict, **changes) -> dict:
    study = {"name": "tiny-render", "env": {"id": env_id, "max_episode_steps": 15}, "features": features,
             "learner": {"kind": "tabular", "alpha": 0.1, "gamma": 0.9}, "exploration": {"epsilon": 0.5},
             "episodes": 4, "seeds": 1, "test_episodes": 1}
    study.update(changes)
    return study


CAR = tiny("tdlab/MountainCarHills-v0", {"kind": "bins", "bins": [6, 6], "low": [-1.2, -0.09], "high": [4.0, 0.09]})
CLIFF = tiny("CliffWalking-v1", {"kind": "discrete"})  # drawn by Gymnasium's own renderer


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("render-extra")
    tdlab.run(CAR).save(base / "car", plots=False)
    tdlab.run(CLIFF).save(base / "cliff", plots=False)
    return base


def test_without_the_render_extra_a_study_runs_and_draws_its_figures(tmp_path):
    (tmp_path / "car.yaml").write_text(yaml.safe_dump(CAR))
    done = without_render_extra(CLI, "run", "car.yaml", "--out", "run", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert list((tmp_path / "run" / "plots").glob("*.png")), "the run drew no figure"


@pytest.mark.parametrize("run, out, named", [
    ("car", "car.gif", "pygame"),           # tdlab's renderer
    ("cliff", "cliff.gif", "pygame"),       # Gymnasium's renderer (it would name gymnasium[classic-control])
    ("car", "car.mp4", "imageio-ffmpeg"),   # the encoder, refused before the agent is loaded
])
def test_render_without_the_extra_is_one_line_naming_it_and_writes_nothing(runs, run, out, named, tmp_path):
    done = without_render_extra(CLI, "render", str(runs / run), "--agent", "0", "--out", out, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("error: ") and f"needs {named}" in lines[0] and lines[0].endswith(INSTALL)
    assert "gymnasium[classic-control]" not in lines[0]
    assert list(tmp_path.iterdir()) == [], "nothing is written, not even a temporary file"


def test_window_without_the_extra_is_the_same_one_line(runs, tmp_path):
    done = without_render_extra(CLI, "render", str(runs / "car"), "--agent", "0", "--window", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]
    assert "needs pygame" in done.stderr and INSTALL in done.stderr


def test_from_python_a_missing_extra_is_an_import_error_naming_it(tmp_path):
    code = WITHOUT_RENDER_EXTRA + """
import json
import gymnasium as gym
import numpy as np
import tdlab
from tdlab.video import write_video

seen = {}
env = gym.make("tdlab/MountainCarHills-v0", render_mode="rgb_array")
env.reset(seed=0)
try:
    env.render()
except ImportError as exc:
    seen["render"] = [type(exc).__name__, isinstance(exc, tdlab.UserError), str(exc)]
try:
    write_video([np.zeros((4, 6, 3), np.uint8)], "v.mp4", 10)
except ImportError as exc:
    seen["mp4"] = [type(exc).__name__, str(exc)]
write_video([np.zeros((4, 6, 3), np.uint8)], "v.gif", 10)  # Pillow: in the core
print(json.dumps(seen))
"""
    done = without_render_extra(code, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["render"][:2] == ["MissingExtra", True]
    assert "needs pygame" in seen["render"][2] and seen["render"][2].endswith(INSTALL)
    assert seen["mp4"][0] == "MissingExtra" and "needs imageio-ffmpeg" in seen["mp4"][1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.gif"]


def test_the_render_extra_holds_what_the_core_leaves_out():
    """pyproject.toml: pygame and imageio-ffmpeg are the render extra's, not the core's; the tests install it."""
    import tomllib

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    names = lambda requirements: {r.split(">")[0].split("=")[0].split("[")[0].strip() for r in requirements}  # noqa: E731
    from tdlab.extras import EXTRAS

    assert names(project["optional-dependencies"]["render"]) == set(EXTRAS["render"])
    assert not names(project["dependencies"]) & set(EXTRAS["render"])
    assert "tdlab[render]" in project["optional-dependencies"]["test"]
