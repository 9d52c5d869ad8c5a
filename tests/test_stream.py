"""Tests of ``nwnlib.data.stream``: the run streams that ``nwn watch`` reads (docs/semantics.md,
"The run streams ``nwn watch`` reads").

Both forms on small texts, every kind of unreadable record, the block boundaries of the reader,
following a file that a writer thread appends to (half lines held, latency), ``stop`` and
``idle_exit``, and standard input.
"""

from __future__ import annotations

import gzip
import io
import json
import os
import statistics
import sys
import threading
import time

import pytest

from nwnlib.data import stream
from nwnlib.data.stream import BAD, END, STEP, events, stream_form

A = "r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)"
B = "r1(7):p6(y3),p3(y1)"
C = "r3(4.20):p9(y4),p6(y3)"


def check_runs(evs: list) -> None:
    """Every run with a record has exactly one END, after all its records; run indices are
    0, 1, 2, ... in the order of their first record."""
    seen: list[int] = []
    ended: set[int] = set()
    for kind, run, _, _ in evs:
        if run == -1:
            assert kind == BAD
            continue
        assert run not in ended, (run, evs)
        if run not in seen:
            seen.append(run)
        if kind == END:
            ended.add(run)
    assert seen == list(range(len(seen))), seen
    assert ended == set(seen), (ended, seen)


def run_log(text: str | bytes, **kw) -> list:
    data = text.encode() if isinstance(text, str) else text
    out = list(events(io.BytesIO(data), **kw))
    check_runs(out)
    return out


# ---------------------------------------------------------------- the authors' log


def test_log_runs_lines_and_ends():
    text = f"{A}\n{B}\n\n{C}\n"
    assert run_log(text) == [
        (STEP, 0, A, 1), (STEP, 0, B, 2), (END, 0, None, 3),
        (STEP, 1, C, 4), (END, 1, None, None)]


def test_log_runs_of_blank_lines_crlf_trailing_space_and_no_final_newline():
    text = f"\r\n \n{A}  \r\n{B}\t\r\n\r\n\r\n  \r\n\n{C}"
    assert run_log(text) == [
        (STEP, 0, A, 3), (STEP, 0, B, 4), (END, 0, None, 5),
        (STEP, 1, C, 9), (END, 1, None, None)]


def test_log_from_a_path_a_text_object_and_a_gzip_file_alike(tmp_path):
    text = f"{A}\n\n\n{B}\n{C}\n\n"
    want = [(STEP, 0, A, 1), (END, 0, None, 2), (STEP, 1, B, 4), (STEP, 1, C, 5),
            (END, 1, None, 6)]
    path = tmp_path / "log.txt"
    path.write_text(text)
    gz = tmp_path / "log.txt.gz"
    gz.write_bytes(gzip.compress(text.encode()))
    assert run_log(text) == want
    assert list(events(path)) == want
    assert list(events(str(gz))) == want
    assert list(events(io.StringIO(text))) == want


def test_nothing_but_blank_lines_is_no_run():
    assert run_log("") == []
    assert run_log("\n \r\n\n") == []
    assert list(events(io.BytesIO(b"\n\n"), form="jsonl")) == []


def test_block_boundaries_do_not_change_the_events(monkeypatch):
    """Lines (and a two-byte character) cut by the reader's blocks, a bad line among good ones:
    the same events as read in one block."""
    lines = [b"" if i % 7 == 3 else f"r{i}(5):p9(é{i}),p6(y3)".encode() + b" " * (i % 3)
             for i in range(60)]
    lines[20] = b"r1(5):p\xff"
    data = b"\n".join(lines)
    whole = run_log(data)
    assert (BAD, 3, "<stream>:21: not UTF-8 text (byte 0xff at column 8)", 21) in whole
    assert sum(e[0] == STEP for e in whole) == sum(1 for s in lines if s) - 1
    for block in (1, 2, 3, 7, 64):
        monkeypatch.setattr(stream, "_BLOCK", block)
        assert run_log(data) == whole, block


def test_a_million_lines_stream_fast(tmp_path):
    """The line layer's own cost: 300,000 step lines from a file in well under a second of CPU
    (about 0.1 s on a 2-core EPYC)."""
    path = tmp_path / "big.txt"
    path.write_text((f"{A}\n" * 99 + "\n") * 3000)
    t = time.process_time()
    n = sum(1 for _ in events(path))
    took = time.process_time() - t
    assert n == 300_000
    assert took < 1.0, took


