"""The exact LTLf monitor: verdicts and the index where they are decided (docs/design.md §3).

The monitor runs the mission's minimal DFA over an observation trace. ``decided_at`` is the first
index after which no continuation can change the verdict: the DFA has entered a trap (violated
for good) or an accepting sink (satisfied for good); ``None`` when only the end of the trace
decides. The batch form runs many traces at once over the DFA's transition table (numpy).

The online alarm (``nwn watch``, :mod:`nwnlib.detect.online`) needs only the violation side:
:func:`condemned_at` is the first index after which *no* continuation can satisfy the formula
(the DFA is in a trap), never earlier; ``None`` when no prefix is condemned (a run that ends
unsatisfied without a trap is condemned by its end only).
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from .automaton import DFA, to_dfa
from .syntax import Formula

__all__ = ["BatchVerdict", "Verdict", "condemned_at", "condemned_codes", "encode_traces", "monitor",
           "monitor_batch", "monitor_codes"]


@dataclass(frozen=True)
class Verdict:
    """``satisfied``: the trace satisfies the formula; ``decided_at``: see the module docstring."""

    satisfied: bool
    decided_at: int | None


@dataclass(frozen=True)
class BatchVerdict:
    """Per-trace verdicts: ``satisfied`` (bool array) and ``decided_at`` (int array, -1 = None)."""

    satisfied: np.ndarray
    decided_at: np.ndarray

    def __len__(self) -> int:
        return len(self.satisfied)

    def __getitem__(self, i: int) -> Verdict:
        d = int(self.decided_at[i])
        return Verdict(bool(self.satisfied[i]), None if d < 0 else d)


def _dfa(dfa_or_formula: DFA | Formula | str) -> DFA:
    return dfa_or_formula if isinstance(dfa_or_formula, DFA) else to_dfa(dfa_or_formula)


def monitor(dfa_or_formula: DFA | Formula | str, trace: Sequence[Collection[str]]) -> Verdict:
    """Run the monitor over one non-empty trace.

    >>> monitor("F(y1 & F(y2 & F y3))", [{"y4"}, {"y1"}, {"y2"}, {"y3"}, {"y6"}])
    Verdict(satisfied=True, decided_at=3)
    >>> monitor("G !y6", [{"y4"}, {"y6"}, {"y3"}])
    Verdict(satisfied=False, decided_at=1)
    """
    dfa = _dfa(dfa_or_formula)
    states = dfa.run(trace)
    if not states:
        raise ValueError("an LTLf trace needs at least one position (got an empty trace)")
    decided = dfa.decided
    at = next((i for i, s in enumerate(states) if s in decided), None)
    return Verdict(states[-1] in dfa.accepting, at)


def condemned_at(dfa_or_formula: DFA | Formula | str, trace: Sequence[Collection[str]]
                 ) -> int | None:
    """The first index (0-based) after which no continuation of ``trace`` satisfies the
    formula: the DFA has entered a trap. ``None`` when it never does.

    >>> condemned_at("G !y6", [{"y4"}, {"y3"}, {"y6"}, {"y3"}])
    2
    >>> condemned_at("F y5", [{"y1"}, {"y2"}]) is None   # only the end condemns it
    True
    """
    dfa = _dfa(dfa_or_formula)
    traps, table, s = dfa.traps, dfa.table, dfa.initial
    for i, letter in enumerate(trace):
        s = table[s][dfa.code(letter)]
        if s in traps:
            return i
    return None


def encode_traces(dfa: DFA, traces: Sequence[Sequence[Collection[str]]]) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
    """Letter codes ``(B, L)`` (int32, padded with 0) and lengths ``(B,)`` of the traces."""
    lengths = np.fromiter((len(t) for t in traces), dtype=np.int64, count=len(traces))
    if len(traces) and lengths.min() == 0:
        i = int(np.argmin(lengths))
        raise ValueError(f"trace {i} is empty (LTLf traces need at least one position)")
    width = int(lengths.max()) if len(traces) else 0
    get = _LetterCodes(dfa.props).__getitem__
    letters = itertools.chain.from_iterable(traces)
    try:  # letters as frozensets: one C-level dict lookup each
        flat = np.fromiter(map(get, letters), dtype=np.int32, count=int(lengths.sum()))
    except TypeError:  # unhashable letters (sets): freeze them first
        flat = np.fromiter((get(frozenset(w)) for w in itertools.chain.from_iterable(traces)),
                           dtype=np.int32, count=int(lengths.sum()))
    codes = np.zeros((len(traces), width), dtype=np.int32)          # (B, L)
    codes[np.arange(width)[None, :] < lengths[:, None]] = flat      # row-major fill = trace order
    return codes, lengths


class _LetterCodes(dict):
    """frozenset letter -> code, computed on first sight."""

    def __init__(self, props: tuple[str, ...]):
        super().__init__()
        self.props = props

    def __missing__(self, letter: frozenset[str]) -> int:
        code = self[letter] = sum(1 << i for i, p in enumerate(self.props) if p in letter)
        return code


def monitor_batch(dfa_or_formula: DFA | Formula | str,
                  traces: Sequence[Sequence[Collection[str]]]) -> BatchVerdict:
    """Run the monitor over many traces at once.

    >>> v = monitor_batch("F y5", [[{"y1"}, {"y5"}], [{"y1"}, {"y2"}]])
    >>> v.satisfied.tolist(), v.decided_at.tolist()
    ([True, False], [1, -1])
    """
    dfa = _dfa(dfa_or_formula)
    codes, lengths = encode_traces(dfa, traces)
    return monitor_codes(dfa, codes, lengths)


def monitor_codes(dfa: DFA, codes: np.ndarray, lengths: np.ndarray) -> BatchVerdict:
    """The batch monitor on traces already coded by :func:`encode_traces` (``(B, L)`` letter
    codes over ``dfa.props`` and ``(B,)`` lengths): a walk over the transition table."""
    codes, lengths = np.asarray(codes), np.asarray(lengths)
    if codes.ndim != 2 or lengths.shape != codes.shape[:1]:
        raise ValueError(f"expected codes (B, L) and lengths (B,), got {codes.shape} and "
                         f"{lengths.shape}")
    if codes.size and (codes.min() < 0 or codes.max() >= 1 << len(dfa.props)):
        raise ValueError(f"letter codes must lie in 0..{(1 << len(dfa.props)) - 1}")
    if len(lengths) and (lengths.min() < 1 or lengths.max() > codes.shape[1]):
        raise ValueError("every length must be >= 1 and at most the codes' width")
    accepting = np.zeros(dfa.n_states, dtype=bool)
    accepting[list(dfa.accepting)] = True
    state, decided_at = _walk(dfa, codes, lengths, dfa.decided)
    return BatchVerdict(accepting[state], decided_at)


def condemned_codes(dfa: DFA, codes: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """:func:`condemned_at` of many coded traces (:func:`encode_traces`): ``(B,)`` int64, -1
    where no prefix is condemned.

    >>> d = to_dfa("G !y6")
    >>> condemned_codes(d, *encode_traces(d, [[{"y6"}], [{"y1"}, {"y6"}], [{"y1"}]])).tolist()
    [0, 1, -1]
    """
    return _walk(dfa, np.asarray(codes), np.asarray(lengths), dfa.traps)[1]


def _walk(dfa: DFA, codes: np.ndarray, lengths: np.ndarray, marked: Collection[int]
          ) -> tuple[np.ndarray, np.ndarray]:
    """The DFA over coded traces, all at once: the final states ``(B,)`` and the first index at
    which each trace is in a ``marked`` state ``(B,)`` (-1: never)."""
    table = dfa.array                                         # (S, 2^k)
    mark = np.zeros(dfa.n_states, dtype=bool)
    mark[list(marked)] = True
    state = np.full(len(lengths), dfa.initial, dtype=np.int32)  # (B,)
    at = np.full(len(lengths), -1, dtype=np.int64)              # (B,)
    for t in range(codes.shape[1] if codes.ndim == 2 else 0):
        live = t < lengths                                     # (B,)
        state = np.where(live, table[state, codes[:, t]], state)
        newly = live & mark[state] & (at < 0)
        at[newly] = t
    return state, at
