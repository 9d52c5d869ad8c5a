"""Traces flattened for the learner: every position of every trace on one axis, letters as
bitmasks over one proposition order, with the per-trace reductions the pattern evaluators of
:mod:`nwnlib.ltl.patterns` and the search of :mod:`nwnlib.ltl.search` share (next occurrences,
any/last per trace, the distinct letters).

>>> t = Traces.of([[{"y1"}, {"y2"}], [{"y2"}]])
>>> t.props, t.codes.tolist(), t.starts.tolist(), t.lengths.tolist()
(('y1', 'y2'), [1, 2, 2], [0, 2], [2, 1])
>>> t.next_occurrence(frozenset({"y2"})).tolist()   # position 3 = none (and the sentinel)
[1, 1, 2, 3]
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..base.order import natural_key

__all__ = ["Atom", "Traces"]

Atom = frozenset  # a conjunction of propositions, frozenset[str]


@dataclass(frozen=True)
class Traces:
    """Traces over ``props``, flattened: ``codes`` (T,) letter bitmasks, ``starts``/``lengths``
    (B,), ``ends`` (T,) the end (exclusive) of each position's trace."""

    props: tuple[str, ...]
    codes: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    _nxt: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, traces: Sequence[Sequence[Collection[str]]],
           props: Sequence[str] | None = None) -> Traces:
        """Flatten ``traces`` (non-empty sequences of sets of propositions)."""
        if props is None:
            props = sorted(set().union(*(set().union(*t) for t in traces)) if traces else set(),
                           key=natural_key)
        props = tuple(props)
        if len(props) > 62:
            raise ValueError(f"at most 62 propositions are supported, got {len(props)}")
        bit = {p: 1 << i for i, p in enumerate(props)}
        lengths = np.fromiter((len(t) for t in traces), dtype=np.int64, count=len(traces))
        if len(traces) and lengths.min() == 0:
            raise ValueError(f"trace {int(np.argmin(lengths))} is empty (LTLf traces need at "
                             "least one position)")
        memo: dict[frozenset, int] = {}

        def code(letter) -> int:
            key = letter if isinstance(letter, frozenset) else frozenset(letter)
            c = memo.get(key)
            if c is None:
                c = memo[key] = sum(bit.get(p, 0) for p in key)
            return c

        codes = np.fromiter((code(w) for t in traces for w in t), dtype=np.int64,
                            count=int(lengths.sum()))
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        return cls(props, codes, starts, lengths)

    def __len__(self) -> int:
        return len(self.lengths)

    @property
    def n_positions(self) -> int:
        return len(self.codes)

    @cached_property
    def ends(self) -> np.ndarray:
        return np.repeat(self.starts + self.lengths, self.lengths)          # (T,)

    @cached_property
    def successor(self) -> np.ndarray:
        """(T + 1,) the next position of the same trace, else T (also at the sentinel T)."""
        t = self.n_positions
        nxt = np.arange(1, t + 1)
        return np.append(np.where(nxt < self.ends, nxt, t), t).astype(np.int32)

    def mask(self, atom: Atom) -> int:
        """The atom's bitmask; 0 bits set where it names a proposition the traces never carry
        (then it never holds: see :meth:`holds_at`)."""
        bit = {p: i for i, p in enumerate(self.props)}
        return sum(1 << bit[p] for p in atom if p in bit)

    def holds_at(self, atom: Atom) -> np.ndarray:
        """(T,) whether ``atom`` holds at each position."""
        if any(p not in self.props for p in atom):
            return np.zeros(self.n_positions, dtype=bool)
        m = self.mask(atom)
        return (self.codes & m) == m

    def next_occurrence(self, atom: Atom) -> np.ndarray:
        """(T + 1,) the first position >= i of i's trace where ``atom`` holds, else T (also at
        index T, the sentinel). Cached per atom."""
        out = self._nxt.get(atom)
        if out is None:
            t = self.n_positions
            hold = np.flatnonzero(self.holds_at(atom))
            j = np.searchsorted(hold, np.arange(t))
            cand = np.append(hold, t)[j]
            out = np.append(np.where(cand < self.ends, cand, t), t).astype(np.int32)
            self._nxt[atom] = out
        return out

    def any_per_trace(self, flags: np.ndarray) -> np.ndarray:
        """(B,) whether some position of each trace is flagged."""
        if not len(self):
            return np.zeros(0, dtype=bool)
        return np.logical_or.reduceat(flags, self.starts)

    def last_per_trace(self, flags: np.ndarray) -> np.ndarray:
        """(B,) the last flagged position of each trace (global index), -1 if none."""
        if not len(self):
            return np.zeros(0, dtype=np.int64)
        pos = np.where(flags, np.arange(self.n_positions), -1)
        return np.maximum.reduceat(pos, self.starts)

    def letters(self) -> set[frozenset[str]]:
        """The distinct letters (sets of propositions) of the traces."""
        return {frozenset(p for i, p in enumerate(self.props) if c >> i & 1)
                for c in np.unique(self.codes).tolist()}

    def count_per_trace(self, flags: np.ndarray) -> np.ndarray:
        """(B,) how many positions of each trace are flagged."""
        if not len(self):
            return np.zeros(0, dtype=np.int64)
        return np.add.reduceat(flags.astype(np.int64), self.starts)
