"""The trajectory log of the paper's authors and the dataset directory (docs/design.md §5).

A log is UTF-8 text: one line per high-level step (one firing of the system net, paper §III-B),
the step's actions joined by ``-``, trajectories separated by an empty line. An action is::

    r<robot>(<duration>):p<start>(<labels>),p<end>(<labels>)      e.g. r4(4.20):p9(y4),p6(y3)

with labels comma-joined (``y1`` or ``y1,y2``) and the duration an integer or a decimal. The reader
is strict: anything else raises :class:`TrajlogError` with the file, line, column and text. CRLF
line ends, trailing whitespace, runs of blank lines and a missing final newline are accepted.

Durations read from a file are :class:`Duration` floats that remember their text, so a file is
written back byte for byte (``5`` stays ``5``, ``4.20`` stays ``4.20``). Label sets are written in
natural order (``y2,y10``). A dataset directory holds ``trajectories.txt``, ``labels.csv``
(columns ``index,label`` required) and ``meta.json``; it is written atomically as a whole.

This module imports nothing else of the project but :mod:`nwnlib.data.outputs` and the floor
:mod:`nwnlib.base` (natural order, atomic writes; docs/design.md §10).
"""

from __future__ import annotations

import contextlib
import csv
import gc
import io
import json
import math
import numbers
import os
import re
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from ..base.files import write_text_atomic
from ..base.order import natural_key
from . import outputs

if TYPE_CHECKING:  # pandas is imported lazily: reading a log does not need it
    import pandas as pd

__all__ = [
    "DATASET",
    "Action",
    "Dataset",
    "Duration",
    "Step",
    "StepParser",
    "Trajectory",
    "TrajlogError",
    "format_action",
    "format_duration",
    "dumps",
    "iter_read",
    "line_of",
    "loads",
    "observations",
    "parse_action",
    "read",
    "read_dataset",
    "to_frame",
    "write",
    "write_dataset",
    "write_text_atomic",
]

LOG_NAME, LABELS_NAME, META_NAME = "trajectories.txt", "labels.csv", "meta.json"


class TrajlogError(ValueError):
    """A malformed log or dataset: ``.path``, ``.line`` and ``.column`` (1-based) locate it."""

    def __init__(self, path: str, line: int | None, column: int | None, message: str):
        self.path, self.line, self.column, self.message = path, line, column, message
        where = path if line is None else f"{path}:{line}" if column is None else \
            f"{path}:{line}:{column}"
        super().__init__(f"{where}: {message}")


class Duration(float):
    """A duration read from a log: a float that keeps its text so it is written back unchanged.

    >>> d = Duration("4.20"); d == 4.2, str(d)
    (True, '4.20')
    """

    __slots__ = ("text",)

    def __new__(cls, text: str) -> Duration:
        self = super().__new__(cls, text)
        self.text = text
        return self

    def __repr__(self) -> str:
        return self.text

    __str__ = __repr__

    def __reduce__(self):
        return (Duration, (self.text,))


class Action(NamedTuple):
    """One robot's move within a step: robot id, duration (s), start/end place ids and labels."""

    robot: int
    duration: float
    p_start: int
    p_end: int
    y_start: frozenset[str]
    y_end: frozenset[str]


Step = tuple[Action, ...]
Trajectory = tuple[Step, ...]

# -- parsing ---------------------------------------------------------------------------------
_INT = r"(0|[1-9][0-9]*)"
_LABELS = r"([A-Za-z_][A-Za-z0-9_]*(?:,[A-Za-z_][A-Za-z0-9_]*)*)"
# An action is HEAD "):" TAIL; the first "):" of a valid action ends the duration, so the action is
# valid iff both halves are. Both halves repeat far more often than whole actions (noisy logs have
# one duration per action), so each half is parsed once and cached.
_HEAD_RE = re.compile(rf"r{_INT}\(([0-9]+(?:\.[0-9]+)?)")
_TAIL_RE = re.compile(rf"p{_INT}\({_LABELS}\),p{_INT}\({_LABELS}\)")
_TRAILING_WS = " \t\r\n\f\v"


