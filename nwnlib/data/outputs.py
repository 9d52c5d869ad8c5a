"""Where nwn may write: one rule for every file and folder the package and the ``nwn`` command
write (docs/semantics.md, "Outputs: where nwn writes").

An output path is written only when nothing stands there, or when what stands there is a previous
output of the same :class:`Kind` (a dataset directory with its ``meta.json``, a detector
checkpoint, a duration table, ...) and replacing it was asked for (``replace=True``; the CLI's
``--force``). Never a directory that holds anything else, never the working directory or a
folder above it, never a symbolic link, never a file of another kind. :func:`check` says so
before any work starts; :func:`write_file` and :func:`write_dir` check again and write through a
temporary sibling that becomes the output in one rename (a directory is exchanged with the old one
in one ``renameat2(RENAME_EXCHANGE)`` where the file system has it), so a reader — or a run killed
midway — sees the old output whole or the new one whole, and no temporary file is left behind on
any failure the process survives. Missing parent folders are created, and removed again if the
write fails.

Each kind recognises its own outputs from their contents (:attr:`Kind.recognise`); the kinds of
the package's formats live beside the formats (``trajlog.DATASET``, ``durations.TABLE``, ...),
the small ones of the command line here. This module imports nothing else of the project but
the floor's atomic file writer (:func:`nwnlib.base.files.write_atomic`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from ..base.files import creation_mode, write_atomic

__all__ = ["CSV_HEADERS", "CHECKPOINT", "GIF", "JSON_WITH", "Kind", "OutputError", "check",
           "write_dir", "write_file", "write_text"]


class OutputError(ValueError):
    """An output path that may not be written; the message names the path and why."""


@dataclass(frozen=True)
class Kind:
    """A kind of output: its name in messages, whether it is a directory, and how to tell that
    an existing path is one (a predicate; :meth:`holds` calls it)."""

    name: str
    directory: bool
    recognise: Callable[[Path], bool]

    def holds(self, path: Path) -> bool:
        """Whether the existing ``path`` is an output of this kind (unreadable: it is not)."""
        try:
            return bool(self.recognise(path))
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            return False


def _head(path: Path, n: int = 4096) -> bytes:
    with open(path, "rb") as fh:
        return fh.read(n)


def JSON_WITH(name: str, *keys: str) -> Kind:  # noqa: N802 - reads as a constant's maker
    """A JSON-object file whose top level has ``keys``.

    >>> JSON_WITH("mined formula", "formula").name
    'mined formula'
    """
    def recognise(path: Path) -> bool:
        data = json.loads(path.read_text(encoding="utf-8"))
        return isinstance(data, dict) and all(k in data for k in keys)
    return Kind(name, False, recognise)


def CSV_HEADERS(name: str, *prefixes: str) -> Kind:  # noqa: N802
    """A CSV file whose first line starts with one of ``prefixes``.

    >>> CSV_HEADERS("scores", "index,score,label").directory
    False
    """
    def recognise(path: Path) -> bool:
        first = _head(path).split(b"\n", 1)[0].rstrip(b"\r").decode("utf-8")
        return any(first.startswith(p) for p in prefixes)
    return Kind(name, False, recognise)


def _is_checkpoint(path: Path) -> bool:
    """A ``torch.save`` zip archive whose pickle names an nwnlib checkpoint format."""
    with zipfile.ZipFile(path) as z:
        pickles = [n for n in z.namelist() if n.endswith("/data.pkl")]
        return len(pickles) == 1 and b"nwnlib-" in z.read(pickles[0])


CHECKPOINT = Kind("detector checkpoint", False, _is_checkpoint)
GIF = Kind("GIF animation", False, lambda p: _head(p, 6) in (b"GIF87a", b"GIF89a"))


def _fail(label: str, why: str) -> OutputError:
    return OutputError(f"{label}: {why}")


def check(path: str | os.PathLike, kind: Kind, *, replace: bool = False, label: str | None = None,
          force_hint: str = "replace=True") -> Path:
    """Raise :class:`OutputError` unless ``path`` may be written as a ``kind``: it does not
    exist and its nearest existing folder is writable, or it is a previous output of that kind
    and ``replace`` is set. ``label`` names the path in messages (e.g. ``--out fz``);
    ``force_hint`` is what the message says replaces a previous output.

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> check(d / "new.gif", GIF).name
    'new.gif'
    >>> _ = (d / "notes.txt").write_text("mine")
    >>> check(d / "notes.txt", GIF)
    Traceback (most recent call last):
    ...
    nwnlib.data.outputs.OutputError: ...notes.txt: already exists and is not a GIF animation ...
    """
    p = Path(path)
    label = label or str(path)
    if str(path) == "":
        raise _fail(repr(label), "an empty path")
    full, here = Path(os.path.abspath(p)), Path.cwd()
    if full == here:
        raise _fail(label, "is the working directory: nwn never writes over it "
                           f"(name a new {kind.name} inside it)")
    if full in here.parents:
        raise _fail(label, f"holds the working directory: nwn never writes over it "
                           f"(name a new {kind.name})")
    if p.is_symlink():
        raise _fail(label, "is a symbolic link: nwn writes over nothing it did not make "
                           "(name a path that does not exist)")
    if p.exists():
        if kind.directory and not p.is_dir():
            raise _fail(label, f"is a file, not a {kind.name}: nothing replaced "
                               "(name a path that does not exist)")
        if not kind.directory and p.is_dir():
            raise _fail(label, f"is a directory; expected the path of a {kind.name} file")
        if not kind.holds(p):
            raise _fail(label, f"already exists and is not a {kind.name} written by nwn: "
                               "nothing replaced (name a path that does not exist)")
        if not replace:
            raise _fail(label, f"already exists (a previous {kind.name}); {force_hint} replaces it")
        folder = full.parent
    else:
        folder = full.parent
        while not folder.exists():
            folder = folder.parent
        if not folder.is_dir():
            raise _fail(label, f"{folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise _fail(label, f"cannot write in {folder} (permission denied)")
    return p


@contextlib.contextmanager
def _parents(p: Path) -> Iterator[None]:
    """Create ``p``'s missing parent folders; remove those created if the body fails."""
    made = []
    folder = p.parent
    while not folder.exists():
        made.append(folder)
        folder = folder.parent
    try:
        for f in reversed(made):
            f.mkdir()
        yield
    except BaseException:
        for f in made:
            with contextlib.suppress(OSError):
                f.rmdir()
        raise


