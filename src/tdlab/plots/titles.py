"""What a run is called on its figures and report page: the study's name, and what the run changed.

A run made with ``--seeds``, ``--episodes`` or ``--set`` (``seeds=``,
``episodes=``, ``set=`` from Python) is not the study its name names; run.json
keeps those changes as ``overrides`` (see docs/reference.md), and every figure
and report page of the run says them after the name, e.g.
``lab7-linear-cartpole (modified: seeds=3, episodes=200, learner.alpha=0.01)``.
"""

from __future__ import annotations

import json

#: Longest a changed value is shown in a title (a whole grid given with --set is cut short).
MAX_VALUE_CHARS = 40
#: Longest the list of changes is shown in a title; the report's facts list shows it whole.
MAX_CHANGES_CHARS = 160
#: The top-level keys first (as the CLI's flags), then the dotted keys of --set in their order.
FIRST = ("seeds", "episodes")


def _value(value, limit: int | None) -> str:
    text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False, default=str)
    if limit is not None and len(text) > limit:
        text = text[:limit - 1] + "…"
    return text


def changes(run: dict, limit: int | None = MAX_VALUE_CHARS) -> list[str]:
    """``key=value`` for each override recorded in run.json (empty for an unmodified run or an older folder)."""
    overrides = run.get("overrides") if isinstance(run, dict) else None
    if not isinstance(overrides, dict) or not overrides:
        return []
    keys = [k for k in FIRST if k in overrides] + [k for k in overrides if k not in FIRST]
    return [f"{key}={_value(overrides[key], limit)}" for key in keys]


def modified(run: dict) -> str:
    """"modified: seeds=3, learner.alpha=0.01" (short enough for a title), or "" for an unmodified run."""
    listed = changes(run)
    if not listed:
        return ""
    text = ", ".join(listed)
    if len(text) > MAX_CHANGES_CHARS:
        text = text[:MAX_CHANGES_CHARS - 1] + "…"
    return f"modified: {text}"


def suffix(run: dict) -> str:
    """" (modified: …)" to follow a title, or "" for an unmodified run."""
    change = modified(run)
    return f" ({change})" if change else ""


def run_title(config: dict, run: dict) -> str:
    """The study's name, followed by what the run changed, if anything."""
    return str((config or {}).get("name", "")) + suffix(run)
