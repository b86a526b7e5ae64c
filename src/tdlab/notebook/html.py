"""The HTML summary an object of tdlab shows when a Jupyter cell ends with it (its ``_repr_html_``).

One layout for every such object — a :class:`~tdlab.results.results.Results`,
a tuning study's result: a title, a short list of facts, a table and one
figure, embedded as a PNG so the notebook file holds it.  Every text given
here is the user's (a study's name, a configuration's label) and is
HTML-escaped, so a name like ``<script>`` shows as written and runs nothing.

>>> png, why = png_of(lambda path: draw_my_figure(path))   # draws into a temporary file
>>> html_summary("my-study", [("agents", "8")], table, png, no_figure=why)
"""

from __future__ import annotations

import base64
import html
import tempfile
from pathlib import Path
from typing import Callable, Iterable

#: At most this many rows of a table are shown; the rest are counted under it.
MAX_ROWS = 50
#: A caption that says where the whole table is, for the rows left out (``{more}``: how many).
MORE_ROWS = "… and {more} more rows"


def png_of(draw: Callable[[Path], object]) -> tuple[bytes | None, str | None]:
    """``(png, None)``: the figure ``draw(path)`` writes as a PNG at ``path``; or ``(None, why)`` if none was drawn.

    ``draw`` is one of tdlab's figure functions (which write files), given a
    path in a temporary folder that is removed afterwards: nothing is written
    where the user works.  A figure with nothing to draw
    (:class:`~tdlab.plots.style.NoData`) gives its reason; any other failure
    gives the error's name and message, so a display never raises.
    """
    from tdlab.excerpt import shorten
    from tdlab.plots.style import NoData

    with tempfile.TemporaryDirectory(prefix="tdlab-figure-") as folder:
        path = Path(folder) / "figure.png"
        try:
            draw(path)
            return path.read_bytes(), None
        except NoData as reason:
            return None, str(reason)
        except Exception as exc:  # noqa: BLE001 - a repr must not raise; the reason is shown instead
            return None, f"the figure could not be drawn ({type(exc).__name__}: {shorten(str(exc), 200)})"


def html_summary(title: str, facts: Iterable[tuple[str, str]], table=None, figure_png: bytes | None = None, *,
                 no_figure: str | None = None, figure_alt: str = "", table_caption: str = "",
                 max_rows: int = MAX_ROWS) -> str:
    """One self-contained HTML fragment: ``title``, the ``facts`` (name, value) pairs, ``table``, the figure.

    ``table`` is a :class:`pandas.DataFrame` of what to show (formatted cells;
    its index is left out), or None.  ``figure_png`` is a PNG's bytes, embedded
    as a ``data:`` URI; without one, ``no_figure`` (why there is none) is shown
    in its place.  ``figure_alt`` is the image's alternative text,
    ``table_caption`` the table's caption.  Tables longer than ``max_rows``
    show their first ``max_rows`` rows and say how many more there are.
    """
    parts = ['<div class="tdlab-summary">', f"<h3>{html.escape(str(title))}</h3>"]
    listed = [(str(name), str(value)) for name, value in facts]
    if listed:
        parts.append('<table class="tdlab-facts">')
        parts += [f'<tr><th style="text-align:left">{html.escape(name)}</th>'
                  f'<td style="text-align:left">{html.escape(value)}</td></tr>' for name, value in listed]
        parts.append("</table>")
    if table is not None:
        shown = table.head(max_rows)
        parts.append(shown.to_html(index=False, escape=True, border=0, na_rep="—", classes="tdlab-table"))
        notes = [table_caption] if table_caption else []
        if len(table) > len(shown):
            notes.append(MORE_ROWS.format(more=len(table) - len(shown)))
        parts += [f"<p><small>{html.escape(note)}</small></p>" for note in notes]
    if figure_png is not None:
        uri = "data:image/png;base64," + base64.b64encode(figure_png).decode("ascii")
        parts.append(f'<img src="{uri}" alt="{html.escape(figure_alt, quote=True)}" style="max-width:100%">')
    elif no_figure:
        parts.append(f"<p><em>No figure: {html.escape(no_figure)}</em></p>")
    parts.append("</div>")
    return "\n".join(parts)
