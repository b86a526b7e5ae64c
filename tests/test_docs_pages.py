"""Pages that do not mislead: the docs index, the python path's table, and the report's --curve example."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from types import SimpleNamespace

from tdlab.experiment.config import LINEAR_FEATURE_KINDS
from tdlab.experiment.study import resolve_study
from tdlab.report.compare import choose_curves

DOCS = Path(__file__).parents[1] / "docs"


def test_the_docs_index_lists_every_page_once():
    index = (DOCS / "README.md").read_text()
    listed = re.findall(r"^\s*- \[[^\]]+\]\(([^)#]+)\)", index, flags=re.M)
    pages = sorted(str(p.relative_to(DOCS).with_suffix("")) for p in DOCS.rglob("*.md") if p.name != "README.md")
    assert sorted(page.removesuffix(".md") for page in listed) == pages  # each page, and each once


def test_the_python_paths_table_names_every_feature_family_a_1d_box_takes():
    text = (DOCS / "study-format.md").read_text()
    table = text.split("## Observations the python path accepts", 1)[1].split("\n\n", 2)[1]
    box = next(row for row in table.splitlines() if row.startswith("| `Box`"))
    named = set(re.findall(r"`([a-z_]+)`", box.split("|")[2]))
    assert named == {"bins", *LINEAR_FEATURE_KINDS}


def test_the_reports_curve_example_names_configurations_tdlab_makes():
    """Each --curve of docs/report.md's example chooses a configuration of the runs the page says made them."""
    text = (DOCS / "report.md").read_text()
    command = next(block for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S) if "--curve" in block)
    line = next(line for line in command.replace("\\\n", " ").splitlines() if "--curve" in line)
    words = shlex.split(line)
    curves = [words[i + 1] for i, word in enumerate(words) if word == "--curve"]
    folders = words[2:words.index("--curve")]
    assert folders == ["runs/lab7", "runs/lab7-gamma95"] and len(curves) == 2
    overrides = {"runs/lab7": {}, "runs/lab7-gamma95": {"learner.gamma": 0.95}}  # as the page says they were run
    runs = []
    for folder in folders:
        resolved = resolve_study("lab7-linear-cartpole", overrides[folder])
        runs.append(SimpleNamespace(key=Path(folder).name, folder=folder, name=resolved.study.name,
                                    labels={c.index: c.label for c in resolved.configurations}))
    chosen = choose_curves(runs, curves)  # the report's own resolution; a spec that names nothing is refused
    assert [(c.run.key, c.label) for c in chosen] == [("lab7", curves[0].split(":", 1)[1]),
                                                      ("lab7-gamma95", curves[0].split(":", 1)[1])]
