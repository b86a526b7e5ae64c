"""Shared figure helpers: the non-interactive backend, facet layout, saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files; never open a window from a run
import matplotlib.pyplot as plt  # noqa: E402

# Titles and legends show user text (study names, case labels, values): a "$" there is a dollar,
# never the start of mathtext, whose parse errors would otherwise stop a figure.
matplotlib.rcParams["text.parse_math"] = False

DPI = 120


#: What every band of tdlab's figures is: said in each figure's caption.
BAND = "bands: 95% bootstrap CI of the mean over seeds (not the spread of the seeds)"


def caption(fig, text: str) -> None:
    """A caption under the figure that says what it shows (seeds, band, smoothing, which policy).

    It is placed by :func:`save`, below everything else drawn (rotated tick labels included).
    """
    fig._tdlab_caption = text


def _place_caption(fig) -> None:
    text = getattr(fig, "_tdlab_caption", None)
    if not text:
        return
    box = fig.get_tightbbox(fig.canvas.get_renderer())  # inches
    width, height = fig.get_figwidth(), fig.get_figheight()
    fig.text(max(box.x0, 0.0) / width, box.y0 / height - 0.08 / height, text, ha="left", va="top",
             fontsize=7.5, wrap=True, color="0.25")


def save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    _place_caption(fig)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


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
