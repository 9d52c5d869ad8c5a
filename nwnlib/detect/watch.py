"""The engine of ``nwn watch``: a stream's events in (:func:`nwnlib.data.stream.events`), the
detectors of :mod:`nwnlib.detect.online` stepped over each run, JSON-ready alarm lines out, at
once when the source is followed or standard input, by batches of runs for a finished file
(beyond the paper; docs/design.md §11).

>>> from nwnlib.core.env import load
>>> from nwnlib.detect.online import Monitors
>>> w = Watch(Monitors({"monitor": "G !y10"}, load("shopping_mall")), [], "log", summary=True)
>>> events = [("step", 0, "r1(5):p9(y4),p10(y10)", 1), ("end", 0, None, None)]
>>> [line for e in events for line in w.feed(e)][0]["step"]
1
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from ..data.stream import BAD, END, STEP
from ..data.trajlog import Step, StepParser, TrajlogError
from .online import DETECTORS, Alarm, Learned, Monitors, mask_bits

__all__ = ["Watch"]


@dataclass
class _Run:
    index: int
    key: str | None
    steps: list[Step]
    state: int
    where: list[int]
    raised: int                  # bit j: monitor j has raised its alarm
    heard: set[int]              # the learned detectors (by position) that have raised theirs
    carries: list[Any]
    alarms: list[Alarm]
    error: str | None = None


class Watch:
    """The engine of ``nwn watch``: events of :func:`nwnlib.data.stream.events` in, JSON-ready
    dicts out (alarms; with ``summary`` one ``"end": true`` line per run). ``stepwise``: learned
    detectors score each step as it arrives (a followed file, stdin); otherwise the runs of a
    finished file are scored ``batch`` at a time, a pass over each (the same scores), and each
    run's lines come when its batch is done. ``warn`` receives the messages about unreadable
    runs (the run's summary says so too)."""

    def __init__(self, monitors: Monitors | None, learned: Sequence[Learned], path: str,
                 summary: bool = False, stepwise: bool = True, batch: int = 256,
                 warn: Callable[[str], None] = lambda m: None):
        self.monitors, self.learned, self.summary = monitors, list(learned), summary
        self.stepwise, self.batch, self.warn = stepwise or not learned, batch, warn
        self.parse = StepParser(path)
        self.runs: dict[int, _Run] = {}
        self.pending: list[_Run] = []
        self.counts = {"runs": 0, "steps": 0, "alarms": 0, "unreadable": 0}

    def _run(self, index: int) -> _Run:
        r = self.runs.get(index)
        if r is None:
            m = self.monitors
            r = self.runs[index] = _Run(index, None, [], m.initial if m else 0,
                                        list(m.where0) if m else [], 0, set(),
                                        [d.begin() for d in self.learned] if self.stepwise else [],
                                        [])
        return r

    def feed(self, event: tuple) -> Iterator[dict[str, Any]]:
        """The lines this event releases."""
        kind, index, payload, line = event
        if kind == STEP:
            r = self._run(index)
            if r.error is None:
                yield from self._step(r, payload, line)
        elif kind == END:
            r = self._run(index)
            r.key = payload
            del self.runs[index]
            yield from self._end(r)
        elif kind == BAD:
            if index >= 0:
                r = self._run(index)
                if r.error is None:
                    self._unreadable(r, payload)
            else:
                self.warn(payload)

    def close(self) -> Iterator[dict[str, Any]]:
        """What is still held at the end of the source (a last partial batch)."""
        for r in list(self.runs.values()):   # the stream ends every run; a caller may not
            del self.runs[r.index]
            yield from self._end(r)
        yield from self._flush()

    def _unreadable(self, r: _Run, message: str) -> None:
        r.error = message
        self.counts["unreadable"] += 1
        self.warn(f"{message} (run {r.index} is unreadable: its further steps are not judged)")

    def _step(self, r: _Run, text: str, line: int) -> Iterator[dict[str, Any]]:
        try:
            step = self.parse(text, line)
            m = self.monitors
            if m is not None:
                r.state = m.advance(r.state, r.where, step)
        except TrajlogError as exc:
            self._unreadable(r, str(exc))
            return
        except ValueError as exc:
            self._unreadable(r, f"{self.parse.path}:{line}: {exc}")
            return
        r.steps.append(step)
        self.counts["steps"] += 1
        new = []
        if m is not None:
            bits = m.trapped[r.state] & ~r.raised
            if bits:
                r.raised |= bits
                new += [m.alarm(r.index, j, tuple(r.steps), "trap") for j in mask_bits(bits)]
        if self.stepwise:
            for j, d in enumerate(self.learned):
                if j in r.heard:
                    continue
                try:
                    s = d.feed(r.carries[j], step)
                except ValueError as exc:
                    self._unreadable(r, f"{self.parse.path}:{line}: {exc}")
                    return
                if s >= d.threshold:
                    r.heard.add(j)
                    new.append(d.alarm(r.index, tuple(r.steps), s))
        r.alarms += new
        if self.stepwise:
            yield from self._emit(new)

    def _emit(self, alarms: Sequence[Alarm]) -> Iterator[dict[str, Any]]:
        for a in alarms:
            self.counts["alarms"] += 1
            yield a.as_dict()

    def _end(self, r: _Run) -> Iterator[dict[str, Any]]:
        self.counts["runs"] += 1
        m = self.monitors
        if r.error is None and r.steps and m is not None:
            end = [m.alarm(r.index, j, tuple(r.steps), "end")
                   for j in mask_bits(m.rejecting[r.state] & ~r.raised)]
            r.alarms += end
            if self.stepwise:
                yield from self._emit(end)
        if self.stepwise:
            yield from self._summary(r)
        else:
            self.pending.append(r)
            if len(self.pending) >= self.batch:
                yield from self._flush()

    def _flush(self) -> Iterator[dict[str, Any]]:
        runs, self.pending = self.pending, []
        ok = [r for r in runs if r.error is None and r.steps]
        for d in self.learned:
            try:
                found = d.first_alarms([tuple(r.steps) for r in ok], [r.index for r in ok])
            except ValueError:   # a robot or place the detector does not know: find the run
                found = []
                for r in ok:
                    try:
                        found += d.first_alarms([tuple(r.steps)], [r.index])
                    except ValueError as exc:
                        self._unreadable(r, f"{self.parse.path}: run {r.index}: {exc}")
                        found.append(None)
            for r, a in zip(ok, found, strict=True):
                if a is not None and r.error is None:
                    r.alarms.append(a)
        order = {n: i for i, n in enumerate(DETECTORS)}
        for r in runs:
            yield from self._emit(sorted(r.alarms, key=lambda a: (a.step, order[a.detector])))
            yield from self._summary(r)

    def _summary(self, r: _Run) -> Iterator[dict[str, Any]]:
        if not self.summary:
            return
        verdict = "unreadable" if r.error else "spurious" if r.alarms else "normal"
        out: dict[str, Any] = {"run": r.index, "end": True, "verdict": verdict,
                               "steps": len(r.steps),
                               "alarms": sorted({a.detector for a in r.alarms},
                                                key=DETECTORS.index)}
        if r.key is not None:
            out["id"] = r.key
        if r.error:
            out["error"] = r.error
        yield out