# ---------------------------------------------------------------- JSON lines


def jsonl(*records) -> bytes:
    return "".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in records).encode()


def test_jsonl_interleaved_runs_indices_and_key_reuse():
    data = jsonl({"run": "t1", "step": A}, {"run": "t2", "step": B}, "",
                 {"run": "t1", "step": C}, {"run": "t1", "end": True},
                 {"run": 3, "step": A}, {"run": "t1", "step": B + "  "},
                 {"run": "t2", "end": True})
    assert run_log(data) == [
        (STEP, 0, A, 1), (STEP, 1, B, 2), (STEP, 0, C, 4), (END, 0, "t1", 5),
        (STEP, 2, A, 6), (STEP, 3, B, 7), (END, 1, "t2", 8),
        (END, 2, "3", None), (END, 3, "t1", None)]


def test_jsonl_crlf_blank_lines_and_no_final_newline():
    data = b'\r\n  \n{"run": "a", "step": "%s"}\r\n\r\n{"end": true, "run": "a"}' % A.encode()
    assert run_log(data) == [(STEP, 0, A, 3), (END, 0, "a", 5)]


def test_the_form_is_read_from_the_first_non_blank_line_or_forced():
    rec = json.dumps({"run": "a", "step": A})
    assert stream_form(rec) == stream_form("  " + rec) == stream_form(rec.encode()) == "jsonl"
    assert stream_form(A) == "log"
    assert run_log(f"\n\n{rec}\n")[0] == (STEP, 0, A, 3)
    assert run_log(f"\n{rec}\n", form="log") == [(STEP, 0, rec, 2), (END, 0, None, None)]
    bad = run_log(f"{A}\n", form="jsonl", label="x")
    assert [(k, r, ln) for k, r, _, ln in bad] == [(BAD, -1, 1)]
    assert bad[0][2].startswith("x:1: expected a JSON object, got invalid JSON")
    with pytest.raises(ValueError, match="form must be one of"):
        events(io.BytesIO(b""), form="json")


# ---------------------------------------------------------------- unreadable records

GOOD = {"run": "a", "step": A}
BAD_RECORDS = [   # (line, run it belongs to, what the message says after "<label>:<line>: ")
    ("{nope", -1, "expected a JSON object, got invalid JSON"),
    ('{"run": "a", "step": "x"} 1', -1, "expected a JSON object, got invalid JSON (Extra data"),
    ("[1, 2]", -1, "expected a JSON object (a record has 'run' and 'step' or 'end'), got an array"),
    ('"a"', -1, "expected a JSON object (a record has 'run' and 'step' or 'end'), got a string"),
    (json.dumps({"step": A}), -1, "a record needs 'run'"),
    (json.dumps({"run": 1.5, "step": A}), -1, "'run' must be a string or an integer, got 1.5"),
    (json.dumps({"run": True, "step": A}), -1, "'run' must be a string or an integer, got true"),
    (json.dumps({"run": "a", "step": A, "t": 3}), 0, "unknown field 't'"),
    (json.dumps({"run": "b", "stop": True}), 1, "unknown field 'stop'"),
    (json.dumps({"run": "a", "step": 5}), 0, "'step' must be a string (an action line), got 5"),
    (json.dumps({"run": "a", "step": " "}), 0, "'step' must be an action line, got an empty one"),
    (json.dumps({"run": "a", "step": A + "\n" + B}), 0, "'step' must be one action line"),
    (json.dumps({"run": "a", "step": A, "end": True}), 0, "a record has 'step' or 'end', not both"),
    (json.dumps({"run": "a"}), 0, "a record needs 'step' or 'end'"),
    (json.dumps({"run": "a", "end": False}), 0, "'end' must be true, got false"),
    (json.dumps({"run": "b", "end": True}), -1, "end of run 'b', which is not open"),
]