class _BadAction(Exception):
    """Internal: an action text the strict grammar rejects (located by :func:`_diagnose`)."""


class _ActionCache(dict):
    """Action text -> Action. A hit, the common case, costs one dict lookup; a miss parses the
    two halves of the action (each with its own cache)."""

    MAX = 1 << 20

    def __init__(self) -> None:
        super().__init__()
        self.heads: dict[str, tuple[int, Duration]] = {}
        self.tails: dict[str, tuple[int, int, frozenset[str], frozenset[str]]] = {}

    def __missing__(self, text: str) -> Action:
        head, sep, tail = text.partition("):")
        if not sep:
            raise _BadAction(text)
        h = self.heads.get(head)
        if h is None:
            m = _HEAD_RE.fullmatch(head)
            if m is None:
                raise _BadAction(text)
            h = self.heads[head] = (int(m.group(1)), Duration(m.group(2)))
        t = self.tails.get(tail)
        if t is None:
            m = _TAIL_RE.fullmatch(tail)
            if m is None:
                raise _BadAction(text)
            ps, ys, pe, ye = m.groups()
            t = self.tails[tail] = (int(ps), int(pe), _label_set(ys), _label_set(ye))
        action = tuple.__new__(Action, (h[0], h[1], *t))
        if len(self) >= self.MAX:
            self.clear()
            self.heads.clear()
        self[text] = action
        return action


def _label_set(text: str) -> frozenset[str]:
    parts = text.split(",")
    ys = frozenset(parts)
    if len(ys) != len(parts):
        raise _BadAction(text)
    return ys


def _parse_uncached(text: str) -> Action:
    return _ActionCache()[text]


def parse_action(text: str) -> Action:
    """Parse one action.

    >>> parse_action("r1(7):p3(y1),p4(y2)")
    Action(robot=1, duration=7, p_start=3, p_end=4, y_start=frozenset({'y1'}), \
y_end=frozenset({'y2'}))
    """
    try:
        return _parse_uncached(text)
    except _BadAction:
        col, what = _diagnose(text)
        raise TrajlogError("<string>", None, col, f"{what} in action {text!r}") from None


def _diagnose(text: str) -> tuple[int, str]:
    """Locate the first character where ``text`` leaves the action grammar: (1-based column, what
    was expected). Only called on the error path."""
    i, n = 0, len(text)

    def expect_char(c: str, what: str) -> None:
        nonlocal i
        if i >= n or text[i] != c:
            raise _Found(i, what)
        i += 1

    def expect_int(what: str) -> None:
        nonlocal i
        if i >= n or not _digit(text[i]):
            raise _Found(i, f"expected {what}")
        if text[i] == "0" and i + 1 < n and _digit(text[i + 1]):
            raise _Found(i, f"expected {what} without leading zeros")
        while i < n and _digit(text[i]):
            i += 1

    def expect_labels() -> None:
        nonlocal i
        seen: set[str] = set()
        while True:
            start = i
            if i >= n or not (text[i].isascii() and (text[i].isalpha() or text[i] == "_")):
                raise _Found(i, "expected a label name [A-Za-z_][A-Za-z0-9_]*")
            while i < n and text[i].isascii() and (text[i].isalnum() or text[i] == "_"):
                i += 1
            if text[start:i] in seen:
                raise _Found(start, f"duplicate label {text[start:i]!r}")
            seen.add(text[start:i])
            if i < n and text[i] == ",":
                i += 1
                continue
            return

    try:
        if n == 0:
            raise _Found(0, "empty action (expected r<robot>(<duration>):p<start>(<labels>),"
                            "p<end>(<labels>))")
        expect_char("r", "expected 'r<robot>'")
        expect_int("a robot id")
        expect_char("(", "expected '(' before the duration")
        if i >= n or not _digit(text[i]):
            raise _Found(i, "expected a duration (integer or decimal, e.g. 5 or 4.20)")
        while i < n and _digit(text[i]):
            i += 1
        if i < n and text[i] == ".":
            i += 1
            if i >= n or not _digit(text[i]):
                raise _Found(i, "expected digits after the decimal point")
            while i < n and _digit(text[i]):
                i += 1
        expect_char(")", "expected ')' after the duration")
        expect_char(":", "expected ':' after the duration")
        for which in ("start", "end"):
            expect_char("p", f"expected 'p<{which} place>'")
            expect_int(f"a {which} place id")
            expect_char("(", f"expected '(' before the {which} labels")
            expect_labels()
            expect_char(")", f"expected ',' or ')' after the {which} labels")
            if which == "start":
                expect_char(",", "expected ',' between the start and end places")
        if i < n:
            raise _Found(i, "unexpected text after the action")
    except _Found as f:
        return f.index + 1, f.what
    return 1, "malformed action"  # pragma: no cover - the regex and the scanner agree


