"""Whether the Ray cluster a run uses requires a token, and the one-line warning when it does not.

Ray 2.61 and later require a token by default (``RAY_AUTH_MODE`` unset or
``token``); ``RAY_AUTH_MODE=disabled`` turns that off, and then anyone who can
reach the cluster's ports can run code on it.  Each side refuses a mismatch
(a cluster with authentication off rejects a client that sends a token, one
with it on rejects a client that sends none), so once this process has
joined a cluster its own mode is the cluster's.  The check therefore reads
this process's mode after ``ray.init``, whether tdlab joined a cluster
(``--address``, ``RAY_ADDRESS``), started its own instance (which listens on
every network interface of this machine, not only on localhost), or was
handed a Ray the caller had initialised.  With Ray's default nothing is
printed; docs/cluster.md says how to keep a cluster private.  A connection
that Ray's authentication refuses is said in one line too
(:func:`refused_message`): which side has which mode, and what to do.
"""

from __future__ import annotations

import os
import sys
from typing import TextIO

#: The warning printed (on stderr) when the Ray a run uses has token authentication off.
AUTH_OFF_WARNING = ("warning: this Ray cluster has token authentication off (RAY_AUTH_MODE=disabled): anyone who "
                    "can reach its ports can run code on it; turn it on with one token on every node, or keep its "
                    "ports on a private network (docs/cluster.md)")


def token_auth_on() -> bool:
    """Whether this process's Ray uses token authentication (after ``ray.init``: whether the cluster does)."""
    try:
        from ray._raylet import AuthenticationMode, get_authentication_mode
    except ImportError:  # a Ray that moved them: read the documented variable (its default is token)
        return os.environ.get("RAY_AUTH_MODE", "token").strip().lower() != "disabled"
    return get_authentication_mode() == AuthenticationMode.TOKEN


def warn_if_auth_off(stream: TextIO | None = None) -> bool:
    """Print :data:`AUTH_OFF_WARNING` (on ``stream``, stderr by default) if authentication is off; whether it did."""
    if token_auth_on():
        return False
    print(AUTH_OFF_WARNING, file=stream or sys.stderr, flush=True)
    return True


def refused_message(where: str) -> str:
    """What to say when Ray's authentication refused this process (``where``: the option that named the cluster)."""
    if token_auth_on():
        why = "this machine sends a token; the cluster has authentication off, or another token"
        fix = "turn the cluster's authentication on, or copy its token here"
    else:
        why = "the cluster requires a token; RAY_AUTH_MODE=disabled here sends none"
        fix = "unset RAY_AUTH_MODE and copy the cluster's token here"
    return f"{where}: the Ray cluster refused this connection ({why}): {fix} (docs/cluster.md)"
