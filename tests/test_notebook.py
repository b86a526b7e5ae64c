"""tdlab in Jupyter: the example notebook runs in a real kernel; Results show an HTML summary; the progress bar.

The notebook is executed with nbclient in an ipykernel started from this
test's own Python, with this tree's ``src`` first on its path, in a temporary
folder (nothing is written into the repository).
"""

from __future__ import annotations

import base64
import json
import os
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import pandas as pd
import pytest
from nbclient import NotebookClient

import tdlab
from conftest import tiny_linear_study
from report_runs import hostile_study
from tdlab.agent import load_agent
from tdlab.notebook import results_view as results_summary
from tdlab.results.final_table import final_table
from tdlab.notebook.html import html_summary, png_of
from tdlab.results.results import Results

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "first-study.ipynb"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Page(HTMLParser):
    """The tags (with their attributes), the text, and the rows of text cells of an HTML fragment."""

    def __init__(self, html: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)

    def all(self, tag: str) -> list[dict]:
        return [attrs for t, attrs in self.tags if t == tag]


def embedded_pngs(page: Page) -> list[bytes]:
    """The decoded PNG of every ``<img>`` of ``page`` (each must be a ``data:image/png`` URI)."""
    prefix = "data:image/png;base64,"
    sources = [img["src"] for img in page.all("img")]
    assert all(src.startswith(prefix) for src in sources), sources
    return [base64.b64decode(src[len(prefix):]) for src in sources]


