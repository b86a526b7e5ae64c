"""How a run is stopped from outside: SIGTERM unwinds like Ctrl-C; and a pause for the kill tests.

``tdlab run`` keeps its finished work as it goes (:mod:`tdlab.executors.resume`).
A Ctrl-C (SIGINT) raises :class:`KeyboardInterrupt`, which unwinds through the
executors (a Ray run cancels its tasks) and ends with the ``--resume`` hint.
A SIGTERM (``kill PID``, a batch scheduler's time limit, ``docker stop``) must
do the same, so while a run is under way :func:`sigterm_interrupts` makes it
raise :class:`Terminated`, a :class:`KeyboardInterrupt`: every path that
handles Ctrl-C handles it too, and the command exits 143 (128 + 15) instead
of 130.  Like Python's own SIGINT handler, it raises between two bytecodes, so
a compiled block of episodes finishes first (a fraction of a second).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from typing import Iterator


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM while :func:`sigterm_interrupts` is in force."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


@contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated`; the previous handler comes back after it.

    Only the main thread can install a handler: elsewhere the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def sigterm_kept() -> Iterator[None]:
    """Put back :func:`sigterm_interrupts`'s handler if the block replaced it (``ray.init`` installs its own).

    Ray's driver handler calls ``sys.exit(15)``, which would skip the hint; a
    handler that is not ours (a Python caller's, or none) is left as Ray set it.
    """
    ours = threading.current_thread() is threading.main_thread() and \
        signal.getsignal(signal.SIGTERM) is _raise_terminated
    try:
        yield
    finally:
        if ours:
            signal.signal(signal.SIGTERM, _raise_terminated)


#: TEST ONLY: the environment variable that names a moment where ``tdlab run`` pauses (see :func:`pause_for_test`).
PAUSE_VARIABLE = "TDLAB_TEST_PAUSE_AT"
#: The moments :func:`pause_for_test` knows.
PAUSE_MOMENTS = ("simulation-end", "final-write")


def pause_for_test(moment: str) -> None:
    """TEST ONLY: if ``TDLAB_TEST_PAUSE_AT`` names ``moment``, say so on stderr and sleep until killed.

    tests/test_kill_resume.py sets it to SIGKILL a real ``tdlab run`` at an
    exact point (``simulation-end``: the simulation is over and its final
    state kept; ``final-write``: inside the write of the run folder, some files
    staged).  Unset (always, outside those tests) it costs one dictionary look-up.
    """
    if os.environ.get(PAUSE_VARIABLE) != moment:
        return
    sys.stderr.write(f"tdlab test pause: {moment}\n")
    sys.stderr.flush()
    while True:
        time.sleep(60)
