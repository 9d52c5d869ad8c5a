"""Writing a file atomically: the content goes to a temporary file in a private folder beside
the target, which one rename makes the target; a reader, or a run killed midway, sees the old
file whole or the new one whole, and no temporary is left behind on any failure the process
survives.

:func:`write_atomic` is the one writer; :func:`write_text_atomic` writes text through it, and
:func:`nwnlib.data.outputs.write_file` adds the output rule (what may be replaced) on top.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["creation_mode", "write_atomic", "write_text_atomic"]


def creation_mode(directory: bool = False) -> int:
    """The permissions ``open()`` (or, for a directory, ``mkdir()``) would give a new path under
    the process's umask; temporary files are made private, and get these before the rename.

    >>> old = os.umask(0o022)
    >>> oct(creation_mode()), oct(creation_mode(directory=True))
    ('0o644', '0o755')
    >>> _ = os.umask(old)
    """
    mask = os.umask(0o022)
    os.umask(mask)
    return (0o777 if directory else 0o666) & ~mask


def write_atomic(path: str | os.PathLike, write: Callable[[Path], None], *,
                 tmp_name: str | None = None,
                 before_rename: Callable[[], None] | None = None) -> Path:
    """Let ``write`` write a temporary file, then rename it to ``path`` (one ``os.replace``);
    on any failure the temporary file and its folder are removed and ``path`` is as it was.
    The temporary file lies in a fresh private folder ``.NAME.XXXX.tmp`` beside ``path`` (on
    its file system, and nothing of anyone else's can stand at its name); ``tmp_name`` names the
    file (default ``path``'s own name: a format that records its file name, as ``torch.save``
    does, stays byte-identical). ``before_rename``: a last check, called just before the
    rename (raising leaves ``path`` untouched).

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> write_atomic(d / "a.bin", lambda tmp: tmp.write_bytes(b"new")).read_bytes()
    b'new'
    >>> def fail(tmp):
    ...     tmp.write_bytes(b"half"); raise OSError("disk full")
    >>> write_atomic(d / "a.bin", fail)
    Traceback (most recent call last):
    ...
    OSError: disk full
    >>> (d / "a.bin").read_bytes(), sorted(x.name for x in d.iterdir())
    (b'new', ['a.bin'])
    """
    p = Path(path)
    folder = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent))
    try:
        tmp = folder / (tmp_name or p.name)
        write(tmp)
        os.chmod(tmp, creation_mode())   # give what open() would
        if before_rename is not None:
            before_rename()
        os.replace(tmp, p)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return p


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` (line ends as given) to ``path`` atomically (:func:`write_atomic`),
    so a reader never sees a half-written file.

    >>> import tempfile; f = Path(tempfile.mkdtemp()) / "t.txt"
    >>> write_text_atomic(f, "a\\r\\nb\\n"); f.read_bytes()
    b'a\\r\\nb\\n'
    """
    def put(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    write_atomic(path, put)