class StepParser:
    """Step lines parsed one at a time, as a stream brings them (``nwn watch``): cached like
    the file readers; a bad line is a :class:`TrajlogError` naming ``path``, line and column.

    >>> parse = StepParser("log")
    >>> [a.p_end for a in parse("r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)", 1)]
    [6, 8]
    >>> parse("r1(5):p9(y4),p6", 7)
    Traceback (most recent call last):
    ...
    nwnlib.data.trajlog.TrajlogError: log:7:16: expected '(' before the end labels: 'r1(5):p9(y4),p6'
    """

    def __init__(self, path: str = "<stream>"):
        self.path = path
        self._get = _ActionCache().__getitem__

    def __call__(self, text: str, line: int) -> Step:
        try:
            return tuple(map(self._get, text.split("-")))
        except _BadAction:
            raise _error_in_line(self.path, line, text) from None


def _digit(c: str) -> bool:
    return "0" <= c <= "9"


class _Found(Exception):
    def __init__(self, index: int, what: str):
        self.index, self.what = index, what


def _error_in_line(path: str, lineno: int, line: str) -> TrajlogError:
    """The error for the first bad action of ``line``, with the column of the offending character."""
    col = 1
    for part in line.split("-"):
        try:
            _parse_uncached(part)
        except _BadAction:
            offset, what = _diagnose(part)
            return TrajlogError(path, lineno, col + offset - 1,
                                f"{what}: {part!r}" if part else f"{what}: in line {line!r}")
        col += len(part) + 1
    raise AssertionError(f"no bad action in {line!r}")  # pragma: no cover


def _iter_lines(lines: Iterable[str], path: str) -> Iterator[Trajectory]:
    cache = _ActionCache()
    get = cache.__getitem__
    steps: list[Step] = []
    lineno = 0
    try:
        for lineno, raw in enumerate(lines, 1):  # noqa: B007 - lineno is read in the handler
            line = raw.rstrip(_TRAILING_WS)
            if line:
                steps.append(tuple(map(get, line.split("-"))))
            elif steps:
                yield tuple(steps)
                steps = []
    except _BadAction:
        raise _error_in_line(path, lineno, line) from None
    if steps:
        yield tuple(steps)


def iter_read(path: str | os.PathLike) -> Iterator[Trajectory]:
    """Stream the trajectories of a log file one at a time (constant memory in their number).

    >>> import tempfile, os; d = tempfile.mkdtemp(); f = os.path.join(d, "log.txt")
    >>> _ = open(f, "w").write("r1(7):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)\\n\\n")
    >>> [len(t) for t in iter_read(f)]
    [2]
    """
    p = os.fspath(path)
    try:
        fh = _open(p)
    except OSError as exc:
        raise _unreadable(p, exc) from None
    with fh:
        yield from _iter_lines(_decoded_lines(fh, p), p)