# ---------------------------------------------------------------- the example notebook, in a real kernel
@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The example notebook executed in a fresh kernel, and the folder it ran in."""
    base = tmp_path_factory.mktemp("notebook")
    work, jupyter = base / "work", base / "jupyter"
    work.mkdir()
    spec = jupyter / "kernels" / "tdlab-test"
    spec.mkdir(parents=True)
    # A kernel of this interpreter, importing the tdlab of the tree under test (whatever else is installed).
    path = os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "tdlab test", "language": "python", "env": {"PYTHONPATH": path}}))
    saved = {name: os.environ.get(name) for name in ("JUPYTER_PATH", "JUPYTER_RUNTIME_DIR", "IPYTHONDIR")}
    os.environ.update(JUPYTER_PATH=str(jupyter), JUPYTER_RUNTIME_DIR=str(base / "runtime"),
                      IPYTHONDIR=str(base / "ipython"))
    try:
        notebook = nbformat.read(NOTEBOOK, as_version=4)
        NotebookClient(notebook, timeout=600, kernel_name="tdlab-test",
                       resources={"metadata": {"path": str(work)}}).execute()
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    return notebook, work


def cell_outputs(notebook, marker: str) -> list[dict]:
    """The outputs of the one code cell whose source contains ``marker`` (or is ``marker``, for one word)."""
    cells = [c for c in notebook.cells if c.cell_type == "code"
             and (c.source.strip() == marker if marker.isidentifier() else marker in c.source)]
    assert len(cells) == 1, marker
    return cells[0].outputs


def test_the_committed_notebook_has_no_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)


def test_the_notebook_runs_without_error_and_writes_only_in_its_folder(executed):
    notebook, work = executed
    outputs = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert Results.load(work / "runs" / "first-study").summary["label"].tolist()
    assert not (ROOT / "examples" / "runs").exists()


def test_the_notebook_shows_one_progress_bar_in_its_final_state(executed):
    notebook, work = executed
    outputs = cell_outputs(notebook, "tdlab.run(")
    results = Results.load(work / "runs" / "first-study")
    total = len(results.episodes)  # every episode is recorded: training and test, of every agent
    bars = [o for o in outputs if o.output_type == "display_data"]
    assert len(bars) == 1  # replaced in place: one output, not one per update
    text = bars[0].data["text/plain"]
    assert text.startswith("done ") and f"{total}/{total} episodes" in text and "s of simulation" in text
    assert f"{total}/{total}" in bars[0].data["text/html"]
    streams = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "episodes" not in streams  # no line-per-update fallback on stdout or stderr


def test_the_notebook_shows_the_html_summary_with_the_table_and_the_curves(executed):
    notebook, work = executed
    results = Results.load(work / "runs" / "first-study")
    [shown] = [o for o in cell_outputs(notebook, "results") if o.output_type == "execute_result"]
    page = Page(shown.data["text/html"])
    headers, rows = final_table(results.summary)
    assert headers in page.rows and all(row in page.rows for row in rows)
    assert "cartpole-exploration (modified: seeds=3, episodes=200, test_episodes=10)" in page.text
    [png] = embedded_pngs(page)
    assert png.startswith(PNG_MAGIC) and len(png) > 10_000
    assert "cartpole-exploration" in shown.data["text/plain"]


def test_the_notebook_shows_a_figure_and_reloads_an_agent_that_acts_greedily(executed):
    notebook, work = executed
    figure = [o for o in cell_outputs(notebook, "Image(") if o.output_type == "execute_result"]
    assert base64.b64decode(figure[0].data["image/png"]).startswith(PNG_MAGIC)
    printed = "".join(o.get("text", "") for o in cell_outputs(notebook, "load_agent(") if o.get("name") == "stdout")
    match = re.search(r"agent (\d+) \(.+\): return (-?\d+(?:\.\d+)?) in (\d+) steps", printed)
    assert match, printed
    # The same agent, reloaded here, acts the same: the notebook's number is the agent's, not made up.
    agent = load_agent(work / "runs" / "first-study", int(match[1]))
    assert agent.run_episode(agent.make_env(), seed=0) == (float(match[2]), int(match[3]))


# ---------------------------------------------------------------- Results._repr_html_
def test_hostile_study_name_and_label_are_escaped_in_the_summary():
    name = "<script>window.__pwned = 1</script>"
    label = '"><img src=x onerror="window.__pwned = 2">'
    results = tdlab.run(hostile_study("plain", label, "d"), name=name)  # the name is an override: listed too
    html = results._repr_html_()
    page = Page(html)
    assert not page.all("script") and "<script>window" not in html and "<img src=x" not in html
    assert "&lt;script&gt;window.__pwned = 1&lt;/script&gt;" in html
    assert len(embedded_pngs(page)) == 1  # the curves: the only image
    text = "".join(page.text)
    assert f"{name} (modified: name={name})" in text and label in text
    assert name in repr(results)


def test_the_summary_says_the_runs_size_and_embeds_the_curves_drawn_once(monkeypatch):
    results = tdlab.run(tiny_linear_study(), seeds=2, episodes=12, test_episodes=2)
    drawn = []

    def counted(results):
        drawn.append(1)
        return real(results)

    real = results_summary.learning_curves_png
    monkeypatch.setattr(results_summary, "learning_curves_png", counted)
    first, second = results._repr_html_(), results._repr_html_()
    assert first == second and len(drawn) == 1
    page = Page(first)
    facts = {row[0]: row[1] for row in page.rows if len(row) == 2}
    assert facts["configurations × seeds"] == "2 × 2 = 4 agents"
    assert facts["episodes per agent"] == "12 training, 2 greedy test"
    assert facts["agent-steps"] == f"{results.run['agent_steps']:,}"
    assert facts["changed from the study"] == "seeds=2, episodes=12, test_episodes=2"
    [png] = embedded_pngs(page)
    reference, why = results_summary.learning_curves_png(results)
    assert why is None and png == reference and png.startswith(PNG_MAGIC)


def test_a_run_with_no_training_row_says_why_it_has_no_figure():
    results = tdlab.run(tiny_linear_study(seeds=1, record={"every": 1000}))
    page = Page(results._repr_html_())
    assert not page.all("img")
    text = "".join(page.text)
    assert "No figure: no training episode is in the episodes table (record.every: 1000" in text
    assert results.summary["label"].iloc[0] in text  # the table is still shown


def test_hand_made_results_show_a_summary_without_raising():
    page = Page(Results(config={"name": "empty"})._repr_html_())
    assert "empty" in page.text and not page.all("img")
    assert "No figure: no training episode is in the episodes table, so there is no learning curve" in "".join(page.text)


# ---------------------------------------------------------------- the reusable parts
def test_html_summary_escapes_every_text_and_cuts_a_long_table():
    table = pd.DataFrame({"trial": range(60), "value <b>": ["<i>x</i>"] * 60})
    html = html_summary("<b>t</b>", [("<u>fact</u>", "<s>v</s>")], table, None, no_figure="<em>none</em>",
                        table_caption="<caption>", max_rows=50)
    page = Page(html)
    assert {tag for tag, _ in page.tags} <= {"div", "h3", "table", "tr", "th", "td", "thead", "tbody", "p", "small",
                                              "em"}
    text = "".join(page.text)
    for given in ("<b>t</b>", "<u>fact</u>", "<s>v</s>", "<em>none</em>", "<caption>", "value <b>", "<i>x</i>"):
        assert given in text
    assert sum(1 for row in page.rows if row and row[1] == "<i>x</i>") == 50 and "… and 10 more rows" in text


def test_png_of_gives_the_figure_or_the_reason():
    from tdlab.plots.style import NoData

    def draw(path):
        path.write_bytes(PNG_MAGIC + b"rest")

    def nothing(path):
        raise NoData("nothing to draw here")

    def broken(path):
        raise ValueError("a broken figure")

    assert png_of(draw) == (PNG_MAGIC + b"rest", None)
    assert png_of(nothing) == (None, "nothing to draw here")
    assert png_of(broken) == (None, "the figure could not be drawn (ValueError: a broken figure)")


# ---------------------------------------------------------------- the progress bar outside Jupyter
def test_progress_true_shows_the_bar_on_stderr_and_a_script_stays_quiet_by_default(capsys):
    study = tiny_linear_study(seeds=1, episodes=5, test_episodes=1)
    tdlab.run(study)
    assert capsys.readouterr().err == ""
    results = tdlab.run(study, progress=True)
    total = len(results.episodes)
    err = capsys.readouterr().err
    assert "done" in err and f"{total}/{total} episodes" in err and "agent-steps/s" in err


def test_progress_refuses_what_is_not_a_callback_or_a_flag():
    with pytest.raises(TypeError, match="progress: a callable, True, False or None"):
        tdlab.run(tiny_linear_study(), progress="yes")


# ---------------------------------------------------------------- the progress bar as a notebook output
class FakeHandle:
    """IPython's display handle, recording each state of the output it would replace."""

    def __init__(self, bundle):
        self.states = [bundle]

    def update(self, bundle, raw=False):
        assert raw
        self.states.append(bundle)


