"""The located error: a bad value in a file, named by the file, the key path (or line) and what
was expected.

Environment files (:mod:`nwnlib.core.env`, there ``EnvFileError``) and ``params.yaml``
(:mod:`nwnlib.experiments.config`, there ``ConfigError``) raise it; the ``nwn`` command prints
it as its one ``nwn: error:`` line.
"""

from __future__ import annotations

__all__ = ["LocatedError"]


class LocatedError(ValueError):
    """A bad value at a place in a file: ``str(err)`` is ``"<file>: <key path>: <what was
    expected>"`` (``"<file>: <what>"`` without a key); the parts are ``source``, ``key`` and
    ``message``.

    >>> err = LocatedError("params.yaml", "mine.budget", "expected a number, got 'x'")
    >>> str(err), err.key
    ("params.yaml: mine.budget: expected a number, got 'x'", 'mine.budget')
    >>> str(LocatedError("a.yaml", "", "not UTF-8 text (byte 3)"))
    'a.yaml: not UTF-8 text (byte 3)'
    """

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key, self.message = source, key, message
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")
