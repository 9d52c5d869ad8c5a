"""Boolean set cover of the spurious runs by patterns: the learner's step 2
(:mod:`nwnlib.ltl.learn`, after Scarlet's Boolean set cover, Raha et al., TACAS 2022).

Each candidate is an :class:`Item`: a clause (one pattern, or a disjunction of two), its size
and two bitsets (Python ints): the normal runs it rejects (errors) and the spurious runs it
rejects. A formula is a conjunction of items; its errors are the normal runs some item rejects
plus the spurious runs no item rejects. :func:`greedy` adds the item removing the most errors
per node until the errors are within a budget; :func:`exact` is a branch and bound for the
smallest conjunction within the budget (anytime: a node and a time limit).

>>> a, b = Item(("a",), 3, posfail=0, negrej=0b011), Item(("b",), 3, posfail=0, negrej=0b110)
>>> c = Item(("c",), 8, posfail=0, negrej=0b111)
>>> [it.clause for it in greedy([a, b, c], n_neg=3, budget=0, max_size=20)]
[('a',), ('b',)]
>>> best, cut = exact([a, b, c], 3, 0, upper=[c], stop=float("inf"))
>>> [it.clause for it in best], cost(best), cut
([('a',), ('b',)], 7, False)
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Item", "allowed_errors", "bits", "cost", "errors", "exact", "flags", "greedy", "prune",
           "redundant"]


def allowed_errors(max_error: float, n: int) -> int:
    """The error budget of ``n`` labelled runs: ``floor(max_error * n)``, with a tolerance for
    the float product (0.29 * 100 is 28.999999999999996 in floating point: 29 errors).

    >>> allowed_errors(0.29, 100), allowed_errors(0.0, 500), allowed_errors(0.08, 99)
    (29, 0, 7)
    """
    return int(math.floor(max_error * n + 1e-9))


def bits(mask: np.ndarray) -> int:
    """A bool array as a Python int bitset (bit i = element i).

    >>> bits(np.array([True, False, True]))
    5
    """
    if not len(mask):
        return 0
    return int.from_bytes(np.packbits(mask, bitorder="little").tobytes(), "little")


def flags(value: int, n: int) -> np.ndarray:
    """The inverse of :func:`bits`: ``(n,)`` bools.

    >>> flags(5, 3).tolist()
    [True, False, True]
    """
    raw = np.frombuffer(value.to_bytes((n + 7) // 8 or 1, "little"), dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[:n].astype(bool)


@dataclass
class Item:
    """A clause of patterns (``p`` or ``p | q``) with its size and what it rejects."""

    clause: tuple[Any, ...]
    size: int
    posfail: int     # bitset over the normal runs the clause rejects (errors)
    negrej: int      # bitset over the spurious runs it rejects


def cost(chosen: Sequence[Item]) -> int:
    """The size of the conjunction: the items and the ``&`` nodes between them."""
    return sum(it.size for it in chosen) + max(0, len(chosen) - 1)


def errors(chosen: Sequence[Item], n_neg: int) -> int:
    """Normal runs rejected plus spurious runs accepted by the conjunction."""
    pf = nr = 0
    for it in chosen:
        pf |= it.posfail
        nr |= it.negrej
    return pf.bit_count() + n_neg - nr.bit_count()


def greedy(items: Sequence[Item], n_neg: int, budget: int, max_size: int,
           start: Sequence[Item] = (), min_gain: int = 1) -> list[Item]:
    """From ``start``, add the item with the most errors removed per node until the errors are
    within ``budget`` (or no item removes at least ``min_gain`` within ``max_size``)."""
    chosen = list(start)
    pf = nr = 0
    for it in chosen:
        pf |= it.posfail
        nr |= it.negrej
    while pf.bit_count() + n_neg - nr.bit_count() > budget:
        best, best_ratio = None, 0.0
        for it in items:
            gain = (it.negrej & ~nr).bit_count() - (it.posfail & ~pf).bit_count()
            if gain < min_gain or cost(chosen + [it]) > max_size:
                continue
            ratio = gain / (it.size + 1)
            if ratio > best_ratio:
                best, best_ratio = it, ratio
        if best is None:
            break
        chosen.append(best)
        pf |= best.posfail
        nr |= best.negrej
    return chosen


def redundant(chosen: Sequence[Item], n_neg: int) -> list[Item]:
    """``chosen`` without the items whose removal does not add an error, the largest tried
    first (a greedy cover can pick a cheap item that a later one makes useless, or harmful).

    >>> a, b = Item(("a",), 3, posfail=0b1, negrej=0b011), Item(("b",), 9, posfail=0, negrej=0b111)
    >>> [it.clause for it in redundant([a, b], 3)]
    [('b',)]
    """
    out = list(chosen)
    for it in sorted(chosen, key=lambda it: -it.size):
        rest = [o for o in out if o is not it]
        if errors(rest, n_neg) <= errors(out, n_neg):
            out = rest
    return out


def exact(items: Sequence[Item], n_neg: int, budget: int, upper: Sequence[Item], stop: float,
          max_nodes: int = 200_000) -> tuple[list[Item], bool]:
    """Branch and bound for a smaller conjunction than ``upper`` whose errors are at most
    ``budget``: branch on the open spurious run with the fewest items rejecting it (each such
    item, or leaving it misclassified while the budget allows). Returns the best found and
    whether the search was cut (``max_nodes`` nodes, or the clock past ``stop``)."""
    all_neg = (1 << n_neg) - 1
    best = list(upper)
    best_cost = cost(best) if errors(best, n_neg) <= budget else math.inf
    covering: dict[int, list[Item]] = {}
    for it in items:
        m = it.negrej
        while m:
            low = m & -m
            covering.setdefault(low.bit_length() - 1, []).append(it)
            m ^= low
    for lst in covering.values():
        lst.sort(key=lambda it: (it.size, -it.negrej.bit_count()))
    min_size = min((it.size for it in items), default=1)
    nodes = 0

    def go(chosen: list[Item], nr: int, pf: int, skipped: int) -> None:
        nonlocal best, best_cost, nodes
        nodes += 1
        if nodes >= max_nodes or (nodes % 256 == 0 and time.perf_counter() > stop):
            nodes = max_nodes   # anytime: the best cover so far stands
            return
        here = cost(chosen)
        if pf.bit_count() + n_neg - nr.bit_count() <= budget:
            if here < best_cost:
                best, best_cost = list(chosen), here
            return
        if here + min_size + 1 >= best_cost:
            return
        open_ = all_neg & ~nr & ~skipped
        if not open_:
            return
        e, fewest, m = -1, None, open_
        while m:
            low = m & -m
            i = low.bit_length() - 1
            k = len(covering.get(i, ()))
            if fewest is None or k < fewest:
                e, fewest = i, k
            m ^= low
            if fewest <= 1:
                break
        for it in covering.get(e, ()):
            if here + it.size + 1 >= best_cost:
                continue
            go(chosen + [it], nr | it.negrej, pf | it.posfail, skipped)
            if nodes >= max_nodes:
                return
        if pf.bit_count() + (skipped | (1 << e)).bit_count() <= budget:
            go(chosen, nr, pf, skipped | (1 << e))   # leave e misclassified

    go([], 0, 0, 0)
    return best, nodes >= max_nodes


def prune(items: Sequence[Item], keep: int = 3000) -> list[Item]:
    """Drop items another one dominates (rejects a superset of the spurious runs and a subset
    of the normal runs, and is no larger); of equal items the smallest stays. The dominance
    check looks at the 300 widest kept items only: pruning saves work, it is not needed for
    correctness."""
    best: dict[tuple[int, int], Item] = {}
    for it in items:
        key = (it.negrej, it.posfail)
        old = best.get(key)
        if old is None or it.size < old.size:
            best[key] = it
    cands = sorted(best.values(), key=lambda it: (-it.negrej.bit_count(), it.size))
    kept: list[Item] = []
    for it in cands:
        if any(k.size <= it.size and (it.negrej & ~k.negrej) == 0 and (k.posfail & ~it.posfail) == 0
               for k in kept[:300]):
            continue
        kept.append(it)
        if len(kept) >= keep:
            break
    return kept
