"""The seconds a run spent simulating: one clock for the progress bar, the summary line and ``run.json``.

A run's *simulation seconds* are the wall-clock seconds from the start of
:func:`tdlab.api.execute` to the end of the simulation, less

* the seconds this process spent compiling (or loading) kernels, which
  ``run.json`` reports apart as ``compile_seconds`` (the local engine), and
* on Ray, the seconds before the first shard began to simulate (Ray's start,
  the tasks' scheduling, the workers' first compile or load; ``run.json``'s
  ``executor.startup_seconds``).  Once a shard simulates, the cluster is at
  work: a shard that starts later, or compiles later, is counted.

The progress bar reads the same clock while the run goes (it shows
``agent-steps this run / seconds()``), and ``run.json`` stores the clock's
final reading, so the three figures are one number.  Kept in its own light
module (no numba) because the command line makes it before the engine runs.
"""

from __future__ import annotations

import time
from typing import Callable


class SimulationClock:
    """Wall-clock seconds since :meth:`start`, less compile seconds and a held start-up."""

    def __init__(self) -> None:
        self._began: float | None = None
        self._held_since: float | None = None
        self._held = 0.0
        self._compiling: Callable[[], float] = lambda: 0.0

    def start(self, now: float | None = None) -> None:
        """The run starts (its first second is counted, unless held)."""
        self._began = time.perf_counter() if now is None else now

    def not_counting(self, compile_seconds: Callable[[], float]) -> None:
        """Leave out the seconds ``compile_seconds()`` says were spent compiling so far (a log's total)."""
        self._compiling = compile_seconds

    def hold(self, now: float | None = None) -> None:
        """Stop counting from ``now`` (default now) until :meth:`release` (Ray: until the first shard simulates)."""
        if self._held_since is None and self._began is not None:
            self._held_since = time.perf_counter() if now is None else now

    def release(self, at: float | None = None) -> None:
        """Count again from ``at`` (a :func:`time.perf_counter` reading, default now); a second release does nothing."""
        if self._held_since is None:
            return
        at = time.perf_counter() if at is None else at
        self._held += max(at - self._held_since, 0.0)
        self._held_since = None

    @property
    def held(self) -> bool:
        """Whether the clock is held now (nothing simulates yet)."""
        return self._held_since is not None

    def held_seconds(self, now: float | None = None) -> float:
        """The seconds the clock was held, up to ``now`` (default now)."""
        if self._held_since is None:
            return self._held
        return self._held + max((time.perf_counter() if now is None else now) - self._held_since, 0.0)

    def seconds(self, now: float | None = None) -> float:
        """Simulation seconds up to ``now`` (a :func:`time.perf_counter` reading, default now)."""
        if self._began is None:
            return 0.0
        now = time.perf_counter() if now is None else now
        return max(now - self._began - self.held_seconds(now) - self._compiling(), 0.0)
