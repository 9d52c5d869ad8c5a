"""The learner's search (:mod:`nwnlib.ltl.learn`): the pool of patterns with support (step 1),
two-pattern clauses, and the most specific formula (step 3).

A :class:`Search` holds the fitted runs split by label (as :class:`~nwnlib.ltl.patterns.Traces`),
the error budget E and the clock; each phase of the search gets a share of the time left and
stops when it is over (the search is then marked as cut). Candidates are
:class:`~nwnlib.ltl.cover.Item` s: a clause with its size and the bitsets of the normal runs it
rejects and the spurious runs it rejects.

>>> from nwnlib.ltl.patterns import Traces
>>> pos = Traces.of([[{"a"}, {"b"}], [{"a"}, {"c"}, {"b"}]], ("a", "b", "c"))
>>> neg = Traces.of([[{"b"}, {"a"}], [{"c"}, {"b"}]], ("a", "b", "c"))
>>> s = Search(pos, neg, LearnParams(), deadline=float("inf"), errors=0)
>>> [repr(it.clause[0]) for it in chains(s, atoms(s)) if it.negrej == 0b11]
['Chain(a, b)']
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..base.order import natural_key
from . import shapes  # noqa: F401  (registers the mission shapes after the first families)
from .cover import Item, bits, cost, flags, greedy
from .families import Chain, Guard, Never
from .patterns import FAMILIES, Pattern, Traces, atom_key, atoms_of

__all__ = ["LearnParams", "Search", "atoms", "chains", "clauses", "min_gain", "others", "specific"]


@dataclass(frozen=True)
class LearnParams:
    """The learner's options (``nwn mine`` flags and ``params.yaml`` section ``mine``)."""

    budget: float = 10.0        # seconds for the whole search (anytime: best so far at the end)
    max_size: int = 80          # syntax-tree nodes of the formula
    max_error: float = 0.0      # fraction of the fitted runs the formula may misclassify
    max_conj: int = 3           # propositions per atom
    max_chain: int = 12         # atoms per chain
    beam: int = 1600            # chains of single propositions kept per length (a quarter as
                                # many chains with conjunctions)
    strict: bool = False        # chains may also link by X F (an atom strictly after the last)
    until: bool = False         # ordered phases a U (b U c) of single propositions
    precedence: bool = True     # precedence !b U a of single propositions
    visits: bool = True         # repeated visits F(a & F(!a & F a)) of single propositions
    factors: bool = False       # factors F(a & X(b & X c)) of single propositions
    positions: bool = False     # positions from the start X X a, X X !a
    validation: float = 0.2     # share of the runs held out to choose (when none is given)
    prefer: str = "specific"    # the choice on a validation tie: "specific" or "smallest"
    seed: int = 0               # the validation split's seed

    def __post_init__(self) -> None:
        checks = [("budget", self.budget > 0, "> 0"), ("max_size", self.max_size >= 1, ">= 1"),
                  ("max_error", 0 <= self.max_error < 0.5, "in [0, 0.5)"),
                  ("max_conj", self.max_conj >= 1, ">= 1"), ("max_chain", self.max_chain >= 1, ">= 1"),
                  ("beam", self.beam >= 1, ">= 1"),
                  ("validation", 0 <= self.validation < 1, "in [0, 1)")]
        checks.append(("prefer", self.prefer in ("specific", "smallest"),
                       "'specific' or 'smallest'"))
        for name, ok, want in checks:
            if not ok:
                raise ValueError(f"{name}: expected {want}, got {getattr(self, name)!r}")


