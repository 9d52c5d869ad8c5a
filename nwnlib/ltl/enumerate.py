"""A general LTLf learner: bottom-up enumeration of formulas by size (issue 26).

Given labelled finite traces (label 0: the formula must hold, 1: it must not), find the
smallest formula (fewest syntax-tree nodes, :func:`nwnlib.ltl.patterns.size`) that misclassifies
at most ``floor(max_error * n)`` traces. The search follows the enumerative learners of Valizadeh,
Fijalkow and Berger ("LTL learning on GPUs", CAV 2024), Scarlet (Raha et al., TACAS 2022: a
Boolean combination of smaller formulas) and Bolt (Bathie et al., TACAS 2026: enumeration up to
a threshold, then Boolean set cover), vectorised with numpy on the CPU:

* **Truth vectors.** All positions of all traces lie on one axis of length T (trace k owns
  ``[start_k, start_k + len_k)``). A formula is represented by its value at every position, a
  boolean vector of length T stored packed (``np.packbits``, T/8 bytes). The operators act on
  whole batches of vectors: ``! & | ->`` bitwise on the packed bytes; ``X`` (strong next: false
  at a trace's last position), ``N`` (weak next: true there), ``F``, ``G``, ``U``, ``R`` on the
  unpacked vectors through *next-occurrence* indices: ``nxt(φ)[i]`` = the first position
  ``>= i`` where φ holds (a reversed ``np.minimum.accumulate``), so with ``end[i]`` the last
  position of i's trace, ``F φ = nxt(φ) <= end``, ``G φ = nxt(¬φ) > end``, ``φ U ψ = nxt(ψ) <=
  end & nxt(ψ) <= nxt(¬φ)`` and ``φ R ψ = nxt(¬ψ) > end | nxt(φ) < nxt(¬ψ)``. These are the
  semantics of :func:`nwnlib.ltl.semantics.holds`; a trace's verdict is the value at its start.
* **Enumeration by size.** Size 1: the propositions, ``true``, ``false``. Size s: the unary
  operators ``! X N F G`` over size s-1 and the binary ``& | -> U R`` over sizes (i, s-1-i).
  One representative per distinct truth vector (deduplicated by a 64-bit hash of the packed
  vector; the first, i.e. smallest, wins; a hash collision could only drop a candidate, never
  make an answer wrong). Constructions with an equivalent no larger formula are not built:
  ``!!φ``, ``F F φ``, ``G G φ``, ``F(φ U ψ)``, ``G(φ R ψ)``, operators on constants (but ``X
  true``, ``N false``), ``φ op φ``, and ``ψ & φ`` / ``ψ | φ`` beside ``φ & ψ``. Each new
  candidate's verdicts are scored against the labels (errors: label-0 traces where it is
  false plus label-1 traces where it is true); the first that meets the error bound ends the
  search. While every size is enumerated in full, the answer is a smallest formula (ties: the
  fixed enumeration order) and ``complete`` is true.
* **Bounded memory and time: a beam.** At most ``max_candidates`` distinct formulas are kept
  (T/8 bytes each; the cap is lowered to fit 1 GiB). A size is enumerated in full while it
  costs at most about 4e8 position-operations (``4e8 / T`` candidates) and fits the cap; beyond
  that, its kept formulas are the most *promising* (the fewest errors of φ, F φ or G φ or of a
  negation of one) and every larger size is built from the most promising formulas of each
  smaller size only: ``beam`` kept per size, pairs taken best-first in rounds of growing
  prefixes. The answer is then the smallest found, maybe not the smallest there is, and
  ``complete`` is false. ``beam=0``: plain enumeration, which stops at the cap (the size that
  did not fit keeps its most promising formulas; notes say where) or the deadline.
* **Boolean combinations** (Scarlet, Bolt). When sizes stop being enumerated in full (and again
  at the end if nothing was found), conjunctions and disjunctions of 2 or 3 kept formulas are
  tried as a set cover of the traces: each part keeps the union of the traces it gets wrong
  within the bound; from each of the 64 parts that cover most (and the 64 that cover most per
  node), the smallest part that finishes the cover, or the 4 that cover most and then the
  smallest that finishes. The smallest combination found (within ``max_size``) is the answer
  unless the beam then finds a smaller formula. A full enumeration needs no such step: it holds
  every formula of size <= ``max_size`` up to its truth vector. ``seeds`` (the pattern search's
  formulas, when :func:`nwnlib.ltl.learn.learn` calls it) join the kept formulas as parts of
  these combinations, tried after each full size up to 5 and at the end too: a chain of 11
  nodes, beyond the sizes enumerated, may be the part that finishes a cover (``F(a & F(b &
  F(c & F d))) | X X e``). A combination found so, while the sizes are still enumerated in
  full, ends the search where they stop (no smaller single formula up to the last full size;
  the beam is not run for a smaller one: ``complete`` false).
* **Long inputs** (over 4096 positions): the search runs on a sample of the traces (every k-th
  of each label) and each formula it accepts is checked on all of them; after 8 failures it
  starts again with the misclassified traces added (as many again as the sample, at most).
  With a full enumeration, the first formula that holds up is the smallest on all traces too
  (any formula within the bound on all traces is within it on the sample).

Cost: size s costs O((|C(s-1)| + sum_i |C(i)| |C(s-1-i)|) T) bit operations, |C(s)| the
distinct truth vectors of size s (about 6 times more per size over 3 propositions): sizes up to
6 or 7 are enumerated in full on a few thousand positions in about a second. Deterministic: no
randomness, a fixed order. ``deadline`` (an absolute ``time.perf_counter()``) is checked at
every batch (a few milliseconds of work).

>>> traces = [[{"c"}, {"c"}, {"a"}, {"b"}], [{"a"}, {"b"}, {"c"}], [{"b"}, {"a"}, {"b"}],
...           [{"a"}, {"c"}, {"b"}], [{"b"}, {"a"}], [{"c"}, {"b"}]]
>>> r = enumerate_learn(traces, [0, 0, 0, 1, 1, 1])
>>> str(r.formula), r.size, r.errors, r.complete
('F(a & X b)', 5, 0, True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from ..base.order import natural_key
from .cover import allowed_errors
from .patterns import size
from .semantics import check_trace
from .syntax import (
    FALSE,
    TRUE,
    Always,
    And,
    Const,
    Eventually,
    Formula,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Prop,
    Release,
    Until,
    WeakNext,
)

__all__ = ["EnumResult", "enumerate_learn"]

_PROP, _TRUE, _FALSE, _NOT, _X, _N, _F, _G, _AND, _OR, _IMP, _U, _R = range(13)
_UNARY = (_NOT, _X, _N, _F, _G)
_BINARY = (_AND, _OR, _IMP, _U, _R)
_NODE = {_NOT: Not, _X: Next, _N: WeakNext, _F: Eventually, _G: Always, _AND: And, _OR: Or,
         _IMP: Implies, _U: Until, _R: Release}
_SKIP = {_NOT: {_NOT, _TRUE, _FALSE}, _X: {_FALSE}, _N: {_TRUE}, _F: {_F, _U, _TRUE, _FALSE},
         _G: {_G, _R, _TRUE, _FALSE}}       # unary op -> child ops not worth building on
_BLOCK = 1 << 21                            # elements (positions x candidates) per batch
_MAX_BYTES = 1 << 30                        # memory for kept truth vectors
_SAMPLE = 4096                              # positions learned on before verifying on all
_WORK = 4e8                                 # candidates x positions a size may cost in full
_SEEDED = 5                                 # sizes after which seeds are combined at once
_ONES = np.uint64(2**64 - 1)
_K1, _K2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


@dataclass(frozen=True)
class EnumResult:
    """What :func:`enumerate_learn` returns: the formula (None only without traces), its size
    and training errors, whether the search was complete (not cut by the deadline, the candidate
    cap or the beam), the distinct formulas kept, the seconds taken, and notes."""

    formula: Formula | None
    size: int
    errors: int
    complete: bool
    candidates: int
    seconds: float
    notes: tuple[str, ...] = ()


def _hash_rows(p: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each row of bytes (a splitmix64-style mix of each 8-byte word, keyed by
    its place, summed): (m, W) uint8 -> (m,) uint64."""
    w = -(-p.shape[1] // 8) * 8
    if w != p.shape[1]:
        p = np.concatenate([p, np.zeros((len(p), w - p.shape[1]), np.uint8)], axis=1)
    z = np.ascontiguousarray(p).view(np.uint64)                                       # (m, W/8)
    z = z ^ ((np.arange(1, z.shape[1] + 1, dtype=np.uint64) * _K2) ^ _K1)
    z = (z ^ (z >> np.uint64(31))) * _K1
    z = (z ^ (z >> np.uint64(29))) * _K2
    return (z ^ (z >> np.uint64(32))).sum(axis=1, dtype=np.uint64)


class _Runs:
    """The traces on one position axis: letters, trace ends, verdict positions, labels."""

    def __init__(self, traces: list, props: list[str], y: np.ndarray):
        lengths = np.array([len(t) for t in traces], dtype=np.int64)        # (N,)
        self.n, self.t = len(traces), int(lengths.sum())
        self.starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)  # (N,)
        self.lengths = lengths
        self.ix = np.int16 if self.t < 2**15 - 1 else np.int32   # position indices
        self.end = np.repeat(self.starts + lengths - 1, lengths).astype(self.ix)      # (T,)
        self.pos = np.arange(self.t, dtype=self.ix)                                   # (T,)
        self.last = self.pos == self.end                                              # (T,)
        flat = [w for t in traces for w in t]
        self.letters = [np.fromiter((p in w for w in flat), bool, self.t) for p in props]  # (T,)
        self.w = -(-self.t // 8)
        self.wp = -(-self.w // 8) * 8                 # bytes per packed vector, 8-aligned
        self.mask = self.pack(np.ones((1, self.t), bool))[0]                          # (Wp,)
        self.byte, self.shift = self.starts >> 3, (7 - (self.starts & 7)).astype(np.uint8)
        self.sign = np.where(y == 1, 1.0, -1.0).astype(np.float32)                    # (N,)
        self.n0 = int((y == 0).sum())
        self.y, self.props = y, props
        self.spans()

    def pack(self, u: np.ndarray) -> np.ndarray:
        out = np.zeros((len(u), self.wp), np.uint8)                                   # (m, Wp)
        out[:, :self.w] = np.packbits(u, axis=1)
        return out

    def unpack(self, p: np.ndarray) -> np.ndarray:
        return np.unpackbits(p, axis=1, count=self.t).view(bool)                      # (m, T)


    def verdicts(self, p: np.ndarray) -> np.ndarray:
        return (p[:, self.byte] >> self.shift) & 1                                    # (m, N)

    def errors(self, v: np.ndarray) -> np.ndarray:
        return np.rint(self.n0 + v.astype(np.float32) @ self.sign).astype(np.int64)   # (m,)

    def nxt(self, u: np.ndarray) -> np.ndarray:
        """First position >= i where the row holds (T when none): (m, T) int16 or int32."""
        idx = np.where(u, self.pos, self.ix(self.t))                                  # (m, T)
        return np.minimum.accumulate(idx[:, ::-1], axis=1)[:, ::-1]

    def unary(self, op: int, u: np.ndarray) -> np.ndarray:
        if op in (_X, _N):
            out = np.empty_like(u)                                                    # (m, T)
            out[:, :-1] = u[:, 1:]
            out[:, self.last] = op == _N
            return out
        if op == _F:
            return self.nxt(u) <= self.end
        return self.nxt(~u) > self.end                                                # G

    def left(self, op: int, u: np.ndarray) -> np.ndarray:
        """The left operand's part of ``U`` / ``R``: nxt(¬φ) / nxt(φ)."""
        return self.nxt(u if op == _R else ~u)                                       # (m, T)

    def right(self, op: int, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The right operand's part: nxt(ψ) and nxt(ψ) <= end (U); nxt(¬ψ) and > end (R)."""
        n = self.nxt(~u if op == _R else u)                                          # (m, T)
        return n, (n > self.end if op == _R else n <= self.end)

    @staticmethod
    def join(op: int, na: np.ndarray, nb: np.ndarray, okb: np.ndarray) -> np.ndarray:
        """``φ U ψ`` / ``φ R ψ`` from the parts (broadcasting: rows of φ against rows of ψ)."""
        return okb | (na < nb) if op == _R else okb & (nb <= na)

    def bits(self, op: int, pa: np.ndarray, pb: np.ndarray | None = None) -> np.ndarray:
        """``! & | -> <->`` on packed rows (broadcasting)."""
        if op == _NOT:
            return ~pa & self.mask
        if op == _AND:
            return pa & pb
        if op == _OR:
            return pa | pb
        return (~pa | pb if op == _IMP else ~(pa ^ pb)) & self.mask               # IMP, IFF

    def spans(self) -> None:
        """Each trace's first and last 64-bit word of a packed vector, with its bits in them."""
        first, last = self.starts, self.starts + self.lengths - 1                    # (N,)
        self.lo, self.hi = first // 64, last // 64                                   # (N,)
        q = np.arange(64)
        bit = np.uint64(1) << (8 * (q // 8) + 7 - q % 8).astype(np.uint64)           # (64,)
        lo_in = (q >= (first % 64)[:, None]) & ((self.hi > self.lo)[:, None] | (q <= (last % 64)[:, None]))
        hi_in = (q <= (last % 64)[:, None]) & (self.hi > self.lo)[:, None]           # (N, 64)
        self.lo_mask = (lo_in * bit).sum(axis=1, dtype=np.uint64)                   # (N,)
        self.hi_mask = (hi_in * bit).sum(axis=1, dtype=np.uint64)
        self.mid = np.maximum(self.hi, self.lo + 1)                                  # (N,)

    def promise(self, p: np.ndarray) -> np.ndarray:
        """The fewest errors of φ, F φ, G φ or a negation of one (a ranking for the beam)."""
        z = p.view(np.uint64)                                                        # (m, Wp/8)
        c = np.zeros((len(p), z.shape[1] + 1), np.int32)                             # (m, Wp/8+1)
        np.cumsum(np.bitwise_count(z), axis=1, out=c[:, 1:])
        cnt = (np.bitwise_count(z[:, self.lo] & self.lo_mask) + np.bitwise_count(z[:, self.hi] & self.hi_mask)
               + c[:, self.mid] - c[:, self.lo + 1])                                 # (m, N)
        e = np.stack([self.errors(self.verdicts(p)), self.errors(cnt > 0),
                      self.errors(cnt == self.lengths)])                             # (3, m)
        return np.minimum(e, self.n - e).min(axis=0)                                 # (m,)


class _Search:
    def __init__(self, runs: _Runs, bound: int, deadline: float, cap: int, beam: int,
                 max_size: int, props: list[str], verify=None, seeds: Sequence[Formula] = ()):
        self.r, self.bound, self.deadline, self.beam = runs, bound, deadline, beam
        self.seeds = [f for f in seeds if size(f) <= max_size - 2]   # parts of combinations
        self.seed_rows: np.ndarray | None = None     # their truth vectors, at the first combine
        self.cap, self.max_size, self.props = cap, max_size, props
        self.verify = verify            # formula -> the traces of the whole set it misclassifies
        self.fails, self.cex, self.restart = 0, set(), False
        self.rows = np.zeros((0, runs.wp), np.uint8)   # kept truth vectors, by size   (K, Wp)
        self.op: list[int] = []
        self.kid: list[tuple[int, int]] = []
        self.sizes: list[int] = []
        self.levels: dict[int, tuple[int, int]] = {}    # size -> kept id range
        self.seen: set[int] = set()
        self.found: tuple | None = None                 # (size, op, left, right)
        self.combo: tuple | None = None                 # (size, op, parts)
        self.best: tuple | None = None                  # (errors, size, op, left, right)
        self.cut = self.late_cut = self.truncated = False
        self.checked = 0
        self.notes: list[str] = []

    def late(self) -> bool:
        if time.perf_counter() > self.deadline:
            self.late_cut = True
        return self.late_cut

    # -- candidates of the current size --------------------------------------------------
    def start(self, s: int, capacity: int) -> None:
        self.buf: list[list] = []       # [rows, hashes, promise or None, order, op, left, right]
        self.buf_n, self.capacity, self.order = 0, capacity, 0
        self.keep = s < self.max_size   # the last size is only checked, never kept

    def offer(self, s: int, p: np.ndarray, op: int, left: np.ndarray, right: np.ndarray) -> bool:
        """Score a batch of size-s candidates (packed rows p); keep the new ones. True: found."""
        if not len(p):
            return False
        h = _hash_rows(p)                                                             # (m,)
        _, first = np.unique(h, return_index=True)
        first.sort()
        seen = self.seen
        idx = first[np.fromiter((k not in seen for k in h[first].tolist()), bool, len(first))]
        if not len(idx):
            return False
        self.checked += len(idx)
        p, left, right = p[idx], left[idx], right[idx]
        err = self.r.errors(self.r.verdicts(p))                                       # (k,)
        i = int(np.argmin(err))
        if self.best is None or err[i] < self.best[0]:
            self.best = (int(err[i]), s, op, int(left[i]), int(right[i]))
        for k in np.flatnonzero(err <= self.bound).tolist():
            if self.accept(op, int(left[k]), int(right[k])):
                self.found = (s, op, int(left[k]), int(right[k]))
                return True
            if self.restart:
                return True
        if not self.keep:
            return False
        hs = h[idx]
        self.seen.update(hs.tolist())
        self.buf.append([p, hs, None, np.arange(self.order, self.order + len(idx)),
                         np.full(len(idx), op), left, right])
        self.order += len(idx)
        self.buf_n += len(idx)
        if self.buf_n > self.capacity + max(256, self.capacity // 8):
            self.compact()
        return False

    def accept(self, op: int, left, right) -> bool:
        """Whether a candidate within the bound here is within it on every trace (when these
        are a sample); 8 failures ask for a restart on a larger sample."""
        if self.verify is None:
            return True
        wrong = self.verify(self.formula(op, left, right, self.props))
        if len(wrong) <= self.bound:
            return True
        self.fails += 1
        self.cex.update(wrong.tolist())
        self.restart = self.fails >= 8
        return False

    def compact(self) -> None:
        """Keep the ``capacity`` most promising candidates of the size (ties: the first)."""
        for part in self.buf:
            if part[2] is None:       # (past the deadline the order no longer matters)
                part[2] = np.concatenate([np.zeros(len(part[0][k:k + 4096]), np.int64)
                                          if self.late() else self.r.promise(part[0][k:k + 4096])
                                          for k in range(0, len(part[0]), 4096)])
        cols = [np.concatenate(c) for c in zip(*self.buf, strict=True)]
        keep = np.lexsort((cols[3], cols[2]))[:self.capacity]
        if len(keep) < self.buf_n:
            self.truncated = True
            self.seen.difference_update(np.delete(cols[1], keep).tolist())
        self.buf = [[c[keep] for c in cols]]          # sorted: the most promising first
        self.buf_n = len(keep)

    def finish(self, s: int) -> None:
        """Store the size-s candidates kept, the most promising first."""
        lo = len(self.sizes)
        if self.buf:
            self.compact()
            p, _, _, _, op, left, right = self.buf[0]
            self.rows = np.concatenate([self.rows, p])
            self.op += op.tolist()
            self.kid += list(zip(left.tolist(), right.tolist(), strict=True))
            self.sizes += [s] * len(p)
        self.levels[s] = (lo, len(self.sizes))
        self.buf = []

    # -- generation ----------------------------------------------------------------------
    def ids(self, s: int, lo: float = 0, hi: float = math.inf) -> np.ndarray:
        a, b = self.levels.get(s, (0, 0))
        return np.arange(a + int(min(lo, b - a)), a + int(min(hi, b - a)))

    def size1(self) -> None:
        self.start(1, self.cap)
        r = self.r
        u = np.array(r.letters + [np.ones(r.t, bool), np.zeros(r.t, bool)]).reshape(-1, r.t)
        ops = [_PROP] * len(r.letters) + [_TRUE, _FALSE]
        for k, o in enumerate(ops):
            if self.offer(1, r.pack(u[k:k + 1]), o, np.array([k]), np.array([-1])):
                return
        self.finish(1)

    def unary(self, s: int, lo: float, hi: float) -> bool:
        r, child = self.r, self.ids(s - 1, lo, hi)
        ops = np.array(self.op, dtype=np.int64)
        step = max(1, _BLOCK // max(r.t, 1))
        for op in _UNARY:
            ids = child[~np.isin(ops[child], list(_SKIP[op]))] if len(child) else child
            for k in range(0, len(ids), step):
                if self.late():
                    return True
                c = ids[k:k + step]
                if op == _NOT:
                    p = r.bits(_NOT, self.rows[c])
                else:
                    p = r.pack(r.unary(op, r.unpack(self.rows[c])))
                if self.offer(s, p, op, c, np.full(len(c), -1)):
                    return True
        return False

    def binary(self, s: int, before: float, budget: float) -> bool:
        """Pairs of sizes (i, s-1-i): the prefixes (most promising) of each side that fit
        ``budget`` pairs, less those that fit ``before`` (done in an earlier round)."""
        ops = np.array(self.op, dtype=np.int64)
        for op in _BINARY:
            for i in range(1, s - 1):
                j = s - 1 - i
                if op in (_AND, _OR) and i > j:
                    continue
                a, b = self.ids(i), self.ids(j)
                a, b = a[ops[a] < _TRUE] if i == 1 else a, b[ops[b] < _TRUE] if j == 1 else b
                pa, pb = _prefix(len(a), len(b), before)
                ca, cb = _prefix(len(a), len(b), budget)
                ca, cb = max(ca, pa), max(cb, pb)
                if self.pairs(s, op, a[pa:ca], b[:cb], i == j) or \
                        self.pairs(s, op, a[:pa], b[pb:cb], i == j):
                    return True
        return False

    def pairs(self, s: int, op: int, a: np.ndarray, b: np.ndarray, same: bool) -> bool:
        r = self.r
        if not len(a) or not len(b):
            return False
        per = max(1, _BLOCK // max(r.t, 1)) if op in (_U, _R) else max(1, 8 * _BLOCK // r.wp)
        mb = min(len(b), max(1, int(math.sqrt(per) * 4)))
        ma = max(1, per // mb)
        for bj in range(0, len(b), mb):
            bb = b[bj:bj + mb]
            if op in (_U, _R):
                nb, okb = r.right(op, r.unpack(self.rows[bb]))                       # (mb, T)
            else:
                pb = self.rows[bb][None]                                              # (1, mb, Wp)
            for ai in range(0, len(a), ma):
                if self.late():
                    return True
                aa = a[ai:ai + ma]
                la, rb = np.repeat(aa, len(bb)), np.tile(bb, len(aa))                 # (ma*mb,)
                keep = (la < rb if op in (_AND, _OR) else la != rb) if same else None
                if op in (_U, _R):
                    na = r.left(op, r.unpack(self.rows[aa]))[:, None]                 # (ma, 1, T)
                    u = r.join(op, na, nb[None], okb[None]).reshape(-1, r.t)          # (ma*mb, T)
                    if keep is not None:
                        u, la, rb = u[keep], la[keep], rb[keep]
                    p = r.pack(u)
                else:
                    p = r.bits(op, self.rows[aa][:, None], pb).reshape(-1, r.wp)      # (ma*mb, Wp)
                    if keep is not None:
                        p, la, rb = p[keep], la[keep], rb[keep]
                if self.offer(s, p, op, la, rb):
                    return True
        return False

    def work(self, s: int) -> tuple[float, int]:
        """Candidates of a full size s, and the number of binary (i, j, op) combinations."""
        n = {k: hi - lo for k, (lo, hi) in self.levels.items()}
        total, combos = 5.0 * n.get(s - 1, 0), 0
        for i in range(1, s - 1):
            k = 3 + 2 * (i <= s - 1 - i)
            total, combos = total + k * n.get(i, 0) * n.get(s - 1 - i, 0), combos + k
        return total, combos

    def run(self) -> None:
        self.size1()
        s, tried, budget = 1, False, max(1000, int(_WORK // max(self.r.t, 1)))
        while self.found is None and s < self.max_size and not self.late() and not self.restart:
            s += 1
            room = self.cap - len(self.sizes)
            if room <= 0 or (self.truncated and not self.beam):
                self.notes.append(f"the candidate cap ({self.cap} formulas kept) was reached at "
                                  f"size {s - 1}: larger formulas were not generated")
                self.cut = True
                break
            total, combos = self.work(s)
            if not self.truncated and total > budget and self.beam and self.combo is not None:
                self.notes.append(f"size {s} would cost over {budget} candidates: the Boolean "
                                  "combination found stands (no smaller formula up to size "
                                  f"{s - 1})")
                self.cut = True
                break
            if not self.truncated and total > budget and self.beam:
                self.truncated = True
                self.notes.append(f"size {s} would cost over {budget} candidates: sizes >= {s} "
                                  "are built from the most promising formulas of each size "
                                  f"(beam {self.beam}, {budget} candidates per size)")
                tried = True
                self.combine()          # Boolean combinations of the full sizes first
                if s > self.max_size:
                    break
            if self.truncated:         # rounds of growing prefixes: the most promising first
                rounds = [budget / 64, budget / 16, budget / 4, budget]
                capacity = min(room, self.beam)
            else:                      # one full round; leave room for a beam
                rounds = [math.inf]
                capacity = max(1, room - min(room // 2, self.beam * (self.max_size - s)))
            was = self.truncated
            self.start(s, capacity)
            prev_u = prev_p = 0.0
            cut = False
            for b in rounds:
                hi_u, per = b / 10, b / (2 * max(combos, 1))
                if self.unary(s, prev_u, hi_u) or self.binary(s, prev_p, per):
                    cut = True
                    break
                prev_u, prev_p = hi_u, per
            if cut:
                break
            self.finish(s)
            if self.truncated and not was:
                self.notes.append(f"size {s} did not fit the candidate cap ({self.cap}): its "
                                  "most promising formulas were kept")
            if self.truncated and not tried:
                tried = True
                self.combine()
            elif self.seeds and not self.truncated and s <= _SEEDED:
                self.combine()          # the seeds with the small formulas, early
        if self.found is None and (self.truncated or self.seeds) and not self.late() \
                and not self.restart:
            self.combine()
        if self.truncated or self.late_cut:
            self.cut = True
        if self.late_cut:
            self.notes.append("the deadline cut the search")

    # -- Boolean combinations (set cover) -------------------------------------------------
    def combine(self) -> None:
        """Conjunctions / disjunctions of 2 or 3 kept formulas within the error bound (a greedy
        set cover with an exact last step); the smallest found becomes ``combo`` and lowers
        ``max_size`` below its size."""
        r = self.r
        if self.late() or len(self.sizes) + len(self.seeds) < 2:
            return
        rows = self.rows                  # the kept formulas, then the seeds (here K, K+1, ...)
        if self.seeds:
            if self.seed_rows is None:
                self.seed_rows = np.concatenate([_packed(f, r) for f in self.seeds])  # (S, Wp)
            rows = np.concatenate([rows, self.seed_rows])                            # (K+S, Wp)
        v = r.verdicts(rows).astype(bool)                                             # (K+S, N)
        sizes = np.array(self.sizes + [size(f) for f in self.seeds], dtype=np.int64)
        found: list[tuple[int, int, list[int]]] = []
        for op in (_AND, _OR):
            # AND: a part's "bad" traces are the label-0 ones it rejects (in the union: at most
            # the bound), its "gain" the label-1 ones it rejects (in the union: all but the
            # bound, less the bad ones); OR: the same with truth values and labels swapped.
            if op == _AND:
                bad, gain = ~v[:, r.y == 0], ~v[:, r.y == 1]                          # (K, N0), (K, N1)
            else:
                bad, gain = v[:, r.y == 1], v[:, r.y == 0]
            need = gain.shape[1]
            bad, gain = np.packbits(bad, axis=1), np.packbits(gain, axis=1)
            ok = np.flatnonzero((np.bitwise_count(bad).sum(axis=1) <= self.bound)
                                & (sizes <= self.max_size - 2))
            if len(ok) < 2:
                continue
            _, first = np.unique(_hash_rows(np.packbits(v[ok], axis=1)), return_index=True)
            ok = ok[np.sort(first)]                # one per verdict vector, the smallest first
            bo, go, so = bad[ok], gain[ok], sizes[ok]                 # (k, ·)
            g0 = np.bitwise_count(go).sum(axis=1)                                     # (k,)
            starts = list(dict.fromkeys(np.lexsort((so, -g0))[:64].tolist()
                                        + np.lexsort((so, -g0 / (so + 1)))[:64].tolist()))
            for a in starts:
                if self.late():
                    return
                ub, ug = bo | bo[a], go | go[a]                                       # (k, ·)
                nb, ng = np.bitwise_count(ub).sum(axis=1), np.bitwise_count(ug).sum(axis=1)
                tot = so[a] + so + 1                                                  # (k,)
                fit = (nb <= self.bound) & (tot <= self.max_size)
                done = np.flatnonzero(fit & (nb + need - ng <= self.bound))
                if len(done):
                    b = done[np.argmin(tot[done])]
                    found.append((int(tot[b]), op, [int(ok[a]), int(ok[b])]))
                for b in np.flatnonzero(fit)[np.lexsort((tot[fit], -ng[fit]))[:4]]:
                    nb3 = np.bitwise_count(ub[b] | bo).sum(axis=1)
                    ng3 = np.bitwise_count(ug[b] | go).sum(axis=1)
                    tot3 = tot[b] + so + 1
                    done = np.flatnonzero((nb3 <= self.bound) & (tot3 <= self.max_size)
                                          & (nb3 + need - ng3 <= self.bound))
                    if len(done):
                        c = done[np.argmin(tot3[done])]
                        found.append((int(tot3[c]), op, [int(ok[a]), int(ok[b]), int(ok[c])]))
        k = len(self.sizes)           # seeds by -1 - j: kept ids grow past K later
        found = [(t, op, [i if i < k else k - 1 - i for i in parts]) for t, op, parts in found]
        for best in sorted(found, key=lambda f: f[0]):     # the first of the smallest
            if self.combo is not None and best[0] >= self.combo[0] or self.restart:
                break
            if self.accept(best[1], best[2], None):
                self.combo = best
                self.max_size = best[0] - 1

    # -- formulas --------------------------------------------------------------------------
    def formula(self, op: int, left, right, props: list[str]) -> Formula:
        def build(i: int) -> Formula:
            if i < 0:                             # seed -1 - j (only in Boolean combinations)
                return self.seeds[-1 - i]
            return self.formula(self.op[i], *self.kid[i], props)

        if op == _PROP:
            return Prop(props[left])
        if op in (_TRUE, _FALSE):
            return TRUE if op == _TRUE else FALSE
        if isinstance(left, list):                # a Boolean combination of kept formulas
            f = build(left[0])
            for k in left[1:]:
                f = _NODE[op](f, build(k))
            return f
        if op in _UNARY:
            return _NODE[op](build(left))
        return _NODE[op](build(left), build(right))


def _prefix(na: int, nb: int, budget: float) -> tuple[int, int]:
    """How many of each side to pair (the most promising first) within ``budget`` pairs."""
    if na * nb <= budget:
        return na, nb
    q = math.isqrt(int(budget))
    if min(na, nb) >= q:
        return q, q
    return (na, int(budget) // max(na, 1)) if na < nb else (int(budget) // max(nb, 1), nb)


def enumerate_learn(traces: Sequence[Sequence[Collection[str]]], labels: Sequence[int], *,
                    max_size: int = 9, max_error: float = 0.0, deadline: float | None = None,
                    max_candidates: int = 200_000, props: Sequence[str] | None = None,
                    beam: int = 2000, seeds: Sequence[Formula] = ()) -> EnumResult:
    """The smallest LTLf formula that label-0 traces satisfy and label-1 traces violate, up to
    ``floor(max_error * n)`` errors, by enumeration by size (see the module docstring); if none
    is found within ``max_size``, the deadline and the caps, the fewest-errors formula seen.

    ``max_candidates``: at most this many distinct formulas are kept (T/8 bytes each, T the
    total positions), then ``beam`` per size (0: no larger formulas once the cap is reached).
    ``deadline``: an absolute ``time.perf_counter()``, checked in every loop. ``props``: the
    propositions to build from (default: those the traces show). ``errors`` in the result is
    counted on all traces, from the formula's own truth vector; ``candidates`` is the number
    of distinct formulas kept. ``seeds``: formulas found elsewhere (the pattern search's), which
    the Boolean combinations may use as parts beside the enumerated ones.

    >>> r = enumerate_learn([[{"a"}, {"b"}], [{"b"}, {"b"}], [{"b"}, {"a"}], [{"a"}]], [0, 0, 1, 1])
    >>> str(r.formula), r.errors
    ('X b', 0)
    """
    t0 = time.perf_counter()
    letters = [check_trace(t) for t in traces]
    y = np.asarray(labels, dtype=np.int64).reshape(-1)
    if len(y) != len(letters):
        raise ValueError(f"{len(letters)} traces but {len(y)} labels")
    if not set(np.unique(y).tolist()) <= {0, 1}:
        raise ValueError("labels must be 0 (normal: must hold) or 1 (spurious: must not)")
    if max_size < 1 or max_candidates < 1 or beam < 0 or not 0 <= max_error < 1:
        raise ValueError("need max_size >= 1, max_candidates >= 1, beam >= 0, 0 <= max_error < 1")
    if not letters:
        return EnumResult(None, 0, 0, True, 0, time.perf_counter() - t0, ("no traces",))
    if props is None:
        props = sorted(set().union(*(w for t in letters for w in t)), key=natural_key)
    props = list(props)
    full = _Runs(letters, props, y)
    bound = allowed_errors(max_error, len(y))

    def verify(f: Formula) -> np.ndarray:
        return np.flatnonzero(full.verdicts(_packed(f, full))[0] != (y == 0))

    # long inputs: learn on a sample of about _SAMPLE positions, verify on all, and restart
    # with the misclassified traces added until a formula holds up (or all traces are in)
    step = -(-full.t // _SAMPLE)
    sub = np.sort(np.concatenate([np.flatnonzero(y == 0)[::step], np.flatnonzero(y == 1)[::step]]))
    notes, rounds = [], 0
    while True:
        rounds += 1
        whole = len(sub) == len(y)
        runs = full if whole else _Runs([letters[i] for i in sub], props, y[sub])
        cap = min(max_candidates, max(1, _MAX_BYTES // runs.wp))
        search = _Search(runs, bound, math.inf if deadline is None else deadline, cap, beam,
                         max_size, props, None if whole else verify, seeds)
        search.run()
        if not search.restart or search.late_cut:
            break
        new = np.array(sorted(search.cex - set(sub.tolist())), dtype=np.int64)
        if not len(new):      # (none: each failure has a wrong trace outside the sample)
            break
        new = new[np.unique(np.linspace(0, len(new) - 1, min(len(new), len(sub))).astype(int))]
        sub = np.sort(np.concatenate([sub, new]))
    if cap < max_candidates:
        notes.append(f"candidate cap lowered to {cap} to fit 1 GiB")
    if not whole or rounds > 1:
        notes.append(f"learned on {len(sub)} of the {len(y)} traces (a sample grown {rounds - 1} "
                     "times by misclassified traces), verified on all")
    notes += search.notes + [f"{search.checked} distinct candidates checked, "
                             f"{len(search.sizes)} kept"]
    if search.found is not None:
        f = search.formula(*search.found[1:], props)
    elif search.combo is not None:
        f = search.formula(search.combo[1], search.combo[2], None, props)
        notes.append(f"a {'conjunction' if search.combo[1] == _AND else 'disjunction'} of "
                     f"{len(search.combo[2])} enumerated formulas (Boolean set cover)")
    else:
        f = search.formula(*search.best[2:], props)
        notes.append(f"no formula of size <= {max_size} within {bound} errors found: the "
                     "fewest-errors formula seen" + ("" if whole else " (on the sample)"))
    err = len(verify(f))                      # on every trace, from its own truth vector
    return EnumResult(f, size(f), err, not search.cut, len(search.sizes),
                      time.perf_counter() - t0, tuple(notes))


def _packed(f: Formula, r: _Runs) -> np.ndarray:
    """The formula's truth vector on ``r`` with the enumeration's kernels: (1, Wp) packed."""
    if isinstance(f, Const):
        return (r.mask if f.value else np.zeros_like(r.mask))[None].copy()
    if isinstance(f, Prop):
        if f.name not in r.props:
            return np.zeros((1, r.wp), np.uint8)
        return r.pack(r.letters[r.props.index(f.name)][None])
    op = next(k for k, v in _NODE.items() if type(f) is v) if not isinstance(f, Iff) else -1
    if op in (_X, _N, _F, _G):
        return r.pack(r.unary(op, r.unpack(_packed(f.arg, r))))
    if op == _NOT:
        return r.bits(_NOT, _packed(f.arg, r))
    pa, pb = _packed(f.left, r), _packed(f.right, r)
    if op in (_U, _R):
        nb, okb = r.right(op, r.unpack(pb))
        return r.pack(r.join(op, r.left(op, r.unpack(pa)), nb, okb))
    return r.bits(op, pa, pb)
