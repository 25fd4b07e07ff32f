"""Quoting user input in a one-line error: bounded, whatever the input's size.

A YAML anchor bomb or a huge option value must never be walked whole to build a message, so
values are quoted through `reprlib` (a few items of each level) and every quote is cut to
`SHOWN` characters on one line.
"""

from __future__ import annotations

import reprlib

SHOWN = 200  # characters of a value or of a parser's message quoted in an error (never an unbounded repr)

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = SHOWN
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def cut(text: str) -> str:
    """`text` on one line, cut to SHOWN characters."""
    text = " ".join(str(text)[:4 * SHOWN].split())
    return text if len(text) <= SHOWN else text[:SHOWN] + "..."


def shown(value) -> str:
    """`value`'s repr, built within bounds and cut to SHOWN characters on one line."""
    return cut(_REPR.repr(value))
