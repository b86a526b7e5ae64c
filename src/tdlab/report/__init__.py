"""A study report to hand in or share: one self-contained HTML page per run or comparison of runs.

>>> import tdlab
>>> tdlab.report("runs/lab7", out="lab7.html")                              # one run
>>> tdlab.report(["runs/a", "runs/b"], out="a-vs-b.html", curves=["a:cos, alpha=0.002"])

For one run the page holds the study's name and description, its summary table
(sortable by any column), every figure of the run folder with a caption saying
what it shows, the resolved study as YAML (collapsible) and how the run ran
(provenance).  For several runs it starts with a comparison: their studies side
by side with the differences marked, every summary row in one table, and the
learning curves of chosen configurations overlaid in one figure with their
bands (by default the best configuration of each run); each run's own pages
follow.  The file needs nothing else to be read (figures are embedded, no
script, style or font is fetched), reads on a phone and prints to PDF with a
page break before each run.

Modules: :mod:`~tdlab.report.figures` (what each figure shows: the one source of
the captions), :mod:`~tdlab.report.run_view` (one run folder arranged for the
page), :mod:`~tdlab.report.compare` (runs side by side, curve choice),
:mod:`~tdlab.report.overlay` (the overlaid curves), :mod:`~tdlab.report.tables`
(summary cells and sort values), :mod:`~tdlab.report.page` (templates, the
Content-Security-Policy, the atomic write).
"""

from __future__ import annotations

import datetime as dt
import re
from pathlib import Path
from typing import Iterable

from tdlab.errors import UserError

__all__ = ["report"]


def _keys(folders: list[Path]) -> list[str]:
    """How the report names each run: its folder's name, or the folder as given when two names clash."""
    names = [f.resolve().name or str(f) for f in folders]
    return [name if names.count(name) == 1 else str(folder) for name, folder in zip(names, folders)]


def _anchor(index: int, key: str) -> str:
    return f"run-{index + 1}-" + (re.sub(r"[^a-zA-Z0-9]+", "-", key).strip("-").lower() or "run")


def _check_runs(runs: Iterable[str | Path] | str | Path) -> list[Path]:
    folders = [Path(runs)] if isinstance(runs, (str, Path)) else [Path(r) for r in runs]
    if not folders:
        raise UserError("RUN: give at least one run folder")
    seen: dict[Path, Path] = {}
    for folder in folders:
        resolved = folder.resolve()
        if resolved in seen:
            raise UserError(f"RUN {folder}: given twice (as {seen[resolved]} and {folder})")
        seen[resolved] = folder
    return folders


def build_context(runs: Iterable[str | Path] | str | Path, curves: list[str] | None = None,
                  title: str | None = None) -> dict:
    """Everything the page shows, read from the run folders (nothing is written)."""
    from tdlab._version import __version__
    from tdlab.report import compare
    from tdlab.report.overlay import draw_overlay
    from tdlab.report.run_view import Figure, png_size, read_run, data_uri

    folders = _check_runs(runs)
    keys = _keys(folders)
    views = [read_run(folder, key, _anchor(i, key)) for i, (folder, key) in enumerate(zip(folders, keys))]
    several = len(views) > 1
    context: dict = {
        "title": title or (views[0].title if not several else "Comparison: " + " vs ".join(v.title for v in views)),
        "runs": views,
        "several": several,
        "tdlab_version": __version__,
        "made": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "comparison": None,
        "overlay": None,
    }
    if several:
        context["comparison"] = {
            "studies": compare.side_by_side([v.results.config for v in views]),
            "provenance": compare.provenance_side_by_side(views),
            "summary": compare.combined_summary(views),
            "highlights": compare.combined_highlights(views),
        }
    if several or curves:
        choices = compare.choose_curves(views, list(curves or []))
        if choices:
            png, caption, alt = draw_overlay(choices, several)
            width, height = png_size(png) or (0, 0)
            how = ("chosen with --curve" if curves else
                   "by default the best configuration of each run (highest mean final training return); "
                   "choose others with --curve")
            context["overlay"] = {"figure": Figure("(drawn for this report)", "Learning curves overlaid", caption,
                                                   alt, data_uri(png), width, height), "how": how}
    return context


def report(runs: Iterable[str | Path] | str | Path, out: str | Path, *, force: bool = False,
           curves: list[str] | None = None, title: str | None = None) -> Path:
    """Write the HTML report of one or several run folders to ``out``; return its path.

    ``curves`` names the configurations whose learning curves are overlaid in one
    figure (``LABEL``, ``RUN:LABEL`` or ``#N``; see
    :func:`tdlab.report.compare.choose_curves`); by default, with several runs,
    the best configuration of each.  ``title`` replaces the page's title (the
    study's name, or the names of the compared studies).  An existing ``out``
    is replaced only with ``force``; the file is written whole or not at all.
    """
    from tdlab.report import page

    target = page.check_out_file(Path(out), force)
    html = page.render(build_context(runs, curves, title))
    return page.write_atomically(target, html)
