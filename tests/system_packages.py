"""Tests that need a program the operating system provides, not pip: found, skipped, or failed on purpose.

The README's test command must pass on a fresh machine that has only Python,
so a test needing Debian's Chromium, a C/C++ compiler or an older CPython skips
there with a message naming the package.  CI installs every such package first
and sets ``TDLAB_REQUIRE_ALL=1``: then a missing one fails the test instead, so
a broken CI machine can never pass by skipping.
"""

from __future__ import annotations

import os

import pytest

REQUIRE_ALL = "TDLAB_REQUIRE_ALL"


def required_everywhere() -> bool:
    """Whether missing system packages are failures (CI) rather than skips (a fresh machine)."""
    return os.environ.get(REQUIRE_ALL, "").strip() not in ("", "0")


def require(found: str | None, package: str, install: str) -> str:
    """``found`` (a path), or skip — fail under ``TDLAB_REQUIRE_ALL=1`` — naming ``package`` and how to install it."""
    if found:
        return found
    message = f"needs {package}, which this machine lacks (install: {install})"
    if required_everywhere():
        pytest.fail(f"{message}; {REQUIRE_ALL}=1 makes a missing system package a failure", pytrace=False)
    pytest.skip(message)
