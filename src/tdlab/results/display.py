"""What :class:`~tdlab.results.results.Results` need from the layers above them: figures and summaries.

``Results.save`` draws the run's figures by default, and a Jupyter cell ending
in a ``Results`` shows a summary with its learning curves; both are drawn by
layers above this one (:mod:`tdlab.plots`, :mod:`tdlab.notebook`), which the
results must not import.  tdlab's package (``tdlab/__init__.py``, imported
before any of its modules) installs them here; until then (never, in
practice) a plain table stands in for the summary.
"""

from __future__ import annotations

from typing import Callable

_html: Callable[[object], str] | None = None
_text: Callable[[object], str] | None = None
_figures: Callable | None = None


def install(html: Callable[[object], str], text: Callable[[object], str], figures: Callable) -> None:
    """Use ``html(results)`` for ``Results._repr_html_``, ``text(results)`` for its ``repr``, ``figures`` to draw."""
    global _html, _text, _figures
    _html, _text, _figures = html, text, figures


def figure_drawer() -> Callable:
    """The function that draws a run's figures, ``draw(results, folder)`` (what ``Results.save`` uses by default)."""
    if _figures is None:
        raise RuntimeError("tdlab's package did not install its figure drawer (import tdlab first)")
    return _figures


def html(results) -> str:
    if _html is not None:
        return _html(results)
    return results.summary.to_html(index=False, escape=True)


def text(results) -> str:
    if _text is not None:
        return _text(results)
    return f"<tdlab Results: {len(results.summary)} configurations, {len(results.agents)} agents>"
