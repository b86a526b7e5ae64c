"""Short, bounded excerpts of user values for error messages.

A message that quotes what the user wrote must stay readable however large
that value is: a study value can be a list of a million numbers, or an alias
that expands to hundreds of millions.  :func:`excerpt` shows the beginning of
any value in at most :data:`MAX_EXCERPT` characters, and takes time bounded by
that length, not by the value's size (``reprlib`` stops after a few items of
each container and a few levels of nesting).

Text a user wrote (a case label, a key, a study's name) reaches the terminal
too; :func:`printable` shows its control characters as visible escapes, so an
ANSI sequence in a label cannot recolour, move or clear the user's terminal.
"""

from __future__ import annotations

import reprlib
from typing import Any

#: Longest excerpt of a value in a message, in characters.
MAX_EXCERPT = 60
#: Longest message a user sees (the CLI cuts a longer one in the middle).
MAX_MESSAGE = 300

_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxdict = _REPR.maxlist = _REPR.maxtuple = _REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = 4
_REPR.maxstring = MAX_EXCERPT
_REPR.maxlong = 30
_REPR.maxother = MAX_EXCERPT


def excerpt(value: Any, limit: int = MAX_EXCERPT) -> str:
    """``repr(value)``, cut to at most ``limit`` characters (``…`` marks a cut)."""
    try:
        text = _REPR.repr(value)
    except Exception:  # a value whose repr fails is still described
        text = f"<{type(value).__name__}>"
    return shorten(text, limit)


def shorten(text: str, limit: int = MAX_EXCERPT) -> str:
    """``text`` on one line, at most ``limit`` characters, cut at the end with ``…``."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


#: Characters that steer a terminal or a text layout instead of showing a glyph: C0 (tab, newline and
#: ESC among them), DEL, C1, the line and paragraph separators and the bidirectional overrides/isolates.
_CONTROLS = {c: (f"\\x{c:02x}" if c < 0x100 else f"\\u{c:04x}")
             for c in [*range(0x20), *range(0x7F, 0xA0), 0x2028, 0x2029, 0x200E, 0x200F,
                       *range(0x202A, 0x202F), *range(0x2066, 0x206A)]}


def printable(text: Any) -> str:
    """``str(text)`` with every control character shown as an escape (ESC as ``\\x1b``, newline as ``\\x0a``).

    What is printed is what the user wrote, character for character, but
    nothing in it acts on the terminal (colours, cursor moves, a cleared
    screen, a line that pretends to be tdlab's own message, reversed text).
    """
    return str(text).translate(_CONTROLS)


def shorten_message(message: str, limit: int = MAX_MESSAGE) -> str:
    """A message on one line of at most ``limit`` characters, cut in the middle so both ends stay.

    Runs of whitespace become one space and other control characters are shown
    escaped (:func:`printable`): a message may quote what a user wrote.
    """
    message = printable(" ".join(str(message).split()))
    if len(message) <= limit:
        return message
    head = (limit - 3) * 2 // 3
    tail = limit - 3 - head
    return message[:head] + " … " + message[-tail:]