def line_of(path: str | os.PathLike, trajectory: int, step: int) -> int | None:
    """The 1-based line of ``path`` that holds step ``step`` of trajectory ``trajectory``
    (0-based, as :func:`read` counts them), for messages about a step; None past the end.

    >>> import tempfile, os; d = tempfile.mkdtemp(); f = os.path.join(d, "log.txt")
    >>> _ = open(f, "w").write("r1(7):p9(y4),p6(y3)\\n\\n\\nr1(5):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)\\n")
    >>> line_of(f, 1, 1), line_of(f, 2, 0)
    (5, None)
    """
    p = os.fspath(path)
    k, s = 0, 0
    with _open(p) as fh:
        for lineno, raw in enumerate(_decoded_lines(fh, p), 1):
            if raw.rstrip(_TRAILING_WS):
                if (k, s) == (trajectory, step):
                    return lineno
                s += 1
            elif s:
                k, s = k + 1, 0
    return None


def _decoded_lines(fh, path: str) -> Iterator[str]:
    n = 0
    try:
        for n, raw in enumerate(fh, 1):  # noqa: B007 - n is read in the handler
            yield _decode(raw, path, n)
    except (OSError, EOFError, zlib.error) as exc:   # a truncated or corrupted .gz
        raise _unreadable(path, exc, n + 1) from None


def _unreadable(path: str, exc: BaseException, line: int | None = None) -> Exception:
    """The error for a file that cannot be read (a missing file stays FileNotFoundError)."""
    if isinstance(exc, FileNotFoundError):
        return exc
    if isinstance(exc, IsADirectoryError) or os.path.isdir(path):
        return TrajlogError(path, None, None, "is a directory, expected a log file")
    why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc) or type(exc).__name__
    return TrajlogError(path, line, None, f"cannot read the file: {why}")


def _open(path: str):
    """The file's bytes, gunzipped where the name ends in ``.gz`` (the repository keeps the
    authors' logs compressed)."""
    if path.endswith(".gz"):
        import gzip

        return gzip.open(path, "rb")
    return open(path, "rb")


