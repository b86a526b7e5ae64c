"""The report's summary tables: columns, formatted cells and the values they sort by.

A cell carries the text a reader sees and the value the page sorts by
(``data-sort``): numbers sort as numbers, a missing value ("—") sorts last in
both directions.  The table model knows nothing of HTML; the template draws it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import pandas as pd

MISSING = "—"


@dataclass(frozen=True)
class Cell:
    text: str
    sort: str = ""                   # the value to sort by ("" = missing, last)
    numeric: bool = True
    classes: tuple[str, ...] = ()
    note: str = ""                   # a word beside the value (e.g. "best"), also read by screen readers
    title: str = ""                  # a tooltip (e.g. a grid configuration's label on its index)


@dataclass(frozen=True)
class Column:
    header: str
    group: str = ""                  # the spanning header above it ("" = none)
    numeric: bool = True
    title: str = ""                  # a longer explanation (the header's tooltip and the table notes)


@dataclass
class Table:
    caption: str
    columns: list[Column]
    rows: list[list[Cell]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    row_header: int = 0              # the column whose cells are the rows' headers (th scope="row")

    @property
    def groups(self) -> list[tuple[str, int]]:
        """The spanning header row: (group, number of columns under it), in order."""
        spans: list[tuple[str, int]] = []
        for column in self.columns:
            if spans and spans[-1][0] == column.group:
                spans[-1] = (column.group, spans[-1][1] + 1)
            else:
                spans.append((column.group, 1))
        return spans

    @property
    def grouped(self) -> bool:
        return any(column.group for column in self.columns)


def _finite(value) -> bool:
    try:
        return value is not None and not pd.isna(value) and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def number(value, digits: int = 2) -> Cell:
    if not _finite(value):
        return Cell(MISSING)
    return Cell(f"{float(value):,.{digits}f}", repr(float(value)))


def integer(value) -> Cell:
    if not _finite(value):
        return Cell(MISSING)
    return Cell(f"{int(value):,}", str(int(value)))


def percent(value) -> Cell:
    if not _finite(value):
        return Cell(MISSING)
    return Cell(f"{float(value):.1%}", repr(float(value)))


def interval(low, high, as_percent: bool = False) -> Cell:
    """A 95% CI ``[low, high]``, sorted by its lower end."""
    if not (_finite(low) and _finite(high)):
        return Cell(MISSING)
    show = (lambda v: f"{float(v):.1%}") if as_percent else (lambda v: f"{float(v):,.2f}")
    return Cell(f"[{show(low)}, {show(high)}]", repr(float(low)))


def text(value) -> Cell:
    shown = MISSING if value is None or (not isinstance(value, str) and pd.isna(value)) else str(value)
    return Cell(shown, "" if shown == MISSING else shown, numeric=False)


@dataclass(frozen=True)
class Stat:
    """A summary column: when it exists, its header and how to make its cell from a summary row."""

    column: Column
    needs: str                               # the summary.csv column it needs
    cell: Callable[[pd.Series], Cell]


STATS: tuple[Stat, ...] = (
    Stat(Column("seeds", title="agents of the configuration"), "seeds", lambda r: integer(r["seeds"])),
    Stat(Column("mean", "final training return", title="mean over seeds of each seed's mean return over its last "
                                                        "10% of training episodes"),
         "final_return_mean", lambda r: number(r["final_return_mean"])),
    Stat(Column("95% CI", "final training return", title="95% bootstrap confidence interval of that mean"),
         "final_return_ci_low", lambda r: interval(r["final_return_ci_low"], r["final_return_ci_high"])),
    Stat(Column("IQM", "final training return", title="interquartile mean over seeds (middle 50% of the seeds)"),
         "final_return_iqm", lambda r: number(r["final_return_iqm"])),
    Stat(Column("mean", "greedy test return", title="mean over seeds of the greedy (ε = 0) test return"),
         "test_return_mean", lambda r: number(r["test_return_mean"])),
    Stat(Column("95% CI", "greedy test return", title="95% bootstrap confidence interval of that mean"),
         "test_return_ci_low", lambda r: interval(r["test_return_ci_low"], r["test_return_ci_high"])),
    Stat(Column("training", "success rate", title="share of training episodes that reached the goal, mean over seeds"),
         "train_success_rate", lambda r: percent(r["train_success_rate"])),
    Stat(Column("adjusted", "success rate", title="successes / (episodes − episodes before the first arrival), "
                                                 "mean over seeds"),
         "adjusted_success_rate", lambda r: percent(r["adjusted_success_rate"])),
    Stat(Column("greedy test", "success rate", title="share of greedy test episodes that reached the goal, mean "
                                                    "over seeds"),
         "test_success_rate_mean", lambda r: percent(r["test_success_rate_mean"])),
    Stat(Column("test 95% CI", "success rate", title="95% bootstrap confidence interval of the greedy test rate"),
         "test_success_rate_ci_low",
         lambda r: interval(r["test_success_rate_ci_low"], r["test_success_rate_ci_high"], as_percent=True)),
    Stat(Column("diverged", title="seeds whose TD error stopped being finite (left out of the statistics)"),
         "diverged", lambda r: _diverged(r["diverged"])),
)


def _diverged(value) -> Cell:
    cell = integer(value)
    return Cell(cell.text, cell.sort, classes=("alarm",)) if _finite(value) and int(value) > 0 else cell


def stats_present(summaries: list[pd.DataFrame]) -> list[Stat]:
    """The summary columns that at least one of ``summaries`` has."""
    return [s for s in STATS if any(s.needs in summary.columns for summary in summaries)]


def stat_cells(row: pd.Series, stats: list[Stat]) -> list[Cell]:
    return [stat.cell(row) if stat.needs in row.index else Cell(MISSING) for stat in stats]


def mark_best(table: Table, column_header: tuple[str, str], groups: list[str] | None = None) -> None:
    """Mark the row(s) with the highest value of the column (group, header) as "best".

    ``groups`` (one per row) keeps rows that are not comparable apart (runs on
    different environments): the best is marked within each group.
    """
    index = next((i for i, c in enumerate(table.columns) if (c.group, c.header) == column_header), None)
    if index is None:
        return
    groups = groups or [""] * len(table.rows)
    for group in dict.fromkeys(groups):
        rows = [row for row, g in zip(table.rows, groups) if g == group]
        values = [float(row[index].sort) for row in rows if row[index].sort]
        if len(set(values)) < 2:
            continue  # one value, or all tied: no row stands out
        best = max(values)
        for row in rows:
            cell = row[index]
            if cell.sort and float(cell.sort) == best:
                row[index] = Cell(cell.text, cell.sort, cell.numeric, cell.classes + ("best",), "best", cell.title)
