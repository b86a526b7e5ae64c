"""How a population is to be run (``--executor``, ``--shards`` …): options checked before any work.

This module is light on purpose (the standard library and tdlab's errors):
the CLI validates these options before it imports the engine, so a refused
option answers at once.  :mod:`tdlab.executors` re-exports every name.
"""

from __future__ import annotations

from dataclasses import dataclass

from tdlab.errors import UserError

EXECUTORS = ("local", "ray")
#: Default seconds between two checkpoints of the local engine.
CHECKPOINT_EVERY = 60.0
#: Default retries of a shard whose worker or node died.
MAX_RETRIES = 3


@dataclass(frozen=True)
class ExecutorOptions:
    """How to run a population; validated on construction (a UserError names the bad option)."""

    kind: str = "local"
    address: str | None = None
    shards: int | None = None
    cpus_per_shard: int | None = None
    max_retries: int = MAX_RETRIES
    checkpoint_every: float = CHECKPOINT_EVERY

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise UserError(f"--executor: must be one of {', '.join(EXECUTORS)} (got {self.kind!r})")
        if self.kind == "local":
            for name, value in (("--address", self.address), ("--shards", self.shards),
                                ("--cpus-per-shard", self.cpus_per_shard)):
                if value is not None:
                    raise UserError(f"{name}: only with --executor ray (got {value!r} with --executor local)")
        if self.shards is not None and self.shards < 1:
            raise UserError(f"--shards: needs at least 1 (got {self.shards})")
        if self.cpus_per_shard is not None and self.cpus_per_shard < 1:
            raise UserError(f"--cpus-per-shard: needs at least 1 (got {self.cpus_per_shard})")
        if self.max_retries < 0:
            raise UserError(f"--max-retries: must be 0 or more (got {self.max_retries})")
        if not self.checkpoint_every >= 0:
            raise UserError(f"--checkpoint-every: must be 0 or more seconds (got {self.checkpoint_every})")
        if self.kind == "ray":
            ray = require_ray()
            # Before any agent is built: Ray itself would retry for minutes.  A Ray already initialised
            # in this process (a notebook) is used as it is, whatever the address says.
            if self.address is not None and not ray.is_initialized():
                from tdlab.executors.ray_address import check_reachable

                check_reachable(self.address)


def require_ray():
    """The ``ray`` module, or a UserError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError("--executor ray: Ray is not installed; install it with pip install 'tdlab[ray]'") from None
    return ray
