"""The natural order of names: a trailing number compares as a number (``y2`` before ``y10``).

Propositions, labels, places and robots are sorted this way wherever the package prints or
enumerates them, so the order is one function.
"""

from __future__ import annotations

import re

__all__ = ["natural_key"]

_TRAILING_NUMBER = re.compile(r"(.*?)([0-9]+)")


def natural_key(name: str) -> tuple[str, int, str]:
    """A sort key: the prefix, then the trailing number as an integer (-1 when there is none),
    then the name itself (``y01`` and ``y1`` stay apart).

    >>> sorted(["y10", "y2", "a", "y1", "b3"], key=natural_key)
    ['a', 'b3', 'y1', 'y2', 'y10']
    >>> natural_key("y10"), natural_key("a")
    (('y', 10, 'y10'), ('a', -1, 'a'))
    """
    m = _TRAILING_NUMBER.fullmatch(name)
    return (m.group(1), int(m.group(2)), name) if m else (name, -1, name)
