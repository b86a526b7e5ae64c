"""`tdlab report` without a browser: what the HTML holds, the captions' one source, refusals, escaping."""

from __future__ import annotations

import base64
import hashlib
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

import tdlab
from report_runs import hostile_study, run_folder
from tdlab.cli import app
from tdlab.report import compare, figures
from tdlab.report.run_view import read_run
from tdlab.results.results import Results

DOCS = Path(__file__).resolve().parents[1] / "docs"
runner = CliRunner()


class Page(HTMLParser):
    """The parts of a page the tests look at: tags with their attributes, and the text."""

    def __init__(self, html: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.inline: dict[str, list[str]] = {"script": [], "style": []}
        self._inside: str | None = None
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag in self.inline:
            self._inside = tag
            self.inline[tag].append("")

    def handle_endtag(self, tag):
        self._inside = None

    def handle_data(self, data):
        if self._inside:
            self.inline[self._inside][-1] += data
        self.text.append(data)

    def all(self, tag: str) -> list[dict]:
        return [attrs for t, attrs in self.tags if t == tag]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.getbasetemp()
    return {name: run_folder(base, name) for name in ("cartpole", "cartpole-fast", "mountaincar", "robot",
                                                      "mountaincar-linear", "cliff", "maximization-bias",
                                                      "mountain-car-tiles")}


def test_one_run_embeds_every_figure_with_its_caption_and_loads_nothing(runs, tmp_path):
    out = tdlab.report(runs["robot"], out=tmp_path / "robot.html")
    html = out.read_text()
    page = Page(html)
    pngs = sorted(p.name for p in (runs["robot"] / "plots").glob("*.png"))
    images = page.all("img")
    assert len(images) == len(pngs) >= 5
    for image in images:
        assert image["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(image["src"].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(image["alt"]) > 30 and "robot-collision-avoidance" in image["alt"]
        assert int(image["width"]) > 100 and int(image["height"]) > 100
    facts = read_run(runs["robot"], "robot", "run-1").figures
    for figure in facts:
        assert figure.caption in html.replace("&#39;", "'")
    assert "cumulative_successes.png" in pngs and "test_success_rate.png" in pngs
    # nothing refers outside the page: no src/href but data: URIs and in-page anchors, no <link>, no remote URL
    for tag, attrs in page.tags:
        for name in ("src", "href"):
            if name in attrs:
                assert attrs[name].startswith(("data:", "#")), (tag, attrs[name][:60])
    assert not page.all("link") and not re.search(r"https?://", html)
    csp = next(m["content"] for m in page.all("meta") if m.get("http-equiv") == "Content-Security-Policy")
    assert "default-src 'none'" in csp and "img-src data:" in csp


def test_the_policy_names_the_hashes_of_the_pages_own_script_and_style(runs, tmp_path):
    html = tdlab.report(runs["cartpole"], out=tmp_path / "r.html").read_text()
    page = Page(html)
    csp = next(m["content"] for m in page.all("meta") if m.get("http-equiv") == "Content-Security-Policy")
    assert len(page.inline["script"]) == 1 and len(page.inline["style"]) == 1
    for kind in ("script", "style"):
        digest = base64.b64encode(hashlib.sha256(page.inline[kind][0].encode()).digest()).decode()
        assert f"{kind}-src 'sha256-{digest}'" in csp


def test_summary_table_has_every_configuration_and_sort_values(runs, tmp_path):
    html = tdlab.report(runs["cartpole"], out=tmp_path / "r.html").read_text()
    summary = Results.load(runs["cartpole"]).summary
    body = html.split('id="run-1-cartpole-table"', 1)[1].split("</table>", 1)[0]
    for label, mean in zip(summary["label"], summary["final_return_mean"]):
        assert f">{label}</th>" in body
        assert f'data-sort="{float(mean)!r}"' in body
    assert body.count("<tr>") == len(summary) + 2  # two header rows (grouped), one row per configuration
    assert 'scope="col"' in body and 'scope="row"' in body and 'scope="colgroup"' in body


def test_every_figure_tdlab_draws_has_a_registered_caption(runs):
    drawn = {p.name for folder in runs.values() for p in (folder / "plots").glob("*.png")}
    kinds = {figures.kind_of(name) for name in drawn}
    assert None not in kinds, sorted(n for n in drawn if figures.kind_of(n) is None)
    assert kinds == set(figures.FIGURES)  # these runs draw every kind: none is registered without being drawn


def test_per_configuration_figures_name_their_configuration(runs):
    view = read_run(runs["mountaincar"], "mc", "run-1")
    q_maps = [f for f in view.figures if f.file.startswith("q_values_")]
    assert len(q_maps) == 2
    assert {f.title for f in q_maps} == {f"Q-values per action: {label}" for label in view.labels.values()}
    heatmaps = [f for f in read_run(runs["cartpole"], "cp", "run-1").figures if f.file.startswith("value_heatmaps_")]
    assert len(heatmaps) == 4 and all("before training (episode 0)" in f.caption for f in heatmaps)


def test_a_figure_that_is_not_a_png_is_left_out_and_an_unknown_one_is_shown_and_said_so(runs, tmp_path):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(runs["cartpole"], folder)
    (folder / "plots" / "broken.png").write_text("<svg onload=alert(1)>")
    shutil.copy(folder / "plots" / "final_returns.png", folder / "plots" / "my_own_figure.png")
    html = tdlab.report(folder, out=tmp_path / "r.html").read_text()
    assert "broken.png: not a PNG image, left out" in html and "onload" not in html
    view = read_run(folder, "run", "run-1")
    mine = next(f for f in view.figures if f.file == "my_own_figure.png")
    assert "has no description of" in mine.caption and view.figures[-1] is mine  # unknown figures come last
    assert len(Page(html).all("img")) == len(list((runs["cartpole"] / "plots").glob("*.png"))) + 1


def test_docs_figures_table_lists_exactly_the_registered_figures():
    text = (DOCS / "figures.md").read_text()
    rows = [line.strip().strip("|").split("|") for line in text.splitlines() if line.startswith("| `")]
    documented = {re.findall(r"`([^`]+)`", cells[0])[0]: cells[1].strip() for cells in rows}
    registered = {kind.pattern: kind.drawn_when for kind in figures.FIGURES}
    assert documented == registered


def test_captions_state_seeds_smoothing_and_band(runs):
    facts = read_run(runs["cartpole"], "cp", "run-1")
    curves = next(f for f in facts.figures if f.file == "learning_curves.png")
    assert "2 seeds" in curves.caption and "is not smoothed" in curves.caption
    assert "95% bootstrap confidence interval of the mean over seeds" in curves.caption
    windowed = next(f for f in facts.figures if f.file == "windowed_returns.png")
    assert "windows of 100" in windowed.caption and "not a confidence interval" in windowed.caption


def test_comparison_marks_what_differs_and_overlays_the_best_of_each(runs, tmp_path):
    a, b = runs["cartpole"], runs["cartpole-fast"]
    views = [read_run(a, "cartpole", "a"), read_run(b, "cartpole-fast", "b")]
    rows = {row.key: row for row in compare.side_by_side([v.results.config for v in views])}
    assert rows["learner.alpha"].differs and rows["learner.alpha"].values == ["0.1", "0.3"]
    assert not rows["env.id"].differs and not rows["learner.gamma"].differs
    choices = compare.choose_curves(views, [])
    assert [(c.run.key, c.config) for c in choices] == [(v.key, compare.best_configuration(v)) for v in views]
    out = tdlab.report([a, b], out=tmp_path / "cmp.html")
    page = Page(out.read_text())
    differing = [t for t, attrs in page.tags if t == "tr" and attrs.get("class") == "differs"]
    assert differing  # learner.alpha, at least
    table = out.read_text().split('id="comparison-table"', 1)[1].split("</table>", 1)[0]
    assert table.count(">cartpole<") == 4 and table.count(">cartpole-fast<") == 4
    n_figures = sum(len(list((f / "plots").glob("*.png"))) for f in (a, b))
    assert len(page.all("img")) == n_figures + 1  # and the overlay


def test_highlights_compare_returns_only_within_one_environment(runs):
    views = [read_run(runs["cartpole"], "cartpole", "a"), read_run(runs["cartpole-fast"], "cartpole-fast", "b"),
             read_run(runs["robot"], "robot", "c")]
    lines = compare.combined_highlights(views)
    cartpole = [line for line in lines if line.startswith("CartPole-v0 — ")]
    robot = [line for line in lines if line.startswith("tdlab/CollisionAvoidance-v0 — ")]
    assert len(cartpole) + len(robot) == len(lines) and cartpole and robot
    summaries = [v.results.summary.assign(run=v.key) for v in views[:2]]
    best = max(summaries, key=lambda s: s["final_return_mean"].max())
    row = best.loc[best["final_return_mean"].idxmax()]
    assert f"Best final training return: {row['run']}: {row['label']} — {row['final_return_mean']:,.2f}" in cartpole[0]
    assert robot[0].startswith("tdlab/CollisionAvoidance-v0 — Final training return: robot: ")  # one configuration
    table = compare.combined_summary(views)
    best_rows = [row[1].text for row in table.rows if any("best" in cell.classes for cell in row)]
    assert row["label"] in best_rows and "robot-collision-avoidance" not in best_rows


def test_curve_choice_by_label_run_and_index(runs):
    views = [read_run(runs["cartpole"], "cartpole", "a"), read_run(runs["cartpole-fast"], "cartpole-fast", "b")]
    both = compare.choose_curves(views, ["GLIE b=2221"])
    assert [(c.run.key, c.label) for c in both] == [("cartpole", "GLIE b=2221"), ("cartpole-fast", "GLIE b=2221")]
    one = compare.choose_curves(views, ["cartpole-fast:greedy, Q0=50", "1:#0"])
    assert [(c.run.key, c.config) for c in one] == [("cartpole-fast", 3), ("cartpole", 0)]
    with pytest.raises(tdlab.UserError, match="no run has a configuration"):
        compare.choose_curves(views, ["nope"])
    with pytest.raises(tdlab.UserError, match="no run named 'x'"):
        compare.choose_curves(views, ["x:nope"])


def test_cli_writes_a_report_and_refuses_to_overwrite(runs, tmp_path):
    out = tmp_path / "report.html"
    result = runner.invoke(app, ["report", str(runs["cartpole"]), str(runs["cartpole-fast"]), "--out", str(out),
                                 "--curve", "GLIE b=2221", "--title", "Lab 2: exploration"])
    assert result.exit_code == 0, result.output
    assert "wrote" in result.output and out.is_file()
    assert "<title>Lab 2: exploration</title>" in out.read_text()
    single = tmp_path / "single.html"
    assert runner.invoke(app, ["report", str(runs["cartpole"]), "-o", str(single), "--title", "My lab"]).exit_code == 0
    assert "<h1>My lab</h1>" in single.read_text()
    # the run was made with seeds=, episodes= and test_episodes=: the page says so wherever it names the study
    assert ("Study <strong>cartpole-exploration (modified: seeds=2, episodes=20, test_episodes=3)</strong>"
            in single.read_text())
    single.unlink()
    before = out.read_bytes()
    again = runner.invoke(app, ["report", str(runs["cartpole"]), "--out", str(out)])
    assert again.exit_code == 2 and "--force" in again.output and "Traceback" not in again.output
    assert out.read_bytes() == before
    forced = runner.invoke(app, ["report", str(runs["cartpole"]), "--out", str(out), "--force"])
    assert forced.exit_code == 0 and out.read_bytes() != before
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no temporary file left beside it


@pytest.mark.parametrize("case", ["not a run folder", "same run twice", "unknown curve", "not .html"])
def test_cli_refuses_bad_input_with_exit_2_and_writes_nothing(runs, tmp_path, case):
    run = str(runs["cartpole"])
    out = tmp_path / ("report.txt" if case == "not .html" else "report.html")
    args, words = {
        "not a run folder": ([str(tmp_path / "nothing-here")], "not a tdlab run folder"),
        "same run twice": ([run, run], "given twice"),
        "unknown curve": ([run, "--curve", "no such label"], "--curve 'no such label'"),
        "not .html": ([run], "ending in .html"),
    }[case]
    result = runner.invoke(app, ["report", *args, "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert words in result.output and "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_hostile_name_label_and_description_are_escaped(tmp_path):
    name = "<script>window.__pwned = 1</script>"
    label = '"><img src=x onerror="window.__pwned = 2">'
    description = "</p><style>body{display:none}</style>& {{ 7*7 }}"
    folder = tmp_path / "hostile"
    tdlab.run(hostile_study(name, label, description)).save(folder)
    html = tdlab.report(folder, out=tmp_path / "h.html").read_text()
    page = Page(html)
    assert len(page.all("script")) == 1 and len(page.all("style")) == 1
    assert all(img["src"].startswith("data:") for img in page.all("img"))
    assert "<script>window" not in html and "<img src=x" not in html and "{{ 7*7 }}" in html.replace("&amp;", "&")
    assert "&lt;script&gt;window.__pwned = 1&lt;/script&gt;" in html
    text = "".join(page.text)
    assert name in text and label in text and description in text


def test_one_run_with_chosen_curves_overlays_them_under_its_summary(runs, tmp_path):
    html = tdlab.report(runs["mountaincar"], out=tmp_path / "mc.html", curves=["#0", "#1"]).read_text()
    page = Page(html)
    n_png = len(list((runs["mountaincar"] / "plots").glob("*.png")))
    assert len(page.all("img")) == n_png + 1
    overlay = next(img for img in page.all("img") if img["alt"].startswith("Line chart of the return per training "
                                                                          "episode of 2 chosen configurations"))
    labels = list(read_run(runs["mountaincar"], "mc", "run-1").labels.values())
    assert all(label in overlay["alt"] for label in labels)
    assert html.index('id="overlay"') < html.index('id="run-1-mountaincar-figures"')
    assert "chosen with --curve" in html


def test_provenance_comes_from_run_json_with_python_machine_and_date(runs):
    import json
    import os
    import platform

    run = json.loads((runs["robot"] / "run.json").read_text())
    assert run["python"] == platform.python_version() and run["machine"]["cores"] == os.cpu_count()
    # a shared run folder does not name its computer
    assert set(run["machine"]) == {"system", "processor", "cores"} and platform.node() not in run["machine"].values()
    shown = dict(read_run(runs["robot"], "robot", "run-1").provenance)
    assert shown["Python"] == run["python"] and shown["tdlab"] == run["tdlab"] and shown["numba"] == run["numba"]
    assert f"{os.cpu_count()} cores" in shown["machine"] and shown["date"].endswith("UTC")
    assert shown["agent-steps"] == f"{run['agent_steps']:,}" and shown["engine"] == "compiled"
    assert shown["executor"] == "local (one process)" and shown["threads"] == str(run["threads"])
