"""How :class:`~tdlab.results.results.Results` show themselves (Jupyter's ``_repr_html_``, the ``repr``).

The summary is drawn and titled by layers above this one (:mod:`tdlab.notebook`,
:mod:`tdlab.plots`), which the results must not import: tdlab's package
(``tdlab/__init__.py``, imported before any of its modules) installs the two
functions here.  Until then (never, in practice) a plain table stands in.
"""

from __future__ import annotations

from typing import Callable

_html: Callable[[object], str] | None = None
_text: Callable[[object], str] | None = None


def install(html: Callable[[object], str], text: Callable[[object], str]) -> None:
    """Use ``html(results)`` for ``Results._repr_html_`` and ``text(results)`` for its ``repr``."""
    global _html, _text
    _html, _text = html, text


def html(results) -> str:
    if _html is not None:
        return _html(results)
    return results.summary.to_html(index=False, escape=True)


def text(results) -> str:
    if _text is not None:
        return _text(results)
    return f"<tdlab Results: {len(results.summary)} configurations, {len(results.agents)} agents>"