class FixedClock:
    def seconds(self, now=None):
        return 2.0


def test_the_notebook_bar_replaces_one_output_at_most_every_quarter_second(monkeypatch):
    import IPython.display

    from tdlab import progress_bar

    handles = []

    def display(bundle, raw=False, display_id=False):
        assert raw and display_id
        handles.append(FakeHandle(bundle))
        return handles[-1]

    monkeypatch.setattr(IPython.display, "display", display)
    moments = iter([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2])
    monkeypatch.setattr(progress_bar.time, "monotonic", lambda: next(moments))
    with progress_bar.RunProgress(10, FixedClock(), jupyter=True) as bar:  # shown at 0.0
        for _ in range(10):  # at 0.1 … 1.0: shown at 0.3, 0.6, 0.9 (a quarter second apart)
            bar.progress(1, 100)
        bar.finish(2.0, 500.0)  # at 1.1, shown whatever the time; then at 1.2 on leaving
    [handle] = handles
    texts = [state["text/plain"] for state in handle.states]
    assert [t.split("episodes")[0].split()[-1] for t in texts] == ["0/10", "3/10", "6/10", "9/10", "10/10", "10/10"]
    # This process's steps over the clock's seconds while it runs (900 / 2.0), then the finished run's figures.
    assert "450 agent-steps/s" in texts[3] and "500 agent-steps/s" in texts[-1]
    assert all(state["text/html"].startswith("<pre") for state in handle.states)
