"""Duration tables: per directed move, the measured durations the generator samples from.

The low-level simulator (paper §III-C, docs/design.md §8) measures each directed move of an
environment repeatedly and stores a table; the generator draws each action's duration from the
samples of its move (seeded). The file is JSON::

    {"environment": "shopping_mall", "profile": "nominal", ...,
     "moves": [{"p_start": 9, "p_end": 6, "mean": 5.1, "std": 0.3, "samples": [5.0, 5.2, ...]}, ...]}

with places as the log writes them (``9`` for ``p9``). Extra top-level keys are kept as metadata.
Every error names the file and the key path (``moves[3].samples[2]``).
"""

from __future__ import annotations

import json
import math
import os
import random
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..base.errors import LocatedError
from . import outputs

__all__ = ["DurationTable", "DurationTableError", "MoveDurations", "load", "save"]


class DurationTableError(LocatedError):
    """A malformed duration table: ``str(err)`` is ``"<file>: <key path>: <what was expected>"``
    (the located error of :mod:`nwnlib.base.errors`)."""


@dataclass(frozen=True)
class MoveDurations:
    """The samples of one directed move (seconds), with their mean and standard deviation."""

    p_start: int
    p_end: int
    samples: tuple[float, ...]
    mean: float
    std: float

    @staticmethod
    def of(p_start: int, p_end: int, samples: Iterable[float]) -> MoveDurations:
        xs = tuple(float(x) for x in samples)
        if not xs:
            raise ValueError(f"move p{p_start} -> p{p_end} has no samples")
        std = statistics.pstdev(xs) if len(xs) > 1 else 0.0
        return MoveDurations(p_start, p_end, xs, statistics.fmean(xs), std)


@dataclass(frozen=True)
class DurationTable:
    """Samples per directed move ``(p_start, p_end)`` (log place ids) and metadata.

    >>> t = DurationTable.from_moves([MoveDurations.of(9, 6, [5.0, 5.5])])
    >>> t.mean(9, 6), t.sample(9, 6, random.Random(0)) in (5.0, 5.5)
    (5.25, True)
    """

    moves: Mapping[tuple[int, int], MoveDurations]
    meta: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @staticmethod
    def from_moves(moves: Iterable[MoveDurations], **meta: Any) -> DurationTable:
        table: dict[tuple[int, int], MoveDurations] = {}
        for m in moves:
            key = (m.p_start, m.p_end)
            if key in table:
                raise ValueError(f"duplicate move p{m.p_start} -> p{m.p_end}")
            table[key] = m
        return DurationTable(MappingProxyType(table), MappingProxyType(dict(meta)))

    def get(self, p_start: int, p_end: int) -> MoveDurations:
        try:
            return self.moves[(p_start, p_end)]
        except KeyError:
            raise KeyError(f"duration table has no move p{p_start} -> p{p_end}") from None

    def mean(self, p_start: int, p_end: int) -> float:
        return self.get(p_start, p_end).mean

    def sample(self, p_start: int, p_end: int, rng: random.Random) -> float:
        """One duration of the move, drawn uniformly from its samples."""
        xs = self.get(p_start, p_end).samples
        return xs[rng.randrange(len(xs))]

    def missing(self, moves: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
        """The moves of ``moves`` the table lacks."""
        return [m for m in moves if m not in self.moves]

    def to_json(self) -> str:
        data = dict(self.meta)
        data["moves"] = [{"p_start": m.p_start, "p_end": m.p_end, "mean": m.mean, "std": m.std,
                          "samples": list(m.samples)} for m in self.moves.values()]
        return json.dumps(data, indent=1, allow_nan=False) + "\n"


def _is_table(path: Path) -> bool:
    load(path)
    return True


#: a duration table file, for :mod:`nwnlib.data.outputs`: one that :func:`load` reads.
TABLE = outputs.Kind("duration table", False, _is_table)


def save(table: DurationTable, path: str | os.PathLike, replace: bool = False) -> None:
    """Write the table as JSON, atomically, where nothing stands or (``replace``) over a
    previous duration table (:func:`nwnlib.data.outputs.check`)."""
    outputs.write_text(path, table.to_json(), TABLE, replace=replace)


def load(path: str | os.PathLike) -> DurationTable:
    """Read and check a duration table file."""
    source = str(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DurationTableError(source, "", f"invalid JSON at line {exc.lineno} column "
                                             f"{exc.colno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise DurationTableError(source, "", "expected a JSON object")
    if "moves" not in data:
        raise DurationTableError(source, "moves", "missing required key")
    moves = data.pop("moves")
    if not isinstance(moves, list):
        raise DurationTableError(source, "moves", "expected a list")
    out = []
    for i, m in enumerate(moves):
        key = f"moves[{i}]"
        if not isinstance(m, dict):
            raise DurationTableError(source, key, "expected an object")
        unknown = set(m) - {"p_start", "p_end", "mean", "std", "samples"}
        if unknown:
            raise DurationTableError(source, f"{key}.{sorted(unknown)[0]}", "unknown key")
        for k in ("p_start", "p_end", "samples"):
            if k not in m:
                raise DurationTableError(source, f"{key}.{k}", "missing required key")
        for k in ("p_start", "p_end"):
            if isinstance(m[k], bool) or not isinstance(m[k], int) or m[k] < 0:
                raise DurationTableError(source, f"{key}.{k}", f"expected a place id >= 0, got {m[k]!r}")
        xs = m["samples"]
        if not isinstance(xs, list) or not xs:
            raise DurationTableError(source, f"{key}.samples", "expected a non-empty list")
        for j, x in enumerate(xs):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
                raise DurationTableError(source, f"{key}.samples[{j}]",
                                         f"expected a finite duration >= 0, got {x!r}")
        out.append(MoveDurations.of(m["p_start"], m["p_end"], xs))
    try:
        return DurationTable.from_moves(out, **data)
    except ValueError as exc:
        raise DurationTableError(source, "moves", str(exc)) from None


def nominal(moves: Sequence[tuple[int, int, float]], **meta: Any) -> DurationTable:
    """A one-sample table holding the nominal duration of each ``(p_start, p_end, seconds)``."""
    return DurationTable.from_moves((MoveDurations.of(a, b, [s]) for a, b, s in moves), **meta)