@pytest.mark.parametrize(("line", "run", "what"), BAD_RECORDS)
def test_a_bad_json_record_names_label_and_line_and_the_stream_goes_on(line, run, what):
    data = jsonl(GOOD, "", line, {"run": "a", "step": B}, {"run": "a", "end": True})
    out = run_log(data, label="teams.jsonl")
    assert out[0] == (STEP, 0, A, 1)
    kind, got_run, message, n = out[1]
    assert (kind, got_run, n) == (BAD, run, 3)
    assert message.startswith(f"teams.jsonl:3: {what}"), message
    assert out[2:4] == [(STEP, 0, B, 4), (END, 0, "a", 5)]
    assert len(out) == 4 + (run == 1)   # a bad record of a new key opened run 1: it ends last
    if run == 1:
        assert out[4] == (END, 1, "b", None)


def test_a_line_that_is_not_utf8_is_one_bad_event_in_either_form():
    data = f"{A}\n".encode() + b"r1(5):p9(y\xe9)\n" + f"{B}\n\n{C}\n".encode()
    out = run_log(data, label="run.txt")
    assert out == [(STEP, 0, A, 1),
                   (BAD, 0, "run.txt:2: not UTF-8 text (byte 0xe9 at column 11)", 2),
                   (STEP, 0, B, 3), (END, 0, None, 4), (STEP, 1, C, 5), (END, 1, None, None)]
    # a run of nothing but a bad line is still a run of its own, ended like any other
    assert run_log(b"\xff\n\n" + A.encode())[1:] == [
        (END, 0, None, 2), (STEP, 1, A, 3), (END, 1, None, None)]
    data = jsonl(GOOD) + b'{"run": "a", "step": "\xff"}\n' + jsonl({"run": "a", "end": True})
    assert run_log(data, label="j") == [
        (STEP, 0, A, 1), (BAD, -1, "j:2: not UTF-8 text (byte 0xff at column 23)", 2),
        (END, 0, "a", 3)]


def test_a_path_names_itself_in_messages_and_a_missing_file_fails_at_the_call(tmp_path):
    path = tmp_path / "log.txt"
    path.write_bytes(b"\xff\n")
    assert list(events(path))[0][2] == f"{path}:1: not UTF-8 text (byte 0xff at column 1)"
    with pytest.raises(FileNotFoundError):
        events(tmp_path / "missing.txt")


# ---------------------------------------------------------------- following a file


def writer(path, pieces, flushed, pause=0.02, done=None):
    """Append ``pieces`` (bytes) to ``path`` one at a time with pauses, recording in ``flushed``
    when each piece that ends a line was flushed."""
    with open(path, "ab", buffering=0) as fh:
        for piece, wait in pieces:
            time.sleep(wait if wait is not None else pause)
            fh.write(piece)
            if piece.endswith(b"\n"):
                flushed.append(time.perf_counter())
    if done is not None:
        time.sleep(0.05)
        done.set()


def test_follow_holds_a_half_line_keeps_order_and_is_fast(tmp_path):
    path = tmp_path / "live.txt"
    path.write_bytes(f"{A}\n".encode())   # there before the stream starts
    lines = [f"r{i}(5):p9(y4),p6(y{i})" for i in range(1, 13)]
    pieces = []
    for i, line in enumerate(lines):
        if i == 5:   # half a line, flushed, a long pause, then the rest
            pieces += [(line[:9].encode(), None), (line[9:].encode() + b"\n", 0.15)]
        else:
            pieces.append((line.encode() + b"\n", None))
        if i == 7:
            pieces.append((b"\n", None))   # a run ends
    pieces += [(b"r9(1):p1(", None), (b"y1),p2(y2)", None)]   # a last line without newline
    stop, flushed, arrived, out = threading.Event(), [], [], []
    w = threading.Thread(target=writer, args=(path, pieces, flushed), kwargs={"done": stop})
    start = time.perf_counter()
    w.start()
    for event in events(path, follow=True, stop=stop):
        out.append(event)
        if event[0] == STEP:
            arrived.append(time.perf_counter())
    w.join()
    assert time.perf_counter() - start < 3
    check_runs(out)
    want = [(STEP, 0, A, 1)] + [(STEP, 0, s, i + 2) for i, s in enumerate(lines[:8])] + \
        [(END, 0, None, 10)] + [(STEP, 1, s, i + 11) for i, s in enumerate(lines[8:])] + \
        [(STEP, 1, "r9(1):p1(y1),p2(y2)", 15), (END, 1, None, None)]
    assert out == want   # in particular the half line never came alone
    latency = [a - f for a, f in zip(arrived[1:-1], flushed[:12], strict=True)]
    assert min(latency) >= 0
    assert statistics.median(latency) < 0.05, latency


