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

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .automaton import _natural_key
from .cover import Item, bits, cost, flags, greedy
from .patterns import Chain, Guard, Never, Pattern, Response, Traces, Until, atoms_of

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
    validation: float = 0.2     # share of the runs held out to choose (when none is given)
    seed: int = 0               # the validation split's seed

    def __post_init__(self) -> None:
        checks = [("budget", self.budget > 0, "> 0"), ("max_size", self.max_size >= 1, ">= 1"),
                  ("max_error", 0 <= self.max_error < 0.5, "in [0, 0.5)"),
                  ("max_conj", self.max_conj >= 1, ">= 1"), ("max_chain", self.max_chain >= 1, ">= 1"),
                  ("beam", self.beam >= 1, ">= 1"),
                  ("validation", 0 <= self.validation < 1, "in [0, 1)")]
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
    letters = set(np.unique(s.pos.codes).tolist())
    props = s.pos.props
    sets = [frozenset(p for i, p in enumerate(props) if c >> i & 1) for c in letters]
    out = []
    for a in sorted(atoms_of(sets, s.params.max_conj), key=_atom_order):
        if int((~s.pos.any_per_trace(s.pos.holds_at(a))).sum()) <= s.errors:
            out.append(a)
    return out


def _atom_order(a) -> tuple:
    return (len(a), [_natural_key(p) for p in sorted(a, key=_natural_key)])


def _chain_size(widths: Sequence[int]) -> int:
    """Nodes of ``F(a1 & F(a2 & ... F ak))`` with atoms of these widths (``size`` without
    building the formula): an F and 2w - 1 atom nodes per atom, an & between consecutive ones."""
    return sum(2 * w for w in widths) + len(widths) - 1


