"""A small reduced ordered BDD (hash-consed), the canonical form of DFA states in ``automaton``.

Nodes are integers: 0 is false, 1 is true, others index ``(var, lo, hi)`` triples; two equal
Boolean functions are the same integer, so formula states compare by identity.
"""

from __future__ import annotations

__all__ = ["BDD"]

_TERMINAL = 1 << 30  # the variable index of the terminals: below every real variable


class BDD:
    """A BDD manager: ``var``, ``neg``, ``conj``, ``disj``, ``ite`` over integer nodes.

    >>> b = BDD(); x, y = b.var(0), b.var(1)
    >>> b.conj(x, y) == b.neg(b.disj(b.neg(x), b.neg(y)))
    True
    """

    def __init__(self) -> None:
        self.nodes: list[tuple[int, int, int]] = [(_TERMINAL, 0, 0), (_TERMINAL, 1, 1)]
        self._unique: dict[tuple[int, int, int], int] = {}
        self._neg: dict[int, int] = {0: 1, 1: 0}
        self._and: dict[tuple[int, int], int] = {}
        self._or: dict[tuple[int, int], int] = {}

    def mk(self, v: int, lo: int, hi: int) -> int:
        if lo == hi:
            return lo
        key = (v, lo, hi)
        u = self._unique.get(key)
        if u is None:
            u = self._unique[key] = len(self.nodes)
            self.nodes.append(key)
        return u

    def var(self, v: int) -> int:
        return self.mk(v, 0, 1)

    def neg(self, u: int) -> int:
        r = self._neg.get(u)
        if r is None:
            v, lo, hi = self.nodes[u]
            r = self._neg[u] = self.mk(v, self.neg(lo), self.neg(hi))
        return r

    def conj(self, u: int, w: int) -> int:
        if u == 0 or w == 0:
            return 0
        if u == 1 or u == w:
            return w
        if w == 1:
            return u
        key = (u, w) if u < w else (w, u)
        r = self._and.get(key)
        if r is None:
            r = self._and[key] = self._apply(self.conj, u, w)
        return r

    def disj(self, u: int, w: int) -> int:
        if u == 1 or w == 1:
            return 1
        if u == 0 or u == w:
            return w
        if w == 0:
            return u
        key = (u, w) if u < w else (w, u)
        r = self._or.get(key)
        if r is None:
            r = self._or[key] = self._apply(self.disj, u, w)
        return r

    def ite(self, f: int, g: int, h: int) -> int:
        """If f then g else h."""
        if f == 1:
            return g
        if f == 0:
            return h
        return self.disj(self.conj(f, g), self.conj(self.neg(f), h))

    def _apply(self, op, u: int, w: int) -> int:
        vu, lu, hu = self.nodes[u]
        vw, lw, hw = self.nodes[w]
        v = min(vu, vw)
        lo_u, hi_u = (lu, hu) if vu == v else (u, u)
        lo_w, hi_w = (lw, hw) if vw == v else (w, w)
        return self.mk(v, op(lo_u, lo_w), op(hi_u, hi_w))
