"""Executors: where a study's population runs.

- ``local`` (the default): the whole population in this process, on every
  core (:mod:`tdlab.executors.local`);
- ``ray``: contiguous shards of the population, each one task on a Ray
  cluster running the same compiled engine (:mod:`tdlab.executors.ray_executor`).

Both give the same results to the bit: every agent's randomness derives from
its global index, never from the shard or the thread that runs it.  Both keep
finished work as they go when they know the output folder, and resume from it
(:mod:`tdlab.executors.resume`).
"""

from __future__ import annotations

# How to run: light (standard library), so the CLI checks these options before the engine is imported.
from tdlab.executors.options import CHECKPOINT_EVERY, EXECUTORS, MAX_RETRIES, ExecutorOptions, require_ray  # noqa: F401

#: What needs the engine, loaded from :mod:`tdlab.executors.running` when first used (PEP 562).
_RUNNING = ("Outcome", "Status", "run_population")


def __getattr__(name: str):
    if name in _RUNNING:
        from tdlab.executors import running

        return getattr(running, name)
    raise AttributeError(f"module 'tdlab.executors' has no attribute {name!r}")