def test_follow_ends_after_idle_exit_without_new_bytes(tmp_path):
    path = tmp_path / "live.txt"
    path.write_bytes(f"{A}\n{B}\n\n".encode())
    flushed: list[float] = []
    w = threading.Thread(target=writer, args=(path, [(f"{C}\n".encode(), 0.1)], flushed))
    w.start()
    out = list(events(path, follow=True, idle_exit=0.3))
    ended = time.perf_counter()
    w.join()
    assert out == [(STEP, 0, A, 1), (STEP, 0, B, 2), (END, 0, None, 3), (STEP, 1, C, 4),
                   (END, 1, None, None)]
    assert 0.25 <= ended - flushed[0] < 0.75, ended - flushed[0]


def test_stop_ends_a_follow_that_waits_and_reads_the_held_line(tmp_path):
    path = tmp_path / "live.txt"
    path.write_bytes(f"{A}\n{B}".encode())
    stop = threading.Event()
    timer = threading.Timer(0.2, stop.set)
    start = time.perf_counter()
    timer.start()
    out = list(events(path, follow=True, stop=stop))
    took = time.perf_counter() - start
    assert out == [(STEP, 0, A, 1), (STEP, 0, B, 2), (END, 0, None, None)]
    assert 0.15 <= took < 1.0, took
    stop.set()   # set before the start: the stream ends at once, with what it had read
    assert list(events(path, follow=True, stop=stop))[-1] == (END, 0, None, None)


def test_follow_a_jsonl_file_ends_open_runs_at_stop(tmp_path):
    path = tmp_path / "live.jsonl"
    path.write_bytes(jsonl({"run": "x", "step": A}, {"run": "y", "step": B}))
    flushed: list[float] = []
    pieces = [(b'{"run": "x", "end": tr', None), (b'ue}\n', 0.05),
              (jsonl({"run": "x", "step": C}), None)]
    w = threading.Thread(target=writer, args=(path, pieces, flushed))
    w.start()
    out = list(events(path, follow=True, idle_exit=0.25))
    w.join()
    check_runs(out)
    assert out == [(STEP, 0, A, 1), (STEP, 1, B, 2), (END, 0, "x", 3), (STEP, 2, C, 4),
                   (END, 1, "y", None), (END, 2, "x", None)]


# ---------------------------------------------------------------- standard input


def test_stdin_as_bytes_and_as_text(monkeypatch):
    data = f"{A}\n\n".encode() + b"\xff\n"
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    assert list(events("-")) == [(STEP, 0, A, 1), (END, 0, None, 2),
                                 (BAD, 1, "<stdin>:3: not UTF-8 text (byte 0xff at column 1)", 3),
                                 (END, 1, None, None)]
    monkeypatch.setattr(sys, "stdin", io.StringIO(f"{A}\n{B}"))
    assert list(events("-", follow=True, label="team")) == [
        (STEP, 0, A, 1), (STEP, 0, B, 2), (END, 0, None, None)]


def test_stdin_pipe_streams_each_line_as_it_is_written(monkeypatch):
    """A pipe's lines come as they are written, long before its end."""
    r, w = os.pipe()
    with os.fdopen(r, "r") as rfh, os.fdopen(w, "wb", buffering=0) as wfh:
        monkeypatch.setattr(sys, "stdin", rfh)
        flushed: list[float] = []
        got: list[tuple] = []

        def write():
            for line in (A, B, "", C):
                time.sleep(0.03)
                wfh.write(line.encode() + b"\n")
                flushed.append(time.perf_counter())
            time.sleep(0.2)
            wfh.close()

        t = threading.Thread(target=write)
        t.start()
        for event in events("-"):
            got.append((event, time.perf_counter()))
        t.join()
    assert [e for e, _ in got] == [(STEP, 0, A, 1), (STEP, 0, B, 2), (END, 0, None, 3),
                                   (STEP, 1, C, 4), (END, 1, None, None)]
    lags = [at - f for (_, at), f in zip(got[:4], flushed, strict=True)]
    assert max(lags) < 0.1, lags   # each line came at once, not at the pipe's end (0.2 s later)