def write_file(path: str | os.PathLike, kind: Kind, write: Callable[[Path], None], *,
               replace: bool = False, tmp_name: str | None = None) -> Path:
    """Check ``path`` (:func:`check`), let ``write`` write a temporary sibling, and rename it to
    ``path``; on any failure the temporary file is removed and ``path`` is as it was.
    ``tmp_name``: the temporary file's name (a format that records its file name, as
    ``torch.save`` does, stays byte-identical); default the output's own.

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> write_file(d / "a" / "b.gif", GIF, lambda t: t.write_bytes(b"GIF89a")).read_bytes()
    b'GIF89a'
    >>> sorted(x.name for x in (d / "a").iterdir())
    ['b.gif']
    """
    p = check(path, kind, replace=replace)
    with _parents(p):
        # the temporary file lies in a private folder beside the output (the floor's writer);
        # just before the rename, nothing else may have appeared at the output's path
        write_atomic(p, write, tmp_name=tmp_name, before_rename=lambda: check(p, kind, replace=replace))
    return p


def write_text(path: str | os.PathLike, text: str, kind: Kind, *, replace: bool = False) -> Path:
    """:func:`write_file` of UTF-8 ``text`` (line ends as given)."""
    def put(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
    return write_file(path, kind, put, replace=replace)


def _libc():
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one ``renameat2(RENAME_EXCHANGE)``; False where the system lacks it."""
    try:
        libc = _libc()
        fn = libc.renameat2 if libc is not None else None
    except (OSError, AttributeError):
        return False
    if fn is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def write_dir(path: str | os.PathLike, kind: Kind, fill: Callable[[Path], None], *,
              replace: bool = False) -> Path:
    """Check ``path`` (:func:`check`), let ``fill`` write a temporary sibling folder, and put it
    in ``path``'s place: a rename, or over a previous output an atomic exchange (two renames
    where the file system cannot exchange, the old folder kept aside until the new one is in);
    the old folder is removed only once the new one stands.

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> ds = Kind("demo folder", True, lambda p: (p / "x").exists())
    >>> _ = write_dir(d / "out", ds, lambda t: (t / "x").write_text("1"))
    >>> _ = write_dir(d / "out", ds, lambda t: (t / "x").write_text("2"), replace=True)
    >>> (d / "out" / "x").read_text(), sorted(x.name for x in d.iterdir())
    ('2', ['out'])
    """
    p = check(path, kind, replace=replace)
    with _parents(p):
        tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent))
        try:
            os.chmod(tmp, creation_mode(directory=True))   # mkdtemp makes 0700; give mkdir()'s
            fill(tmp)
            check(p, kind, replace=replace)
            if not p.exists():
                os.rename(tmp, p)   # fails, rather than merging, if a folder appeared there
                return p
            if not _exchange(tmp, p):
                _swap_aside(tmp, p)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        shutil.rmtree(tmp, ignore_errors=True)   # the old output, after an exchange
    return p


def _swap_aside(new: Path, target: Path) -> None:
    """Two renames: ``target`` into a private folder ``.NAME.XXXX.old`` beside it, ``new`` to
    ``target``; the old one comes back if the second rename fails, and is removed once the new
    one stands. The folder aside is removed on every failure too (kept, holding the old output,
    only if that could not be put back)."""
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
    try:
        os.replace(target, aside / target.name)
        try:
            os.replace(new, target)
        except BaseException:
            os.replace(aside / target.name, target)
            raise
    except BaseException:
        with contextlib.suppress(OSError):
            aside.rmdir()
        raise
    shutil.rmtree(aside, ignore_errors=True)
