"""Figure layouts fixed in inches before anything is drawn, so that a figure is laid out once.

matplotlib's automatic layouts (``tight_layout``, ``constrained_layout``,
``bbox_inches="tight"``) find the room each label needs by laying the whole
figure out and measuring it, once per pass; a figure of 36 panels paid for
four such passes before its one real drawing, which was nearly all of the time
``tdlab plot`` took.  Here the room is computed from the few strings that need
it (titles, tick labels, the caption), measured with the font alone, and the
panels are placed at those fixed positions: saving the figure draws it once.

:func:`panel_grid` makes a grid of panels with its title, an optional header
band (for a legend that stays outside the data) and its caption below.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from functools import lru_cache

import matplotlib
from matplotlib.font_manager import FontProperties
from matplotlib.ticker import MaxNLocator

TITLE_SIZE = 10
PANEL_TITLE_SIZE = 9
CAPTION_SIZE = 7.5
LINE_SPACING = 1.25   # a text line's height as a multiple of its font size
PAD = 0.12            # inches around the figure's content


@lru_cache(maxsize=1)
def _renderer():
    from matplotlib.backends.backend_agg import RendererAgg

    from tdlab.plots.style import DPI

    return RendererAgg(1, 1, DPI)  # the figures' own resolution: glyphs are hinted to its pixels


def text_width(text: str, size: float) -> float:
    """The width of one line of ``text`` at font ``size`` (points), in inches, measured with the figures' font."""
    if not text:
        return 0.0
    width, _, _ = _renderer().get_text_width_height_descent(text, FontProperties(size=size), ismath=False)
    return width / _renderer().dpi


def line_height(size: float) -> float:
    """The height of one text line at font ``size``, in inches."""
    return size * LINE_SPACING / 72


