"""The run streams that ``nwn watch`` reads (beyond the paper: online detection).

The paper judges whole logs; ``nwn watch`` judges runs of a robot team while their steps arrive.
This module is its line layer: it turns a source (a file, followed like ``tail -f`` while a
writer appends to it, standard input, or an open file object) into a stream of plain tuples
``(kind, run, payload, line)``. It does not parse the actions: the consumer does, with its own
cache. The semantics are in docs/semantics.md (section "The run streams ``nwn watch`` reads").

Two forms, told apart by the first non-blank line (``{`` opens the JSON-lines form):

* the authors' log (:mod:`nwnlib.data.trajlog`): one step per line, the actions joined by ``-``,
  runs separated by an empty line (CRLF, trailing whitespace, runs of blank lines and a missing
  final newline are accepted); runs are numbered 0, 1, 2, ... in order;
* JSON lines: one object a line, ``{"run": "<key>", "step": "<an action line>"}`` for a step and
  ``{"run": "<key>", "end": true}`` for the end of that run; runs of several keys may interleave
  (several teams in one stream), a run's index is the order of its first record, a key used
  again after its end starts a new run, and every run still open ends at the end of the source.

Events: ``(STEP, run, text, line)`` for a step (``text`` the unparsed action line, trailing
whitespace removed), ``(END, run, key, line)`` once per run after all its records (``key`` the
JSON key, None in the log form; ``line`` None at the end of the source), and
``(BAD, run, message, line)`` for a record that cannot be read (``run`` -1 where unknown; the
message is ``"<label>:<line>: <what was expected>"``); the stream goes on after a BAD event.

>>> import io
>>> log = io.BytesIO(b"r1(5):p9(y4),p6(y3)\\r\\n\\n\\nr2(6):p9(y4),p8(y8)")
>>> for event in events(log, label="log.txt"):
...     print(event)
('step', 0, 'r1(5):p9(y4),p6(y3)', 1)
('end', 0, None, 2)
('step', 1, 'r2(6):p9(y4),p8(y8)', 4)
('end', 1, None, None)
>>> jsonl = io.StringIO('{"run": "a", "step": "r1(5):p9(y4),p6(y3)"}\\n'
...                     '{"run": 7, "step": "r2(6):p9(y4),p8(y8)"}\\n'
...                     '{"run": "a", "end": true}\\n'
...                     '{"run": "a", "stop": true}\\n')
>>> for event in events(jsonl, label="teams.jsonl"):
...     print(event)
('step', 0, 'r1(5):p9(y4),p6(y3)', 1)
('step', 1, 'r2(6):p9(y4),p8(y8)', 2)
('end', 0, 'a', 3)
('bad', 2, "teams.jsonl:4: unknown field 'stop' (a record has 'run' and 'step' or 'end')", 4)
('end', 1, '7', None)
('end', 2, 'a', None)

Layer rule: imports the standard library only (it may import the floor ``nwnlib.base``); nothing
else of the project.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import sys
import threading
import time
from collections.abc import Iterator

__all__ = ["BAD", "END", "FORMS", "STEP", "Event", "events", "stream_form"]

STEP, END, BAD = "step", "end", "bad"
#: the values of ``form``: decided by the first non-blank line, or forced.
FORMS = ("auto", "log", "jsonl")

Event = tuple[str, int, "str | None", "int | None"]

#: what a line may end with and still be the same line (as :mod:`nwnlib.data.trajlog` reads it).
_WS = " \t\r\n\f\v"
_FIELDS = frozenset(("run", "step", "end"))
_BLOCK = 1 << 18   # bytes read at a time
_SHAPE = "(a record has 'run' and 'step' or 'end')"


def stream_form(first_line: str | bytes) -> str:
    """The form of a stream from its first non-blank line: ``"jsonl"`` when it starts with
    ``{`` (after any leading whitespace), else ``"log"`` (the authors' log).

    >>> stream_form('{"run": "a", "end": true}'), stream_form("r1(5):p9(y4),p6(y3)")
    ('jsonl', 'log')
    """
    head = first_line.lstrip()[:1]
    return "jsonl" if head in ("{", b"{") else "log"


def events(source, *, follow: bool = False, form: str = "auto", poll: float = 0.005,
           idle_exit: float | None = None, stop: threading.Event | None = None,
           label: str | None = None) -> Iterator[Event]:
    """The events of the runs in ``source``, as they are read (see the module's docstring).

    ``source``: a path (str or path-like; ``.gz`` is read gunzipped, without ``follow``), ``"-"``
    for standard input (read line by line, blocking: a pipe is followed by nature and its end
    ends the stream; ``follow`` is not needed), or an open text or binary file object (binary
    lines are decoded here, so a line that is not UTF-8 is one BAD event). ``form``: ``"auto"``,
    ``"log"`` or ``"jsonl"``. ``label``: the name in BAD messages (default: the path,
    ``<stdin>``, or the file object's name).

    ``follow``: at the end of the file, wait ``poll`` seconds and read again, like ``tail -f``
    from the file's start. A last line without its newline is held (a writer may be in the
    middle of it) until its newline arrives. Following stops when ``stop`` is set (checked after
    every read and every ``poll``; a blocking read of standard input is not cut short) or after
    ``idle_exit`` seconds without new bytes (None: never); the held line, if any, is then read as
    the last line and the open runs end. Without ``follow`` the source is read to its end once
    (``stop``, when given, is still honoured). A binary source is read in blocks of what is
    there (``read1``), a text one a line at a time.

    The file of a path is opened here, at the call (a missing file raises here, not at the
    first event), and closed when the stream ends or is closed.
    """
    if form not in FORMS:
        raise ValueError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
    if not poll > 0:
        raise ValueError(f"poll must be a positive number of seconds, got {poll!r}")
    if idle_exit is not None and not idle_exit >= 0:
        raise ValueError(f"idle_exit must be None or a number of seconds >= 0, got {idle_exit!r}")
    owned = None
    if isinstance(source, str) and source == "-":
        stdin = sys.stdin
        fh = getattr(stdin, "buffer", None)
        fh = stdin if fh is None else fh
        where = label or "<stdin>"
        follow = False   # a pipe is followed by reading it; its end is the stream's end
    elif isinstance(source, (str, bytes, os.PathLike)):
        path = os.fsdecode(source)
        where = label or path
        if path.endswith(".gz"):
            if follow:
                raise ValueError(f"{path}: a gzip file cannot be followed")
            import gzip

            fh = owned = gzip.open(path, "rb")
        else:
            fh = owned = open(path, "rb")   # closed by the generator
    else:
        fh = source
        name = getattr(source, "name", None)
        where = label or (name if isinstance(name, str) else "<stream>")
    binary = not isinstance(fh, io.TextIOBase) and isinstance(fh.read(0), bytes)
    # binary: blocks of what is there (read1 does not wait for a full block: a pipe's lines come
    # as they are written); text: a line at a time (read(n) on a text pipe would wait for n).
    read = getattr(fh, "read1", fh.read) if binary else fh.readline
    batches = _batches(read, binary, follow, poll, idle_exit, stop)
    return _events(batches, owned, form, where)


class _Undecodable:
    """A line that is not UTF-8 text, in place of a batch of lines."""

    __slots__ = ("raw", "exc")

    def __init__(self, raw: bytes, exc: UnicodeDecodeError):
        self.raw, self.exc = raw, exc


def _split_bytes(data: bytes) -> Iterator:
    """The lines of ``data`` (newlines removed) as a list of str, or, where a line is not UTF-8,
    lists of the lines around it and an :class:`_Undecodable` for it."""
    try:
        text = data.decode()
    except UnicodeDecodeError:
        pass
    else:
        yield text.split("\n")
        return
    good: list[str] = []
    for raw in data.split(b"\n"):
        try:
            good.append(raw.decode())
        except UnicodeDecodeError as exc:
            if good:
                yield good
                good = []
            yield _Undecodable(raw, exc)
    if good:
        yield good


def _split_text(data: str) -> Iterator:
    yield data.split("\n")


def _batches(read, binary: bool, follow: bool, poll: float, idle_exit: float | None,
             stop: threading.Event | None) -> Iterator:
    """The complete lines of a source as they come, in batches (lists of str, each line without
    its newline; an :class:`_Undecodable` for a line that is not UTF-8). A last line without its
    newline is held until its newline arrives, or read as the last line when the stream stops:
    at the end of the source without ``follow``, when ``stop`` is set, or after ``idle_exit``
    seconds without new bytes."""
    nl = b"\n" if binary else "\n"
    held = nl[:0]
    split = _split_bytes if binary else _split_text
    stopped = stop.is_set if stop is not None else None
    wait = stop.wait if stop is not None else time.sleep
    monotonic = time.monotonic
    last, got = monotonic(), False
    while True:
        chunk = read(_BLOCK)
        if chunk:
            got = True
            cut = chunk.rfind(nl)
            if cut < 0:   # no line ends here: the writer is in the middle of a line
                held += chunk
                continue
            data = held + chunk[:cut] if held else chunk[:cut]
            held = chunk[cut + 1:]
            yield from split(data)
            if stopped is not None and stopped():
                break
            continue
        if not follow or (stopped is not None and stopped()):
            break
        now = monotonic()
        if got:
            last, got = now, False
        elif idle_exit is not None and now - last >= idle_exit:
            break
        wait(poll)
    if held:
        yield from split(held)   # the writer ended without a newline, as a finished file may


def _events(batches: Iterator, owned, form: str, label: str) -> Iterator[Event]:
    try:
        n = 0   # the lines before the first one the form's reader gets
        if form == "auto":
            for batch in batches:
                if type(batch) is not list:
                    form = stream_form(batch.raw)
                    batches = itertools.chain((batch,), batches)
                    break
                i = next((i for i, raw in enumerate(batch) if raw.rstrip(_WS)), None)
                if i is not None:
                    form = stream_form(batch[i])
                    batches = itertools.chain((batch[i:],), batches)
                    n += i
                    break
                n += len(batch)
            else:
                return   # nothing but blank lines: no run
        if form == "log":
            yield from _log_events(batches, n, label)
        else:
            yield from _jsonl_events(batches, n, label)
    finally:
        if owned is not None:
            owned.close()


def _not_utf8(label: str, n: int, bad: _Undecodable) -> str:
    raw, exc = bad.raw, bad.exc
    col = len(raw[:exc.start].decode("utf-8", "replace")) + 1
    return f"{label}:{n}: not UTF-8 text (byte {raw[exc.start]:#04x} at column {col})"


def _log_events(batches: Iterator, n: int, label: str) -> Iterator[Event]:
    """The authors' log: a run is a block of non-blank lines; a blank line (or the end) ends it.
    A line that is not UTF-8 is a BAD record of the run it stands in."""
    step_, end_, ws = STEP, END, _WS
    run, open_ = 0, False
    for batch in batches:
        if type(batch) is not list:
            n += 1
            open_ = True
            yield (BAD, run, _not_utf8(label, n, batch), n)
            continue
        for n, raw in enumerate(batch, n + 1):  # noqa: B020 - n goes on counting
            raw = raw.rstrip(ws)
            if raw:
                open_ = True
                yield (step_, run, raw, n)
            elif open_:
                yield (end_, run, None, n)
                run, open_ = run + 1, False
    if open_:
        yield (END, run, None, None)


def _jsonl_events(batches: Iterator, n: int, label: str) -> Iterator[Event]:
    """The JSON-lines form: records of interleaved runs, each run named by its key."""
    open_runs: dict[str, int] = {}   # key -> index of its open run, in the order of the indices
    count = 0                        # runs started so far
    scan, loads, ws, step_ = json.JSONDecoder().scan_once, json.loads, _WS, STEP
    for batch in batches:
        if type(batch) is not list:
            n += 1
            yield (BAD, -1, _not_utf8(label, n, batch), n)
            continue
        for n, raw in enumerate(batch, n + 1):  # noqa: B020 - n goes on counting
            raw = raw.rstrip(ws)
            if not raw:
                continue
            try:   # the fast scanner reads a whole line or gives up; json.loads says why
                rec, end = scan(raw, 0)
                if end != len(raw):
                    raise ValueError
            except (StopIteration, ValueError, RecursionError):
                try:
                    rec = loads(raw)
                except ValueError as exc:   # JSONDecodeError, or a number too long to convert
                    why = f"{exc.msg} at column {exc.colno}" \
                        if isinstance(exc, json.JSONDecodeError) else str(exc)
                    yield (BAD, -1, f"{label}:{n}: expected a JSON object, got invalid JSON "
                                    f"({why})", n)
                    continue
                except RecursionError:
                    yield (BAD, -1, f"{label}:{n}: expected a JSON object, got JSON nested "
                                    f"too deep", n)
                    continue
            if type(rec) is not dict:
                yield (BAD, -1, f"{label}:{n}: expected a JSON object {_SHAPE}, got "
                                f"{_json_kind(rec)}", n)
                continue
            key = rec.get("run")
            if type(key) is not str:
                if type(key) is int:
                    key = str(key)
                else:
                    what = "a record needs 'run'" if "run" not in rec else \
                        f"'run' must be a string or an integer, got {_json_text(key)}"
                    yield (BAD, -1, f"{label}:{n}: {what} {_SHAPE}", n)
                    continue
            step = rec.get("step")
            if type(step) is str and len(rec) == 2:   # the common record: a step
                step = step.rstrip(ws)
                if step and "\n" not in step and "\r" not in step:
                    k = open_runs.get(key)
                    if k is None:
                        k = open_runs[key] = count
                        count += 1
                    yield (step_, k, step, n)
                    continue
                what = "'step' must be an action line, got an empty one" if not step else \
                    "'step' must be one action line, got a line break in it"
            elif len(rec) == 2 and rec.get("end") is True:
                k = open_runs.pop(key, None)
                if k is not None:
                    yield (END, k, key, n)
                else:
                    yield (BAD, -1, f"{label}:{n}: end of run {key!r}, which is not open (no "
                                    f"step since its start or its last end)", n)
                continue
            else:
                extra = sorted(rec.keys() - _FIELDS)
                if extra:
                    what = f"unknown field {extra[0]!r} {_SHAPE}"
                elif "step" in rec and "end" in rec:
                    what = f"a record has 'step' or 'end', not both {_SHAPE}"
                elif "step" in rec:
                    what = f"'step' must be a string (an action line), got {_json_text(step)}"
                elif "end" in rec:
                    what = f"'end' must be true, got {_json_text(rec['end'])}"
                else:
                    what = f"a record needs 'step' or 'end' {_SHAPE}"
            k = open_runs.get(key)
            if k is None:   # a record of a run not yet open: it starts that run
                k = open_runs[key] = count
                count += 1
            yield (BAD, k, f"{label}:{n}: {what}", n)
    for key, k in open_runs.items():
        yield (END, k, key, None)


def _json_kind(value) -> str:
    return {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number")


def _json_text(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