@dataclass
class Search:
    """The fitted runs split by label, the error budget E, the deadline and the current
    phase's end (:meth:`phase`, :meth:`late`)."""

    pos: Traces
    neg: Traces
    params: LearnParams
    deadline: float
    errors: int                                   # E
    timed_out: bool = False                       # some phase was cut by its time share
    notes: list[str] = field(default_factory=list)
    stop: float = math.inf                        # the current phase's end
    partial: list = field(default_factory=list)   # the clauses' parts (Items), seeds of the
                                                  # general search

    def phase(self, share: float) -> None:
        """Start a phase that may use ``share`` of the time left."""
        now = time.perf_counter()
        self.stop = min(self.deadline, now + share * max(0.0, self.deadline - now))

    def late(self) -> bool:
        """Whether the phase is over (the search is then marked as cut)."""
        if time.perf_counter() > self.stop:
            self.timed_out = True
            return True
        return False

    def item(self, p: Pattern) -> Item:
        """The pattern as a cover item: what it rejects among the normal and spurious runs."""
        return Item((p,), p.size, bits(~p.holds(self.pos)), bits(~p.holds(self.neg)))


def atoms(s: Search) -> list:
    """Atoms that hold somewhere in all but at most E normal runs, in a stable order."""
    out = []
    for a in sorted(atoms_of(s.pos.letters(), s.params.max_conj), key=atom_key):
        if int((~s.pos.any_per_trace(s.pos.holds_at(a))).sum()) <= s.errors:
            out.append(a)
    return out


#: positions scored at once by :func:`chains` (a block of chains times its steps and runs)
_BLOCK = 1 << 22