def _decode(data: bytes, path: str, first_line: int = 1) -> str:
    """UTF-8 text of ``data``; an undecodable byte is an error naming its line and column."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[:exc.start]
        line = first_line + before.count(b"\n")
        col = len(before[before.rfind(b"\n") + 1:].decode("utf-8", "replace")) + 1
        raise TrajlogError(path, line, col, f"not UTF-8 text (byte {data[exc.start]:#04x})") from None


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while building many small tuples: the objects made here
    hold no cycles, and the collector's repeated passes over them would double the parse time."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def read(path: str | os.PathLike) -> list[Trajectory]:
    """Read every trajectory of a log file (gzip-compressed when its name ends in ``.gz``).

    >>> import tempfile, os; d = tempfile.mkdtemp(); f = os.path.join(d, "log.txt")
    >>> _ = open(f, "w").write("r1(7):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\\n\\nr1(5):p9(y4),p6(y3)\\n")
    >>> t = read(f); len(t), len(t[0]), t[0][0][1].p_end
    (2, 1, 8)
    """
    p = os.fspath(path)
    try:
        with _open(p) as fh:
            data = fh.read()
    except (OSError, EOFError, zlib.error) as exc:
        raise _unreadable(p, exc) from None
    return loads(_decode(data, p), p)


def loads(text: str, path: str = "<string>") -> list[Trajectory]:
    """Parse log text held in memory (``path`` names it in errors).

    Lines end with LF or CRLF (a lone CR is not a line break). The whole text is split into blocks
    and lines at C speed; a bad action sends the text to the line-by-line reader, which locates it.
    """
    if " " in text or "\t" in text or "\f" in text or "\v" in text or "\r" in text:
        text = "\n".join(line.rstrip(_TRAILING_WS) for line in text.split("\n"))
    get = _ActionCache().__getitem__
    out: list[Trajectory] = []
    with _gc_paused():
        try:
            for block in text.split("\n\n"):
                block = block.strip("\n")
                if block:
                    out.append(tuple([tuple(map(get, line.split("-"))) for line in block.split("\n")]))
        except _BadAction:
            list(_iter_lines(text.split("\n"), path))  # raises TrajlogError at the bad line
            raise AssertionError("line reader accepted what block reader rejected") from None
    return out


# -- writing ---------------------------------------------------------------------------------
def format_duration(value: float) -> str:
    """The log text of a duration: its original text when read from a log, else the shortest
    decimal that reads back to the same float (never exponent notation).

    >>> [format_duration(x) for x in (5.0, 4.2, Duration("4.20"), 1e-7)]
    ['5', '4.2', '4.20', '0.0000001']
    """
    if isinstance(value, Duration):
        return value.text
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"duration must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"duration must be finite and >= 0, got {value!r}")
    if float(value).is_integer():
        return str(int(value))
    text = format(Decimal(repr(float(value))), "f")
    return text


def _format_labels(labels: frozenset[str]) -> str:
    if not labels:
        raise ValueError("a label set in the log needs at least one label")
    bad = [y for y in labels if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", y)]
    if bad:
        raise ValueError(f"label {bad[0]!r} is not a proposition name [A-Za-z_][A-Za-z0-9_]*")
    return ",".join(sorted(labels, key=natural_key))


def format_action(a: Action) -> str:
    """The log text of one action.

    >>> format_action(Action(1, 7.0, 3, 4, frozenset({"y1"}), frozenset({"y2"})))
    'r1(7):p3(y1),p4(y2)'
    """
    for name in ("robot", "p_start", "p_end"):
        v = getattr(a, name)
        if not _is_int(v) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r} in {a!r}")
    return (f"r{int(a.robot)}({format_duration(a.duration)}):p{int(a.p_start)}({_format_labels(a.y_start)}),"
            f"p{int(a.p_end)}({_format_labels(a.y_end)})")


def dumps(trajectories: Iterable[Sequence[Sequence[Action]]]) -> str:
    """The log text of ``trajectories``: each one's lines, then an empty line (the authors' layout)."""
    out: list[str] = []
    for i, traj in enumerate(trajectories):
        if not traj:
            raise ValueError(f"trajectory {i} has no steps (the log cannot represent it)")
        for j, step in enumerate(traj):
            if not step:
                raise ValueError(f"trajectory {i} step {j} has no actions")
            out.append("-".join(map(format_action, step)))
        out.append("")
    return "".join(line + "\n" for line in out)


def write(trajectories: Iterable[Sequence[Sequence[Action]]], path: str | os.PathLike) -> None:
    """Write a log file atomically (temp file + rename): ``read(write(x)) == x``."""
    write_text_atomic(path, dumps(trajectories))


# -- observations ----------------------------------------------------------------------------
def observations(trajectory: Sequence[Sequence[Action]], start: dict[int, frozenset[str]],
                 semantics: str = "post") -> list[frozenset[str]]:
    """The observation trace of a logged trajectory (docs/design.md §4), from the labels of every
    robot's start place (``start``: robot id -> labels) and the actions' labels:
    ``post`` — labels of every robot's place after the step; ``renew`` — labels of every
    robot's place before the step plus the movers' destinations.

    >>> t = loads("r1(5):p9(y4),p6(y3)\\n")[0]
    >>> [sorted(y) for y in observations(t, {1: frozenset({"y4"}), 2: frozenset({"y4"})})]
    [['y3', 'y4']]
    """
    if semantics not in ("post", "renew"):
        raise ValueError(f"unknown semantics {semantics!r} (expected post or renew)")
    where = dict(start)
    out = []
    for k, step in enumerate(trajectory):
        for a in step:
            if a.robot not in where:
                raise ValueError(f"step {k}: robot r{a.robot} has no start labels")
        if semantics == "renew":
            seen = frozenset().union(*where.values(), *(a.y_end for a in step))
        for a in step:
            where[a.robot] = a.y_end
        if semantics == "post":
            seen = frozenset().union(*where.values())
        out.append(seen)
    return out


# -- tables ----------------------------------------------------------------------------------
FRAME_COLUMNS = ("trajectory", "step", "action", "robot", "duration", "p_start", "p_end",
                 "y_start", "y_end")


def to_frame(trajectories: Iterable[Sequence[Sequence[Action]]]) -> pd.DataFrame:
    """One row per action: trajectory, step and action index (0-based), robot, duration, places,
    and the label sets as log text (``"y1"`` or ``"y1,y2"``).

    >>> f = to_frame([((Action(1, 7.0, 3, 4, frozenset({"y1"}), frozenset({"y2"})),),)])
    >>> f.shape, f.loc[0, "robot"], f.loc[0, "y_end"]
    ((1, 9), np.int64(1), 'y2')
    """
    import pandas as pd

    rows = [(t, s, k, a.robot, float(a.duration), a.p_start, a.p_end,
             _format_labels(a.y_start), _format_labels(a.y_end))
            for t, traj in enumerate(trajectories)
            for s, step in enumerate(traj)
            for k, a in enumerate(step)]
    return pd.DataFrame(rows, columns=list(FRAME_COLUMNS))


# -- dataset directories ---------------------------------------------------------------------
@dataclass(frozen=True)
class Dataset:
    """A dataset directory in memory: trajectories, the labels table (one row per trajectory,
    sorted by ``index``) and the metadata."""

    trajectories: list[Trajectory]
    labels: pd.DataFrame
    meta: dict[str, Any]
    path: str | None = None

    @property
    def y(self) -> list[int]:
        """The 0/1 label of each trajectory, in log order."""
        return [int(v) for v in self.labels["label"]]


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_labels(labels: pd.DataFrame, n: int, where: str,
                  lines: Sequence[int] | None = None) -> pd.DataFrame:
    """Validate a labels table against ``n`` trajectories; return it sorted by index with integer
    ``index`` and ``label``. Rows are reported by ``lines`` (their CSV line numbers), else as the
    lines they would have in a written CSV (the header being line 1)."""
    for col in ("index", "label"):
        if col not in labels.columns:
            raise TrajlogError(where, None, None, f"missing required column {col!r} "
                                                  f"(columns: {', '.join(map(str, labels.columns))})")
    seen: dict[int, int] = {}
    lines = range(2, len(labels) + 2) if lines is None else lines
    for row, i, y in zip(lines, labels["index"].tolist(), labels["label"].tolist(), strict=True):
        if not _is_int(i) or not 0 <= i < n:
            raise TrajlogError(where, row, None,
                               f"index {i!r} is not a trajectory of the log (0..{n - 1})")
        if i in seen:
            raise TrajlogError(where, row, None, f"duplicate index {i} (first at line {seen[i]})")
        seen[i] = row
        if not _is_int(y) or y not in (0, 1):
            raise TrajlogError(where, row, None, f"label {y!r} is not 0 (normal) or 1 (spurious)")
    if len(seen) != n:
        missing = sorted(set(range(n)) - set(seen))
        raise TrajlogError(where, None, None, f"{n} trajectories but {len(seen)} labels; "
                                              f"missing indices {missing[:10]}"
                                              f"{' ...' if len(missing) > 10 else ''}")
    out = labels.sort_values("index", kind="stable").reset_index(drop=True)
    return out.astype({"index": "int64", "label": "int64"})


def _read_labels_csv(path: Path, n: int) -> pd.DataFrame:
    import pandas as pd

    where = str(path)
    text = _decode(path.read_bytes(), where)
    try:
        frame = pd.read_csv(io.StringIO(text), dtype={"index": str, "label": str},
                            keep_default_na=False)
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise TrajlogError(where, None, None, f"not a CSV table: {exc}") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    next(reader, None)
    lines = [reader.line_num for row in reader if row]  # pandas skips blank lines too
    if len(lines) != len(frame):  # pragma: no cover - the two CSV readers disagree
        raise TrajlogError(where, None, None, "could not align CSV rows with their lines")
    for col in ("index", "label"):
        if col not in frame.columns:
            continue
        values = []
        for row, cell in zip(lines, frame[col].tolist(), strict=True):
            if not re.fullmatch(r"0|[1-9][0-9]*", str(cell).strip()):
                raise TrajlogError(where, row, None, f"{col} {cell!r} is not an integer")
            values.append(int(cell))
        frame[col] = pd.Series(values, dtype=object)
    return _check_labels(frame, n, where, lines)


def read_dataset(directory: str | os.PathLike) -> Dataset:
    """Read a dataset directory (``trajectories.txt``, ``labels.csv``, ``meta.json``)."""
    d = Path(directory)
    for name in (LOG_NAME, LABELS_NAME, META_NAME):
        if not (d / name).is_file():
            raise TrajlogError(str(d / name), None, None, "missing file of the dataset directory")
    trajectories = read(d / LOG_NAME)
    labels = _read_labels_csv(d / LABELS_NAME, len(trajectories))
    try:
        meta = json.loads(_decode((d / META_NAME).read_bytes(), str(d / META_NAME)))
    except json.JSONDecodeError as exc:
        raise TrajlogError(str(d / META_NAME), exc.lineno, exc.colno, f"invalid JSON: {exc.msg}") \
            from None
    if not isinstance(meta, dict):
        raise TrajlogError(str(d / META_NAME), None, None, "expected a JSON object")
    return Dataset(trajectories, labels, meta, str(d))


def _is_dataset(path: Path) -> bool:
    """A folder of nothing but a dataset's files, with its ``meta.json`` a JSON object."""
    names = {x.name for x in path.iterdir()}
    if META_NAME not in names or not names <= {LOG_NAME, LABELS_NAME, META_NAME}:
        return False
    return isinstance(json.loads((path / META_NAME).read_text(encoding="utf-8")), dict)