def chains(s: Search, pool: list) -> list[Item]:
    """Chains with support, breadth-first by length with a beam (step 1 of
    :mod:`nwnlib.ltl.learn`), over the atoms of ``pool``; with ``params.strict`` also the
    strict links ``X F``. A step is an atom index ``j < A`` (linked by ``F``) or ``A + j``
    (linked by ``X F``)."""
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
    widths = np.array([len(pool[j % n_atoms]) for j in range(n_steps)])
    width, max_size, beam = s.params.max_conj, s.params.max_size, s.params.beam
    # sub[i, j]: an F-linked atom j after atom i is redundant (within it); X F links never are
    sub = np.zeros((n_atoms, n_steps), dtype=bool)
    sub[:, :n_atoms] = [[b <= a for b in pool] for a in pool]
    merge_ok = np.zeros((n_atoms, n_steps), dtype=bool)
    merge_ok[:, :n_atoms] = [[len(a | b) <= width for b in pool] for a in pool]
    first = np.arange(n_steps) < n_atoms                              # the first atom: no X
    n_starts, neg_len = N.starts, np.maximum(N.lengths, 1)
    items: list[Item] = []
    # a chain of the level: (step indices, positions in P (|P|,), positions in N (|N|,))
    level = [((), P.starts.astype(np.int32), N.starts.astype(np.int32))]
    for _length in range(s.params.max_chain):
        scored = []
        for idx, pp, nn in level:
            if s.late():
                break
            gp = nxt_p[:, pp]                                          # (S, |P|)
            ok = (gp == tp).sum(axis=1) <= s.errors                     # (S,)
            ok &= ~sub[idx[-1] % n_atoms] if idx else first
            ok = np.flatnonzero(ok)
            if not len(ok):
                continue
            gn = nxt_n[ok][:, nn]                                      # (k, |N|)
            rej = (gn == tn)                                           # (k, |N|)
            # ranked by spurious runs rejected less normal runs rejected (with max_error > 0)
            rejected = rej.sum(axis=1) - (gp[ok] == tp).sum(axis=1)    # (k,)
            progress = np.where(rej, 0.0, (gn - n_starts) / neg_len).sum(axis=1)   # (k,)
            # the atom holds where the last one matched, in every normal run: the chain is
            # kept as a pattern but grown only through the merged atom (smaller, rejects more),
            # so simultaneous atoms do not alternate forever
            if idx:
                leaf = (gp[ok] == pp).all(axis=1) & merge_ok[idx[-1] % n_atoms, ok]
            else:
                leaf = np.zeros(len(ok), dtype=bool)
            simple = not idx or all(widths[i] == 1 for i in idx)
            for row, a in enumerate(ok.tolist()):
                scored.append((-int(rejected[row]), -float(progress[row]), idx + (a,),
                               simple and widths[a] == 1, bool(leaf[row]), gp[a], gn[row]))
        if not scored:
            break
        scored.sort(key=lambda x: x[:3])
        # two beams: chains of single propositions (the common shape of a mission) and the rest
        kept = [x for x in scored if x[3]][:beam] + [x for x in scored if not x[3]][:beam // 4]
        level = [(x[2], x[5], x[6]) for x in kept if not x[4]]
        for x in kept:
            size_ = _chain_size([widths[i] for i in x[2]]) + sum(i >= n_atoms for i in x[2])
            if x[6].max(initial=0) == tn and size_ <= max_size:   # rejects some spurious run
                chain = Chain(tuple(pool[i % n_atoms] for i in x[2]),
                              tuple(i >= n_atoms for i in x[2]) if strict else ())
                items.append(Item((chain,), size_, bits(x[5] == tp), bits(x[6] == tn)))
        if s.late():
            break
    return items


def _letters(t: Traces) -> set[frozenset[str]]:
    """The distinct letters of ``t``."""
    return {frozenset(p for i, p in enumerate(t.props) if c >> i & 1)
            for c in np.unique(t.codes).tolist()}


def others(s: Search) -> list[Item]:
    """Avoidances, guards, responses (and, with ``params.until``, phases) that at most E normal
    runs violate and that reject some spurious run."""
    P, N = s.pos, s.neg
    props = P.props
    out: list[Pattern] = [Never(a) for a in sorted(atoms_of(_letters(N), s.params.max_conj),
                                                    key=_atom_order)]
    seen_pos = sorted(atoms_of(_letters(P), 2), key=_atom_order)
    for a in seen_pos:
        for b in props:
            if b not in a:
                out.append(Guard(a, b))
    seen = sorted(atoms_of(_letters(P) | _letters(N), 2), key=_atom_order)
    for a in sorted(props, key=_natural_key):
        for b in seen:
            if a not in b:
                out.append(Response(frozenset([a]), b))
    if s.params.until:   # ordered phases over single propositions, up to three
        singles = [frozenset([q]) for q in sorted(props, key=_natural_key)]
        for k in (1, 2, 3):
            out += [Until(c) for c in itertools.product(singles, repeat=k)
                    if all(a != b for a, b in zip(c, c[1:], strict=False))]
    items = []
    for p in out:
        if s.late():
            break
        it = s.item(p)
        if it.negrej and it.posfail.bit_count() <= s.errors and it.size <= s.params.max_size:
            items.append(it)
    return items


def clauses(s: Search, pool: list, units: list[Item]) -> list[Item]:
    """Two-pattern clauses ``p | q``: patterns holding on part of the normal runs whose union
    holds on all but E of them, rejecting the spurious runs both reject."""
    loose = replace(s, errors=len(s.pos))     # any support
    pats: list[Item] = []
    for a in sorted(atoms_of(_letters(s.pos) | _letters(s.neg), min(2, s.params.max_conj)),
                    key=_atom_order):
        for p in (Never(a), Chain((a,))):
            it = loose.item(p)
            if it.negrej and it.posfail != (1 << len(s.pos)) - 1:
                pats.append(it)
    pats += [u for u in units if u.posfail]
    pats.sort(key=lambda it: (-it.negrej.bit_count(), it.size))
    pats = pats[:300]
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
    for a in sorted((p for p in props if shows[p] > tolerance), key=_natural_key):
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
