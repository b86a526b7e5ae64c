"""Where ``--address`` points, and whether anything answers there, before Ray is asked to join it.

``ray.init(address=...)`` retries for minutes when nothing listens at the
address, and ``auto`` with a stale record of a cluster that has gone does the
same.  :func:`check_reachable` resolves the address the way Ray does
(``RAY_ADDRESS`` first when set; ``auto``: the cluster recorded by the last
``ray start`` in ``$RAY_TMPDIR/ray/ray_current_cluster``, ``/tmp`` by default)
and opens a plain TCP connection to it with a timeout of a few seconds; where
none opens, the run is refused (exit status 2) naming the address, before any
agent is built.  ``auto`` with no record and no ``RAY_ADDRESS`` is left to Ray,
which then answers at once (it looks for Ray processes on this machine).
Standard library only: the CLI checks this before it imports anything heavy.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

from tdlab.errors import UserError

#: Seconds to wait for the cluster's port to accept a connection.
REACH_SECONDS = 5.0


def recorded_cluster_file() -> Path:
    """The file in which ``ray start`` records the address of the latest cluster on this machine."""
    return Path(os.environ.get("RAY_TMPDIR") or "/tmp") / "ray" / "ray_current_cluster"


def resolve(address: str) -> tuple[str | None, str]:
    """(the ``HOST:PORT`` or ``ray://HOST:PORT`` Ray will join, where that came from); None: left to Ray."""
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if env and env != "auto":
        return env, f"RAY_ADDRESS={env}"
    if address != "auto":
        return address, address
    record = recorded_cluster_file()
    try:
        text = record.read_text(errors="replace").strip()
    except OSError:
        return None, address
    return (text or None), f"auto ({text[:80]}, recorded in {record})"


def host_and_port(address: str) -> tuple[str, int] | None:
    """``ray://host:10001`` or ``host:6379`` → (host, port); None if the text has no port."""
    target = address.split("://", 1)[-1].split("/", 1)[0]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        return None
    return host.strip("[]"), int(port)


def check_reachable(address: str, seconds: float = REACH_SECONDS) -> None:
    """Refuse (:class:`UserError`) an address, ``auto`` included, where no cluster accepts a connection."""
    target, described = resolve(address)
    if target is None:
        return
    parts = host_and_port(target)
    if parts is None:
        if target != address:  # Ray would read it from RAY_ADDRESS or the record and fail in its own way
            raise UserError(f"--address {address}: {described} is no HOST:PORT address")
        return  # a form Ray may know (it refuses what it does not, at once)
    try:
        socket.create_connection(parts, timeout=seconds).close()
    except OSError as exc:
        reason = "no answer within {:g} s".format(seconds) if isinstance(exc, socket.timeout) else (exc.strerror or exc)
        where = "there" if described == address else f"at {described}"
        raise UserError(f"--address {address}: no Ray cluster answers {where} ({reason}); start one with "
                        "`ray start --head`, or give its address") from None