def chains(s: Search, pool: list) -> list[Item]:
    """Chains with support, breadth-first by length with a beam (step 1 of
    :mod:`nwnlib.ltl.learn`), over the atoms of ``pool``; with ``params.strict`` also the
    strict links ``X F``. A step is an atom index ``j < A`` (linked by ``F``) or ``A + j``
    (linked by ``X F``). Each length is scored for all chains of the level at once, in blocks
    of at most ``_BLOCK`` positions (bounded memory), and ranked by one ``np.lexsort``."""
    if not pool:
        return []
    P, N = s.pos, s.neg
    tp, tn = P.n_positions, N.n_positions
    n_atoms = len(pool)
    nxt_p = np.stack([P.next_occurrence(a) for a in pool])           # (A, Tp + 1)
    nxt_n = np.stack([N.next_occurrence(a) for a in pool])           # (A, Tn + 1)
    strict = s.params.strict
    if strict:   # X F a from position p: the next occurrence of a from p + 1
        nxt_p = np.concatenate([nxt_p, nxt_p[:, P.successor]])     # (2A, Tp + 1)
        nxt_n = np.concatenate([nxt_n, nxt_n[:, N.successor]])     # (2A, Tn + 1)
    n_steps = len(nxt_p)
    widths = np.array([len(pool[j % n_atoms]) for j in range(n_steps)])         # (S,)
    width, max_size, beam = s.params.max_conj, s.params.max_size, s.params.beam
    # sub[i, j]: an F-linked atom j after atom i is redundant (within it); X F links never are
    sub = np.zeros((n_atoms, n_steps), dtype=bool)
    sub[:, :n_atoms] = [[b <= a for b in pool] for a in pool]
    merge_ok = np.zeros((n_atoms, n_steps), dtype=bool)
    merge_ok[:, :n_atoms] = [[len(a | b) <= width for b in pool] for a in pool]
    first = np.arange(n_steps) < n_atoms                              # the first atom: no X
    n_starts, neg_len = N.starts, np.maximum(N.lengths, 1)
    n_pos, n_neg = len(P), len(N)
    found: dict[bytes, tuple] = {}    # what a chain rejects -> (size, steps, positions)
    # the level: its chains' steps (L, length), positions in P (L, |P|) and in N (L, |N|)
    idx = np.zeros((1, 0), dtype=np.int64)
    pp = P.starts.astype(np.int32)[None, :]
    nn = N.starts.astype(np.int32)[None, :]
    block = max(1, _BLOCK // max(1, n_steps * max(n_pos, n_neg, 1)))   # chains per block
    for length in range(s.params.max_chain):
        last = idx[:, -1] % n_atoms if length else None
        simple_chain = (widths[idx] == 1).all(axis=1)                  # (L,)
        parts = []   # per block: chain, step, rejected, progress, leaf
        for b0 in range(0, len(idx), block):
            if s.late():
                break
            rows = slice(b0, b0 + block)
            gp = nxt_p[:, pp[rows]]                                    # (S, c, |P|)
            fail = (gp == tp).sum(axis=2).T                            # (c, S)
            ok = fail <= s.errors
            ok &= ~sub[last[rows]] if length else first[None, :]
            ch, st = np.nonzero(ok)                                    # (k,) each
            if not len(ch):
                continue
            gn = nxt_n[st[:, None], nn[rows][ch]]                      # (k, |N|)
            rej = gn == tn                                             # (k, |N|)
            # ranked by spurious runs rejected less normal runs rejected (with max_error > 0)
            rejected = rej.sum(axis=1) - fail[ch, st]                  # (k,)
            progress = np.where(rej, 0.0, (gn - n_starts) / neg_len).sum(axis=1)   # (k,)
            # the atom holds where the last one matched, in every normal run: the chain is
            # kept as a pattern but grown only through the merged atom (smaller, rejects more),
            # so simultaneous atoms do not alternate forever
            if length:
                leaf = (gp[st, ch] == pp[rows][ch]).all(axis=1)
                leaf &= merge_ok[last[rows][ch], st]
            else:
                leaf = np.zeros(len(ch), dtype=bool)
            parts.append((b0 + ch, st, rejected, progress, leaf))
        if not parts:
            break
        ch, st, rejected, progress, leaf = (np.concatenate(x) for x in zip(*parts, strict=True))
        # by (-rejected, -progress, steps): the steps compared as (the parent chain's rank in
        # the order of the level's step tuples, the new step)
        rank = np.empty(len(idx), dtype=np.int64)                       # (L,)
        rank[np.lexsort(idx.T[::-1]) if length else np.arange(len(idx))] = np.arange(len(idx))
        order = np.lexsort((st, rank[ch], -progress, -rejected))
        steps = np.concatenate([idx[ch], st[:, None]], axis=1)          # (k, length + 1)
        # two beams: chains of single propositions (the common shape of a mission) and the rest
        simple = (simple_chain[ch] & (widths[st] == 1))[order]
        kept = np.concatenate([order[simple][:beam], order[~simple][:beam // 4]])
        k_steps, k_ch, k_st = steps[kept], ch[kept], st[kept]
        k_pp = nxt_p[k_st[:, None], pp[k_ch]]                          # (K, |P|)
        k_nn = nxt_n[k_st[:, None], nn[k_ch]]                          # (K, |N|)
        # nodes of F(a1 & F(a2 & ... F ak)): an F and 2w - 1 atom nodes per atom, an & between
        # consecutive ones, an X per strict link
        sizes = 2 * widths[k_steps].sum(axis=1) + length + (k_steps >= n_atoms).sum(axis=1)
        hit = np.flatnonzero((k_nn.max(axis=1, initial=0) == tn) & (sizes <= max_size))
        # a chain rejecting a spurious run becomes an item; of chains rejecting the same runs,
        # the first of the smallest stays (what cover.prune would keep, without building the rest)
        packed = np.concatenate([np.packbits(k_pp[hit] == tp, axis=1, bitorder="little"),
                                 np.packbits(k_nn[hit] == tn, axis=1, bitorder="little")], axis=1)
        if len(hit):
            rows, first, group = np.unique(packed, axis=0, return_index=True, return_inverse=True)
            group = group.reshape(-1)
            by = np.lexsort((np.arange(len(hit)), sizes[hit], group))   # group, size, order
            best = by[np.r_[True, group[by][1:] != group[by][:-1]]]     # (G,) per group
            for g in np.argsort(first, kind="stable").tolist():         # in order of appearance
                key, r = rows[g].tobytes(), int(hit[best[g]])
                if key in found and found[key][0] <= sizes[r]:
                    continue
                found[key] = (int(sizes[r]), k_steps[r], k_pp[r], k_nn[r])
        grow = ~leaf[kept]
        idx, pp, nn = k_steps[grow], k_pp[grow], k_nn[grow]
        if s.late() or not len(idx):
            break
    items = []
    for size_, row, gp, gn in found.values():
        row = row.tolist()
        chain = Chain(tuple(pool[i % n_atoms] for i in row),
                      tuple(i >= n_atoms for i in row) if strict else ())
        items.append(Item((chain,), size_, bits(gp == tp), bits(gn == tn)))
    return items


def searched(params: LearnParams) -> list:
    """The registered families (:data:`~nwnlib.ltl.patterns.FAMILIES`) whose candidates
    :func:`others` scores under ``params``: not grown by :func:`chains`, and switched on."""
    return [f for f in FAMILIES.values()
            if not f.grown and (f.option is None or getattr(params, f.option))]


def others(s: Search) -> list[Item]:
    """The candidates of every searched family (:func:`searched`: avoidances, guards,
    responses, and, as switched on, phases, precedences, repeated visits) that at most E normal
    runs violate and that reject some spurious run."""
    items = []
    for fam in searched(s.params):
        for p in fam.cls.candidates(s.pos, s.neg, s.params.max_conj, s.errors):
            if s.late():
                return items
            it = s.item(p)
            if it.negrej and it.posfail.bit_count() <= s.errors and it.size <= s.params.max_size:
                items.append(it)
    return items


#: the beam and the longest chain of the partial chains that alternatives are made of
ALT_BEAM, ALT_CHAIN = 200, 4


def clauses(s: Search, pool: list, units: list[Item]) -> list[Item]:
    """Two-pattern clauses ``p | q``: patterns holding on part of the normal runs (``F a``,
    ``G !a``, the units, and chains of up to ``ALT_CHAIN`` atoms: alternatives of sequences)
    whose union holds on all but E of them, rejecting the spurious runs both reject."""
    loose = replace(s, errors=len(s.pos))     # any support
    pats: list[Item] = []
    for a in sorted(atoms_of(s.pos.letters() | s.neg.letters(), min(2, s.params.max_conj)),
                    key=atom_key):
        for p in (Never(a), Chain((a,))):
            it = loose.item(p)
            if it.negrej and it.posfail != (1 << len(s.pos)) - 1:
                pats.append(it)
    pats += [u for u in units if u.posfail]
    # alternatives of sequences, F(a & F b) | F(c & F d): chains that hold on part of the
    # normal runs (at least one), from a smaller beam; the pairs below join them
    alt = replace(s, errors=len(s.pos) - 1,
                  params=replace(s.params, beam=ALT_BEAM, max_chain=min(ALT_CHAIN, s.params.max_chain)))
    pats += [it for it in chains(alt, atoms(alt)) if it.posfail and it.size > 2]
    # and every searched family's candidates that hold on part of the normal runs
    pats += [it for it in others(alt) if it.posfail]
    s.timed_out |= alt.timed_out
    pats.sort(key=lambda it: (-it.negrej.bit_count(), it.size))
    pats = pats[:300]
    s.partial = pats
    out = []
    for i, p in enumerate(pats):
        if s.late():
            break
        for q in pats[i + 1:]:
            nr = p.negrej & q.negrej
            pf = p.posfail & q.posfail
            if nr and pf.bit_count() <= s.errors:
                out.append(Item(p.clause + q.clause, p.size + q.size + 1, pf, nr))
    return out


#: with noisy labels, the share of the accepted normal runs that may violate a pattern the
#: most specific formula adds (they are taken for mislabelled runs)
TOLERANCE = 0.02


def min_gain(s: Search) -> int:
    """Errors a pattern must remove to join a formula beyond the error budget: 1 on exact
    labels; with a budget of E errors (noisy labels), a tenth of E (at least 2), so that a
    pattern fitting a few mislabelled runs does not."""
    return 1 if not s.errors else max(2, math.ceil(0.1 * s.errors))


def specific(s: Search, chosen: list[Item], items: list[Item]) -> list[Item]:
    """The smallest formula strengthened by what every normal run it accepts still satisfies
    (see the module docstring): more rejecting patterns, the maximal chains of single
    propositions, the non-vacuous guards, and ``G !p`` for the propositions no normal run
    shows. Chains implied by a longer chain are dropped."""
    n_neg, max_size = len(s.neg), s.params.max_size
    pf = 0
    for it in chosen:
        pf |= it.posfail
    extra = [it for it in items if (it.posfail & ~pf) == 0]
    out = greedy(extra, n_neg, -1, max_size, start=chosen, min_gain=min_gain(s))
    # with noisy labels, a pattern a few accepted normal runs violate still counts as one the
    # normal runs satisfy (those few are taken for mislabelled runs)
    tolerance = 0 if not s.errors else math.ceil(TOLERANCE * len(s.pos))
    adds = _simple_chains(s, pf, tolerance)
    props = s.pos.props
    kept = ~flags(pf, len(s.pos))                                      # (|P|,) runs accepted
    shows = {p: int((s.pos.any_per_trace(s.pos.holds_at(frozenset([p]))) & kept).sum())
             for p in props}
    for a in sorted((p for p in props if shows[p] > tolerance), key=natural_key):
        for b in props:
            if b != a:
                adds.append(s.item(Guard(frozenset([a]), b)))
    for p in props:
        if shows[p] <= tolerance:
            adds.append(s.item(Never(frozenset([p]))))
    for it in adds:
        if (it.posfail & ~pf).bit_count() > tolerance or cost(out + [it]) > max_size:
            continue
        if any(_implies(o.clause, it.clause) for o in out):
            continue
        longer = [o for o in out if _implies(it.clause, o.clause)]
        if isinstance(it.clause[0], Chain) and not longer:
            continue   # a chain only where it extends one of the formula's own
        out = [o for o in out if o not in longer] + [it]
    return out


def _implies(a: tuple[Pattern, ...], b: tuple[Pattern, ...]) -> bool:
    """A sufficient syntactic test that clause ``a`` implies clause ``b`` (units only)."""
    if len(a) != 1 or len(b) != 1:
        return a == b
    x, y = a[0], b[0]
    if x == y:
        return True
    if isinstance(x, Chain) and isinstance(y, Chain):
        if any(x.strict) or any(y.strict):
            return False   # the embedding test below is for F links only
        i = 0
        for atom in x.atoms:   # y embeds into x in order; one position may serve several atoms
            while i < len(y.atoms) and y.atoms[i] <= atom:
                i += 1
        return i == len(y.atoms)
    if isinstance(x, Never) and isinstance(y, Never):
        return x.atom <= y.atom
    return False


def _simple_chains(s: Search, pf: int, tolerance: int = 0, limit: int = 20_000) -> list[Item]:
    """The maximal chains of single propositions, each at most once, that at most ``tolerance``
    normal runs outside ``pf`` violate (depth-first, at most ``limit`` nodes)."""
    P = s.pos
    ok_pos = np.repeat(~flags(pf, len(P)), P.lengths)
    props = [p for p in P.props if (P.holds_at(frozenset([p])) & ok_pos).any()]
    nxt = {p: P.next_occurrence(frozenset([p])) for p in props}
    ok_rows = ~flags(pf, len(P))                                                 # (|P|,)
    out: list[Item] = []
    nodes = 0

    def go(chain: tuple[str, ...], pos: np.ndarray) -> None:
        nonlocal nodes
        nodes += 1
        grown = False
        for p in props:
            if p in chain or nodes > limit or s.late():
                continue
            nxt_pos = nxt[p][pos]
            if int((nxt_pos[ok_rows] == P.n_positions).sum()) > tolerance:
                continue
            if chain and np.array_equal(nxt_pos[ok_rows], pos[ok_rows]):
                continue   # at the same position everywhere: a conjunction, not an order
            grown = True
            go(chain + (p,), nxt_pos)
        if chain and not grown:
            out.append(s.item(Chain(tuple(frozenset([p]) for p in chain))))

    go((), P.starts)
    return out
