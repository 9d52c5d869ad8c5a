"""The paper authors' published datasets: their label segments, as dataset directories.

The published logs (vendored in the repository under ``data/authors/ShoppingMall/``, gzipped, with
their provenance in ``data/authors/README.md``) come with labels as index ranges in a README;
``data/authors/NOTES.md`` lists them per file. :data:`PRESETS` holds those ranges
(0-based, end exclusive, in file order). Slow and fast segments run the normal mission with
other durations: execution anomalies, labelled spurious (1) here as in the paper.
:func:`build` turns a log and its segments into a dataset directory (docs/design.md §5).
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

from . import trajlog

__all__ = ["ENVIRONMENT", "MISSIONS", "PRESETS", "SEMANTICS", "Segment", "build", "log_path",
           "parse_segments", "preset"]

# The normal missions of the published ShoppingMall files (DatasetK: K), recovered from the authors'
# nets (data/authors/NOTES.md "Missions behind the files"); the others' are not known.
MISSIONS = {
    "1": "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)",
    "2": "F(y3 & F(y2 & F(y6 & F(y5 & F y1)))) & G(!y10 & !y9 & !y8 & !y7) & G(y1 -> y5)",
    "3": "F(y8 & y7 & y9 & y10)",
    "6": "F(y5 | y6) & G !(y5 & y6) & G(!y7 & !y8 & !y9 & !y10)",
}

#: the environment of the published files, and the observation semantics of the authors' Renew
#: nets (a label is observed again when a robot stays: docs/design.md §4).
ENVIRONMENT, SEMANTICS = "shopping_mall", "renew"

Segment = tuple[int, int, int, str]  # start, end (exclusive), label, name

_DATASET_123 = [(0, 1000, 0, "normal"), (1000, 1600, 1, "spurious"), (1600, 1750, 1, "normal slow"),
                (1750, 1900, 1, "normal fast"), (1900, 1950, 1, "spurious fast"),
                (1950, 2000, 1, "spurious slow")]
_TEST_123 = [(0, 150, 0, "normal"), (150, 200, 1, "spurious"), (200, 225, 1, "normal slow"),
             (225, 250, 1, "normal fast"), (250, 275, 1, "spurious fast"),
             (275, 300, 1, "spurious slow")]
_DATASET_4 = [(0, 1000, 0, "normal"), (1000, 1500, 1, "spurious A"), (1500, 2000, 1, "spurious B")]
_TEST_4 = [(0, 150, 0, "normal"), (150, 225, 1, "spurious A"), (225, 300, 1, "spurious B")]
_DATASET_2 = [(0, 1000, 0, "normal"), (1000, 2000, 1, "spurious")]
_TEST_2 = [(0, 150, 0, "normal"), (150, 300, 1, "spurious")]

PRESETS: dict[str, list[Segment]] = {}
for _k in ("1", "2", "3", "4", "5", "6", "7_1", "7_2"):
    _d, _t = {"1": (_DATASET_123, _TEST_123), "2": (_DATASET_123, _TEST_123),
              "3": (_DATASET_123, _TEST_123), "4": (_DATASET_4, _TEST_4)}.get(_k, (_DATASET_2, _TEST_2))
    for _suffix in ("", "_noisy"):
        PRESETS[f"ShoppingMall/Dataset{_k}{_suffix}"] = _d
        PRESETS[f"ShoppingMall/Testset{_k}{_suffix}"] = _t


def log_path(directory: str | os.PathLike, name: str) -> Path:
    """The log ``name`` (``Dataset1_noisy``) in ``directory``: ``name.txt``, else the gzipped
    ``name.txt.gz`` the repository keeps; an error naming both when neither exists.

    >>> import tempfile; d = Path(tempfile.mkdtemp()); _ = (d / "A.txt.gz").write_bytes(b"")
    >>> log_path(d, "A").name
    'A.txt.gz'
    """
    d = Path(directory)
    for candidate in (d / f"{name}.txt", d / f"{name}.txt.gz"):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no {name}.txt or {name}.txt.gz in {d}")


def preset(name: str) -> list[Segment]:
    """The segments of a published file by name (``ShoppingMall/Dataset2``).

    >>> [s[:3] for s in preset("ShoppingMall/Dataset6")]
    [(0, 1000, 0), (1000, 2000, 1)]
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r} (presets: ShoppingMall/Dataset1 ... "
                       f"ShoppingMall/Testset7_2, with or without _noisy)") from None


def parse_segments(text: str) -> list[Segment]:
    """``0:1000=0,1000:2000=1`` -> segments; errors name the offending part.

    >>> parse_segments("0:10=0,10:20=1")
    [(0, 10, 0, 'segment 0'), (10, 20, 1, 'segment 1')]
    """
    out = []
    for k, part in enumerate(text.split(",")):
        m = re.fullmatch(r"\s*(\d+):(\d+)=([01])\s*", part)
        if m is None:
            raise ValueError(f"segment {part!r}: expected START:END=LABEL, e.g. 0:1000=0")
        a, b = int(m.group(1)), int(m.group(2))
        if a >= b:
            raise ValueError(f"segment {part!r}: START must be below END")
        out.append((a, b, int(m.group(3)), f"segment {k}"))
    return out


def build(log: str | os.PathLike, segments: Sequence[Segment], out: str | os.PathLike,
          source: str = "", replace: bool = False) -> Path:
    """Write a dataset directory from a published log and its label segments; the segments must
    cover every trajectory exactly once. ``meta.json`` records the environment and the
    :data:`SEMANTICS` the authors' nets used, so ``nwn mine`` on it reads them; ``out`` must not
    exist, or be a previous dataset directory and ``replace`` set
    (:func:`nwnlib.data.trajlog.write_dataset`)."""
    trajlog.outputs.check(out, trajlog.DATASET, replace=replace)
    trajectories = trajlog.read(log)
    n = len(trajectories)
    label: list[tuple[int, str] | None] = [None] * n
    for a, b, y, name in segments:
        if b > n:
            raise ValueError(f"segment {a}:{b} ({name}) runs past the {n} trajectories of {log}")
        for i in range(a, b):
            if label[i] is not None:
                raise ValueError(f"trajectory {i} of {log} is in two segments")
            label[i] = (y, name)
    missing = [i for i, v in enumerate(label) if v is None]
    if missing:
        raise ValueError(f"{len(missing)} trajectories of {log} are in no segment "
                         f"(first: {missing[0]})")
    rows = [{"index": i, "label": v[0], "segment": v[1]} for i, v in enumerate(label)]
    meta = {"source": source or str(log), "segments": [list(s) for s in segments],
            "labels": "the authors' README segments (slow/fast segments labelled 1)",
            "environment": ENVIRONMENT, "semantics": SEMANTICS}
    return trajlog.write_dataset(out, trajectories, rows, meta, replace=replace)
