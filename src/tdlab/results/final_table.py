"""The end-of-run table of a study's summary, as words: one row per configuration, over its seeds.

The command line prints it after a run (``tdlab run``'s final table) and a
notebook shows it in a :class:`~tdlab.results.results.Results`' HTML summary;
both take their headings and cells from :func:`final_table`, so the two say
the same thing the same way.  The cells are plain text (a label is the user's
text, as given): each caller escapes them for where they go.
"""

from __future__ import annotations

import math

#: The heading of the column that names each configuration (its label).
CONFIGURATION = "configuration"


def format_statistic(mean: float | None, low: float | None = None, high: float | None = None) -> str:
    """``12.34``, or ``12.34 [10.00, 14.00]`` with a confidence interval; ``—`` for a missing value."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "—"
    if low is None:
        return f"{mean:.2f}"
    return f"{mean:.2f} [{low:.2f}, {high:.2f}]"


def _rate(value) -> str:
    return "—" if value is None or math.isnan(value) else f"{value:.1%}"


def final_table(summary) -> tuple[list[str], list[list[str]]]:
    """The headings and the rows (plain-text cells) of the final table of ``summary`` (``summary.csv``'s table).

    Columns: the configuration's label, seeds, the final-window return (mean
    [95% CI]), its IQM, the greedy test return when the study has test
    episodes, the success rates when its environment reports success, and the
    number of diverged seeds (always last).
    """
    headers = [CONFIGURATION, "seeds", "return, last 10% (mean [95% CI])", "IQM"]
    has_test = "test_return_mean" in summary.columns
    has_success = "train_success_rate" in summary.columns
    if has_test:
        headers.append("greedy test return")
    if has_success:
        headers.append("success train / test")
    headers.append("diverged")
    rows = []
    for _, row in summary.iterrows():
        cells = [str(row["label"]), str(row["seeds"]),
                 format_statistic(row["final_return_mean"], row["final_return_ci_low"], row["final_return_ci_high"]),
                 format_statistic(row.get("final_return_iqm"))]
        if has_test:
            cells.append(format_statistic(row["test_return_mean"], row["test_return_ci_low"],
                                          row["test_return_ci_high"]))
        if has_success:
            cells.append(f"{_rate(row['train_success_rate'])} / {_rate(row.get('test_success_rate_mean', math.nan))}")
        cells.append(str(row["diverged"]))
        rows.append(cells)
    return headers, rows
