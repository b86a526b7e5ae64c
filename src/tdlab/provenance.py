"""Where and when a run ran, for its ``run.json``: the Python, the machine (no host name) and the date.

A report or a colleague reading a run folder months later needs to know what
produced it; the host name is left out, so a shared run folder does not name
the computer it came from.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
from pathlib import Path


def processor_name() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            if line.lower().startswith(("model name", "hardware")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment() -> dict:
    """``python``, ``machine`` (system, processor, cores) and ``date`` (UTC, ISO 8601) of this run."""
    return {
        "python": platform.python_version(),
        "machine": {"system": platform.platform(terse=True), "processor": processor_name(),
                    "cores": os.cpu_count()},
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    }
