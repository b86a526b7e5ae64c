"""tdlab's layers hold: import-linter's contracts of pyproject.toml ([tool.importlinter]), lazy imports included.

The layer order and the rules are in docs/design.md ("Layers"): a module
imports only from the layers below its own; the parts (environments,
features, learners, exploration) never import one another nor the engine;
the engine never imports the study schema (``tdlab.experiment``); ``runtime.py``
and ``device/`` import nothing but the standard library and the hardware
packages; no circles between the top-level modules and packages.  grimp
(import-linter's graph) reads every ``import`` statement of a module, those
inside functions too.  That runtime.py and device/ import only the standard
library, name by name, is also walked in tests/test_drive_device.py and
tests/test_export_runtime.py.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "src" / "tdlab"
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
CONTRACTS = ("layers", "parts", "engine-without-study-schema", "device-standard-library", "acyclic")


def lint(source_parent: Path) -> tuple[int, str, dict[str, str]]:
    """Run ``lint-imports`` on the package under ``source_parent``: exit status, output, contract → KEPT/BROKEN."""
    env = {**os.environ, "PYTHONPATH": str(source_parent)}
    result = subprocess.run([str(LINT_IMPORTS), "--no-cache", "--no-logo", str(ROOT / "pyproject.toml")],
                            cwd=source_parent, env=env, capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    names = {c["id"]: c["name"] for c in contract_options()}
    flat = " ".join(output.split())
    verdicts = {}
    for key, name in names.items():
        match = re.search(re.escape(" ".join(name.split())) + r" ?(KEPT|BROKEN)", flat)
        verdicts[key] = match.group(1) if match else "missing"
    return result.returncode, output, verdicts


def contract_options() -> list[dict]:
    from importlinter.api import read_configuration

    return read_configuration(str(ROOT / "pyproject.toml"))["contracts_options"]


def test_every_contract_of_the_layers_is_kept():
    status, output, verdicts = lint(SOURCE.parent)
    broken = sorted(key for key, verdict in verdicts.items() if verdict != "KEPT")
    assert status == 0 and not broken, f"broken contracts: {broken}\n{output[-6000:]}"
    assert set(verdicts) == set(CONTRACTS)


def test_the_layers_name_every_top_level_module_and_package():
    (layers,) = [c for c in contract_options() if c["id"] == "layers"]
    named = {name.strip() for layer in layers["layers"] for name in re.split(r"[|:]", layer)}
    on_disk = {p.stem for p in SOURCE.glob("*.py") if p.stem != "__init__"}
    on_disk |= {p.parent.name for p in SOURCE.glob("*/__init__.py")}
    assert named == on_disk, (sorted(on_disk - named), sorted(named - on_disk))


@pytest.fixture(scope="module")
def copied(tmp_path_factory) -> Path:
    """A copy of the package to break on purpose (the repository's own files are never touched)."""
    parent = tmp_path_factory.mktemp("src")
    shutil.copytree(SOURCE, parent / "tdlab", ignore=shutil.ignore_patterns("__pycache__"))
    return parent


@pytest.mark.parametrize("module, statement, contract", [
    # a lazy import upward: the results drawing figures themselves
    ("results/tables.py", "from tdlab.plots import plot_results", "layers"),
    # a part importing the engine (the random streams' old home)
    ("envs/cartpole.py", "from tdlab.engine import parts", "parts"),
    # a part importing another part
    ("learners/sparse_linear.py", "from tdlab.features import tiles", "parts"),
    # the engine reading the study schema
    ("engine/parts.py", "from tdlab.experiment.config import TilesFeatures", "engine-without-study-schema"),
    # the device side reading YAML, or reaching for the emulator
    ("device/config.py", "import yaml", "device-standard-library"),
    ("device/links.py", "from tdlab.emulator.robot import EmulatedRobot", "device-standard-library"),
    # a circle among the learners' modules (td → q_learning → td)
    ("learners/td.py", "from tdlab.learners import q_learning", "acyclic"),
])
def test_a_lazy_import_against_the_layers_breaks_its_contract(copied, module, statement, contract):
    path = copied / "tdlab" / module
    original = path.read_text()
    path.write_text(original + f"\n\ndef _breaks_the_layers():\n    {statement}  # noqa\n")
    try:
        status, output, verdicts = lint(copied)
    finally:
        path.write_text(original)
    assert status != 0 and verdicts[contract] == "BROKEN", (verdicts, output[-3000:])