#: a dataset directory, for :mod:`nwnlib.data.outputs`: only its three files, ``meta.json`` read.
DATASET = outputs.Kind("dataset directory", True, _is_dataset)


def write_dataset(directory: str | os.PathLike, trajectories: Sequence[Trajectory],
                  labels: pd.DataFrame | Sequence[dict[str, Any]], meta: dict[str, Any],
                  replace: bool = False) -> Path:
    """Write a dataset directory atomically: everything is validated and written into a temporary
    sibling folder, which then takes ``directory``'s place. ``directory`` must not exist, or be
    a previous dataset directory and ``replace`` set (:func:`nwnlib.data.outputs.check`: a folder
    holding anything else is never replaced). Returns the directory's path."""
    import pandas as pd

    d = Path(directory)
    outputs.check(d, DATASET, replace=replace)
    frame = labels.copy() if isinstance(labels, pd.DataFrame) else pd.DataFrame(list(labels))
    frame = _check_labels(frame, len(trajectories), "labels")
    meta_text = json.dumps(meta, indent=2, sort_keys=True, allow_nan=False) + "\n"
    log_text = dumps(trajectories)
    buf = io.StringIO()
    frame.to_csv(buf, index=False, lineterminator="\n", quoting=csv.QUOTE_MINIMAL)
    files = ((LOG_NAME, log_text), (LABELS_NAME, buf.getvalue()), (META_NAME, meta_text))

    def fill(tmp: Path) -> None:
        for name, text in files:
            (tmp / name).write_text(text, encoding="utf-8", newline="")
    return outputs.write_dir(d, DATASET, fill, replace=replace)