def wrap(text: str, width: float, size: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` inches at font ``size``.

    The text is measured once: its mean character width sets how many
    characters a line holds (with a margin for lines of wide letters).
    """
    if not text:
        return []
    per_char = text_width(text, size) / len(text)
    chars = max(20, int(width / max(per_char, 1e-6) * 0.95))
    return textwrap.wrap(text, chars) or [""]


def tick_label_size() -> float:
    """The font size of tick labels (matplotlib's ``xtick.labelsize``), in points."""
    return FontProperties(size=matplotlib.rcParams["xtick.labelsize"]).get_size_in_points()


@dataclass(frozen=True)
class Margins:
    """Room around the panels, in inches (measured or given)."""

    left: float = 0.75      # y tick labels and the y label
    right: float = 0.2
    bottom: float = 0.55    # x tick labels and the x label
    gap_x: float = 0.3      # between columns (shared y: no tick labels between them)
    gap_y: float = 0.2      # between rows, besides the panel titles


def panel_grid(rows: int, cols: int, *, panel: tuple[float, float], title: str, caption: str = "",
               panel_titles: list[str] | None = None, header: float = 0.0, margins: Margins = Margins(),
               subplot_kw: dict | None = None):
    """A figure of ``rows`` × ``cols`` panels laid out once: ``(fig, axes)`` with ``axes`` a rows × cols array.

    ``panel`` is a panel's (width, height) in inches; a panel is widened to fit
    the longest of ``panel_titles``.  Above the panels: ``title`` and
    ``header`` inches of free band (e.g. for a legend, see :func:`header_anchor`);
    below them ``caption``, wrapped to the figure's width.  The figure is marked
    so that :func:`tdlab.plots.style.save` saves it as laid out (one drawing).

    The panels do not share axes (matplotlib's shared axes rescale every
    sibling for each artist added, quadratic in the panels); call
    :func:`share_limits` once everything is drawn.  Set panel titles with
    :func:`title`, which places them without measuring the axes.
    ``subplot_kw`` goes to :meth:`matplotlib.figure.Figure.subplots` (e.g. ``{"projection": "3d"}``).
    """
    from tdlab.plots.style import subplots

    width, height = panel
    titled = bool(panel_titles) and any(panel_titles)
    if titled:
        width = max(width, max(text_width(t, PANEL_TITLE_SIZE) for t in panel_titles) + 0.1)
    title_band = line_height(PANEL_TITLE_SIZE) + 0.08 if titled else 0.0
    fig_width = margins.left + cols * width + (cols - 1) * margins.gap_x + margins.right
    title_lines = wrap(title, fig_width - 2 * PAD, TITLE_SIZE)
    top = PAD + len(title_lines) * line_height(TITLE_SIZE) + 0.08 + header + title_band
    caption_lines = wrap(caption, fig_width - 2 * PAD, CAPTION_SIZE)
    caption_height = len(caption_lines) * line_height(CAPTION_SIZE) + (0.1 if caption_lines else 0.0)
    gap_y = margins.gap_y + title_band
    fig_height = top + rows * height + (rows - 1) * gap_y + margins.bottom + caption_height + PAD
    fig, axes = subplots(rows, cols, squeeze=False, figsize=(fig_width, fig_height), subplot_kw=subplot_kw,
                             gridspec_kw=dict(left=margins.left / fig_width, right=1 - margins.right / fig_width,
                                              top=1 - top / fig_height,
                                              bottom=(margins.bottom + caption_height + PAD) / fig_height,
                                              wspace=margins.gap_x / width, hspace=gap_y / height))
    if title_lines:
        fig.text(0.5, 1 - PAD / fig_height, "\n".join(title_lines), ha="center", va="top", fontsize=TITLE_SIZE,
                 linespacing=LINE_SPACING)
    if caption_lines:
        fig.text(PAD / fig_width, (caption_height + PAD - 0.04) / fig_height, "\n".join(caption_lines), ha="left",
                 va="top", fontsize=CAPTION_SIZE, color="0.25", linespacing=LINE_SPACING)
    fig._tdlab_laid_out = True
    fig._tdlab_header = (1 - (top - header - title_band) / fig_height, header / fig_height)
    return fig, axes


def header_anchor(fig) -> tuple[float, float]:
    """Where a legend in the header band of :func:`panel_grid` goes: (x, y) of its upper centre, figure fraction."""
    top, _ = fig._tdlab_header
    return 0.5, top


def title(ax, text: str, size: float = PANEL_TITLE_SIZE) -> None:
    """A panel's title just above it, at a fixed height (matplotlib otherwise measures the axes to place it)."""
    ax.set_title(text, fontsize=size, y=1.0, pad=4)


#: Intervals between major ticks on a panel of a grid (:func:`share_limits`).
PANEL_TICKS = 4


class InsideLocator(MaxNLocator):
    """matplotlib's ``MaxNLocator``, less the ticks outside the axis's range.

    ``MaxNLocator`` also returns a tick beyond each end of the range; matplotlib
    makes a tick (two lines and two labels, about a millisecond of CPU) for every
    location and then draws only those inside, so the figure is the same
    without them, and a grid of dozens of panels is drawn a tenth or so faster.
    """

    def __call__(self):
        low, high = sorted(self.axis.get_view_interval())
        ticks = self.tick_values(low, high)
        slack = (high - low) * 1e-6  # wider than matplotlib's own test of "inside": no drawn tick is dropped
        return ticks[(ticks >= low - slack) & (ticks <= high + slack)]


def inside_locator(nbins: int = PANEL_TICKS) -> InsideLocator:
    """The ticks of a panel: at most ``nbins`` intervals at 1, 2, 2.5 or 5 × a power of ten, inside its range."""
    return InsideLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10])


def share_limits(axes, x: bool = True, y: bool = True) -> None:
    """Give the visible panels of a grid one x range and/or one y range (the union of their own), once.

    The tick labels between panels are then hidden: each row's leftmost panel
    keeps its y labels and each column's lowest visible panel its x labels.
    ``axes`` is the rows × cols array of :func:`panel_grid`.
    """
    import numpy as np

    grid = np.asarray(axes, dtype=object)
    shown = [ax for ax in grid.flat if ax.get_visible()]
    drawn = [ax for ax in shown if ax.has_data()] or shown  # an empty panel's default 0 … 1 is no range
    if not shown:
        return
    if x:
        lows, highs = zip(*(ax.get_xlim() for ax in drawn))
        for ax in shown:
            ax.set_xlim(min(lows), max(highs))
    if y:
        lows, highs = zip(*(ax.get_ylim() for ax in drawn))
        for ax in shown:
            ax.set_ylim(min(lows), max(highs))
    # Small multiples read with a few ticks; each tick costs two lines and a label to make and draw.
    for ax in shown:
        for axis, limited in ((ax.xaxis, x), (ax.yaxis, y)):
            if limited and axis.get_scale() == "linear":
                axis.set_major_locator(inside_locator())
    rows, cols = grid.shape
    for r in range(rows):
        for c in range(cols):
            ax = grid[r, c]
            lowest = r == rows - 1 or not grid[r + 1, c].get_visible()
            if x and not lowest:
                ax.tick_params(labelbottom=False)
            if y and c > 0:
                ax.tick_params(labelleft=False)


def grid_lines(axes, alpha: float = 0.3) -> None:
    """Light grid lines at the major ticks of each visible panel, two line collections per panel.

    matplotlib's ``ax.grid()`` draws one line per tick, a few hundred artists
    on a figure of many panels; once the ranges are final (after
    :func:`share_limits`) the same lines are two artists per panel, drawn as
    ``ax.grid`` draws them (below the lines, above the bands).
    """
    import numpy as np
    from matplotlib.collections import LineCollection

    colour, width = matplotlib.rcParams["grid.color"], matplotlib.rcParams["grid.linewidth"]
    for ax in np.asarray(axes, dtype=object).flat:
        if not ax.get_visible():
            continue
        for ticks, limits, transform, vertical in ((ax.get_xticks(), ax.get_xlim(), ax.get_xaxis_transform(), True),
                                                   (ax.get_yticks(), ax.get_ylim(), ax.get_yaxis_transform(), False)):
            low, high = sorted(limits)
            inside = [t for t in ticks if low <= t <= high]
            segments = [[(t, 0), (t, 1)] if vertical else [(0, t), (1, t)] for t in inside]
            ax.add_collection(LineCollection(segments, colors=colour, linewidths=width, alpha=alpha, zorder=1.5,
                                             transform=transform), autolim=False)
