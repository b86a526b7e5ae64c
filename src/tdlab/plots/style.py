"""Shared figure helpers: figures of their own (no pyplot), facet layout, saving.

tdlab's figures are files.  They are made as :class:`matplotlib.figure.Figure`
objects drawn by the Agg canvas, never through pyplot: pyplot's global state
(its backend, its list of open figures) is the user's — in Jupyter the inline
backend stays theirs, and their own ``plt.show()`` still shows their figures
after tdlab drew its own — and a figure tdlab makes never opens a window.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# Titles and legends show user text (study names, case labels, values): a "$" there is a dollar,
# never the start of mathtext, whose parse errors would otherwise stop a figure.
matplotlib.rcParams["text.parse_math"] = False

DPI = 120


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, **kwargs):
    """``(fig, axes)`` as :func:`matplotlib.pyplot.subplots` makes them, but a figure of tdlab's own (see above)."""
    figure_keys = {key: kwargs.pop(key) for key in ("layout", "constrained_layout", "tight_layout") if key in kwargs}
    fig = Figure(figsize=figsize, **figure_keys)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def colormap(name: str):
    """matplotlib's colour map ``name``."""
    return matplotlib.colormaps[name]


#: What every band of tdlab's figures is: said in each figure's caption.
BAND = "bands: 95% bootstrap CI of the mean over seeds (not the spread of the seeds)"


def caption(fig, text: str) -> None:
    """A caption under the figure that says what it shows (seeds, band, smoothing, which policy).

    It is placed by :func:`save`, below everything else drawn (rotated tick labels included); a
    figure laid out by :func:`tdlab.plots.layout.panel_grid` takes its caption there instead.
    """
    fig._tdlab_caption = text


#: zlib level of the PNG files (1 fastest … 9 smallest; matplotlib's default is 6).
PNG_COMPRESSION = 1


def save(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG at :data:`DPI` and close it.

    A figure laid out by :func:`tdlab.plots.layout.panel_grid` is saved as it
    stands: one drawing.  Any other figure is measured once (its tight bounding
    box), its caption is wrapped and placed below that box, and it is saved
    cropped to the box and the caption, which are known by then: one
    measurement and one drawing, where ``bbox_inches="tight"`` would measure
    again.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    # zlib level 1: a figure of many panels encodes several times faster, in a file about a fifth larger.
    png = {"compress_level": PNG_COMPRESSION}
    if getattr(fig, "_tdlab_laid_out", False):
        fig.savefig(path, dpi=DPI, pil_kwargs=png)
    else:
        fig.savefig(path, dpi=DPI, bbox_inches=_place_caption(fig), pil_kwargs=png)
    return path


def _place_caption(fig):
    """Put the caption under everything drawn; return the box (inches) that holds the figure and its caption."""
    from matplotlib.layout_engine import PlaceHolderLayoutEngine
    from matplotlib.transforms import Bbox

    from tdlab.plots.layout import CAPTION_SIZE, LINE_SPACING, PAD, line_height, text_width, wrap

    engine = fig.get_layout_engine()
    if engine is not None and not isinstance(engine, PlaceHolderLayoutEngine):
        engine.execute(fig)           # a constrained layout places the axes now, once,
        fig.set_layout_engine("none")  # and keeps them there: the box measured below stays true when saved
    box = fig.get_tightbbox(fig.canvas.get_renderer())  # inches
    text = getattr(fig, "_tdlab_caption", None)
    if not text:
        return box.padded(PAD)
    width, height = fig.get_figwidth(), fig.get_figheight()
    lines = wrap(text, max(box.width, 5.0), CAPTION_SIZE)
    x0, top = max(box.x0, 0.0), box.y0 - 0.08
    fig.text(x0 / width, top / height, "\n".join(lines), ha="left", va="top", fontsize=CAPTION_SIZE,
             color="0.25", linespacing=LINE_SPACING)
    right = max(box.x1, x0 + max(text_width(line, CAPTION_SIZE) for line in lines))
    bottom = top - len(lines) * line_height(CAPTION_SIZE)
    return Bbox.from_extents(min(box.x0, x0), bottom, right, box.y1).padded(PAD)


def facet_keys(varying: dict[str, list], hints: dict) -> tuple[str | None, str | None, list[str]]:
    """Choose (row key, column key, hue keys) among the varying keys.

    ``hints`` may name ``rows``, ``cols`` and ``hue``; otherwise the key with the
    most values is the hue (lines in one panel), the next ones the rows and columns.
    """
    keys = [k for k, v in varying.items() if len(v) > 1]
    rows = hints.get("rows") if hints.get("rows") in keys else None
    cols = hints.get("cols") if hints.get("cols") in keys else None
    hue = [hints["hue"]] if hints.get("hue") in keys else []
    rest = sorted((k for k in keys if k not in (rows, cols, *hue)), key=lambda k: -len(varying[k]))
    if not hue and rest:
        hue = [rest.pop(0)]
    if rows is None and rest:
        rows = rest.pop(0)
    if cols is None and rest:
        cols = rest.pop(0)
    return rows, cols, hue + rest


def short(key: str) -> str:
    """The last part of a dotted key: the name a legend shows."""
    return key.rsplit(".", 1)[-1]


class NoData(Exception):
    """A figure has nothing to draw (e.g. every agent diverged); the message says why, for ``skipped.txt``."""


#: Largest magnitude a figure draws: matplotlib's axis and colour-bar arithmetic overflows near
#: the float64 maximum (1.8e308), so values beyond this are reported instead of drawn.
MAX_DRAWABLE = 1e300


def drawable(values) -> bool:
    """Whether every value is finite and within ±:data:`MAX_DRAWABLE` (an empty array is drawable)."""
    import numpy as np

    values = np.asarray(values, dtype=float)
    return bool(np.isfinite(values).all() and (np.abs(values) <= MAX_DRAWABLE).all())
