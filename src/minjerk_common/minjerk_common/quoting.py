"""Client strings in refusals and log lines, quoted short.

A refusal names what was wrong, but a client's string is the client's: a
10^6-character ``configuration`` copied whole into the answer and the log is the
attack repeated (an 11 MB log line). Every place that shows a client's string or
list of strings shows it through :func:`quote` / :func:`quote_items`: at most
:data:`QUOTE_CHARS` characters of it (non-printable ones escaped, so a NUL or a
terminal escape shows as ``\\x00`` / ``\\x1b``), and its length when it was cut.
ROS-free.
"""
from __future__ import annotations

import reprlib

#: characters of a client's string shown in a refusal (escapes included)
QUOTE_CHARS = 40
#: items of a client's list shown in a refusal
QUOTE_ITEMS = 4

_other = reprlib.Repr()
_other.maxstring = _other.maxother = QUOTE_CHARS
_other.maxlist = _other.maxtuple = _other.maxdict = _other.maxset = QUOTE_ITEMS


def _escaped(c: str) -> str:
    if c in "'\\":
        return "\\" + c
    if c.isprintable():
        return c
    return c.encode("unicode_escape").decode("ascii")


def quote(value, limit: int = QUOTE_CHARS) -> str:
    """``value`` quoted as ``'text'``, or ``'first characters...' (N characters)`` when it
    is longer than ``limit`` shown characters; anything but a string by a bounded repr."""
    if not isinstance(value, str):
        return _other.repr(value)
    out, used = [], 0
    for c in value[:limit]:  # never more than limit characters are looked at
        e = _escaped(c)
        if used + len(e) > limit:
            break
        out.append(e)
        used += len(e)
    shown = "".join(out)
    if len(out) == len(value):
        return f"'{shown}'"
    return f"'{shown}...' ({len(value)} characters)"


def quote_items(items, limit: int = QUOTE_ITEMS) -> str:
    """A client's list of strings as ``['a', 'b', ... (N in all)]``, each item by :func:`quote`."""
    items = list(items)
    shown = ", ".join(quote(x) for x in items[:limit])
    more = f", ... ({len(items)} in all)" if len(items) > limit else ""
    return f"[{shown}{more}]"
