"""Learning a mission from labelled traces: an LTLf formula that normal runs satisfy and
spurious runs violate (issue "Learn the mission"; paper §V asks for interpretable detection).

Input: observation traces (sequences of sets of propositions, the letters the monitor reads)
and labels (0 normal: the formula must hold; 1 spurious: it must not). Output: a formula over
the registered pattern families of :mod:`nwnlib.ltl.patterns` — ordered visits
``F(a1 & F(a2 & ...))`` whose atoms are conjunctions of up to ``max_conj`` propositions,
avoidance ``G !a``, guards ``G(a -> b)``, responses ``G(a -> F b)``, precedences ``!b U a``,
repeated visits ``F(a & F(!a & F a))``, and behind their options ordered phases ``a U (b U c)``,
factors ``F(a & X(b & X c))`` and positions from the start ``X X a`` — combined by ``&`` and,
where one conjunction cannot separate the runs, clauses of two patterns joined by ``|``
(alternatives of sequences ``F(a & F b) | F(c & F d)`` among them).

The search, after Scarlet (Raha et al., TACAS 2022: directed formulas + Boolean set cover) and
Bolt (Bathie et al., TACAS 2026: enumeration + beam search), with the misclassification bound
of MaxSAT-Flie (Gaglione et al., ATVA 2021):

1. **Patterns with support** (:mod:`nwnlib.ltl.search`). A pattern every normal run must
   satisfy is anti-monotone in its length: chains are grown breadth-first, one atom at a time,
   and only extensions that at most ``E = floor(max_error * n)`` normal runs violate are kept
   (two beams per length: ``beam`` chains of single propositions and a quarter as many with
   conjunctions, ranked by spurious runs rejected less normal runs rejected). An extension
   whose atom already holds where the chain's last atom matched, in every normal run, is kept
   as a pattern but grown only through the merged atom (smaller, and rejecting more), so that
   simultaneous atoms do not alternate forever. The other registered families (avoidances, guards,
   responses, ...) are enumerated over the atoms the runs show (their ``candidates``).
2. **Set cover** (:mod:`nwnlib.ltl.cover`). Each pattern rejects a set of spurious runs (and
   may wrongly reject up to E normal ones). The **smallest** formula is a minimum-size
   conjunction whose errors (normal runs rejected + spurious runs accepted) are at most E:
   greedy first, then branch and bound until its time share ends. If no conjunction of
   patterns reaches E, clauses ``p | q`` of patterns that each hold on part of the normal
   runs join the cover.
3. **The most specific formula** the accepted normal runs still satisfy: the smallest one (with
   noisy labels, the fewest-errors greedy cover instead), then patterns that reject more
   spurious runs without rejecting new normal runs (each must remove at least
   :func:`~nwnlib.ltl.search.min_gain` errors), its chains replaced by the longest chains of
   single propositions that extend them, every non-vacuous guard ``G(a -> b)``, and ``G !p``
   for each proposition no accepted normal run shows. It flags what normal runs never do.
4. **The general search.** When the chosen formula misclassifies more training runs than
   ``max_error`` allows (a shape no pattern expresses: positions from the start, negated atoms
   in chains, alternatives of sequences), a search over full LTLf (:mod:`nwnlib.ltl.enumerate`:
   formulas enumerated by size over their truth values at every position, then Boolean
   combinations, with the pattern search's most rejecting clauses as seeds among their parts)
   runs on every run in the time the pattern search left (measured: giving it a
   fixed share instead cut the pattern search short on the authors' noisy files, for worse
   formulas, while the general search found none that fits them); its formula, re-checked by
   the exact semantics, is taken when it fits (``choice`` ``"general"``). A misfit of it is not
   taken for a misfit of the patterns (fewer training errors with noisy labels is overfitting,
   and less readable).
5. **Choice** on a validation split (given, or ``validation`` of the training runs, stratified
   and seeded): the fewer validation errors wins, ``prefer`` on a tie: by default the most
   specific (measured: on fresh generated runs of the paper's six mission cases it disagrees
   with the true mission less often than the smallest, from 100 training runs as from 1,600);
   ``prefer="smallest"`` is the LTLf-learning benchmarks' criterion. Both are reported;
   with a held-out share, the chosen kind is then learned again from every run.

The fast evaluators of the patterns score candidates; the returned formulas are scored again by
the project's exact semantics on every run at once (:func:`nwnlib.ltl.evaluate.satisfied`,
linear in the formula and the runs, where the minimal DFA can be exponential), and the counts
it reports are those. Anytime: the search stops at ``budget`` seconds and returns the best formula
found so far (``complete`` false); a formula is always returned (``true`` at worst).

>>> traces = [[{"a"}, {"b"}], [{"a"}, {"c"}, {"b"}], [{"b"}, {"a"}], [{"c"}, {"b"}]]
>>> r = learn(traces, [0, 0, 1, 1], validation=0)
>>> str(r.formula), r.train.errors, r.dfa_states      # no b before a: smaller than F(a & F b)
('!b U a', 0, 3)
"""

from __future__ import annotations

import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..base.order import natural_key
from . import cover
from .automaton import dfa_states
from .cover import Item, errors, greedy, prune
from .enumerate import enumerate_learn
from .evaluate import satisfied
from .patterns import Pattern, Traces, conjunction, size
from .search import LearnParams, Search, atoms, chains, clauses, min_gain, others, specific
from .syntax import TRUE, Formula

__all__ = ["Candidate", "Confusion", "LearnParams", "Learned", "confusion", "learn"]

Trace = Sequence[Collection[str]]


@dataclass(frozen=True)
class Confusion:
    """Counts with label 1 (spurious) as the positive class: ``tp`` spurious runs flagged
    (formula violated), ``fp`` normal runs flagged, ``fn`` spurious runs passed, ``tn``."""

    tp: int
    fp: int
    fn: int
    tn: int

    @property
    def n(self) -> int:
        return self.tp + self.fp + self.fn + self.tn

    @property
    def errors(self) -> int:
        return self.fp + self.fn

    @property
    def accuracy(self) -> float:
        return (self.tp + self.tn) / self.n if self.n else 0.0

    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0

    @property
    def recall(self) -> float:
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0

    @property
    def f1(self) -> float:
        d = 2 * self.tp + self.fp + self.fn
        return 2 * self.tp / d if d else 0.0

    def as_dict(self, digits: int = 4) -> dict:
        return {"n": self.n, "tp": self.tp, "fp": self.fp, "fn": self.fn, "tn": self.tn,
                "accuracy": round(self.accuracy, digits), "precision": round(self.precision, digits),
                "recall": round(self.recall, digits), "f1": round(self.f1, digits)}


def confusion(formula: Formula | str, traces: Sequence[Trace], labels: Sequence[int]) -> Confusion:
    """Monitor ``traces`` with ``formula`` (flagged = violated) against ``labels``.

    >>> confusion("F b", [[{"a"}, {"b"}], [{"a"}]], [0, 1])
    Confusion(tp=1, fp=0, fn=0, tn=1)
    """
    y = np.asarray(labels, dtype=np.int64)
    if not len(traces):
        return Confusion(0, 0, 0, 0)
    flagged = ~satisfied(formula, traces)   # the exact semantics, linear in formula x trace
    return _counts(y, flagged)


def _counts(y: np.ndarray, flagged: np.ndarray) -> Confusion:
    return Confusion(int((flagged & (y == 1)).sum()), int((flagged & (y == 0)).sum()),
                     int((~flagged & (y == 1)).sum()), int((~flagged & (y == 0)).sum()))


@dataclass(frozen=True)
class Candidate:
    """One learned formula: its clauses of patterns, size, and monitor counts on the fitted
    runs (``fit``) and on the validation runs (``validation``)."""

    formula: Formula
    clauses: tuple[tuple[Pattern, ...], ...]
    size: int
    fit: Confusion
    validation: Confusion | None


@dataclass(frozen=True, kw_only=True)
class Learned:
    """What :func:`learn` returns (see the module docstring); built by keyword."""

    formula: Formula
    size: int
    choice: str                 # "smallest", "specific" or "general" (the LTLf search's)
    smallest: Candidate
    specific: Candidate
    train: Confusion            # the chosen formula on every run given (fitted + validation)
    dfa_states: int | None      # of the formula's minimal DFA; None: too large to build in time
    seconds: float
    complete: bool              # False: the budget ended the search (best so far)
    n_patterns: int             # patterns in the cover's pool
    n_fit: int                  # runs the returned formula was fitted on
    n_validation: int           # held-out runs the choice was made on (0: none held out)
    notes: tuple[str, ...] = ()
    allowed_errors: int = 0     # floor(max_error * n) of the runs ``train`` counts

    @property
    def consistent(self) -> bool:
        """Whether the formula misclassifies no more of the training runs than ``max_error``
        allows (``train.errors <= allowed_errors``): False is a formula that does not fit."""
        return self.train.errors <= self.allowed_errors


def _split(y: np.ndarray, share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Stratified, seeded split: (fit indices, validation indices)."""
    rng = np.random.default_rng(seed)
    fit, val = [], []
    for label in (0, 1):
        idx = np.flatnonzero(y == label)
        idx = idx[rng.permutation(len(idx))]
        k = int(round(share * len(idx)))
        if len(idx) - k < 1:
            k = len(idx) - 1
        val.append(idx[:k])
        fit.append(idx[k:])
    return np.sort(np.concatenate(fit)), np.sort(np.concatenate(val))


def _check(traces: Sequence[Trace], labels: Sequence[int], what: str) -> np.ndarray:
    y = np.asarray(labels)
    if len(y) != len(traces):
        raise ValueError(f"{what}: {len(traces)} traces but {len(y)} labels")
    bad = [v for v in np.unique(y).tolist() if v not in (0, 1)]
    if bad:
        raise ValueError(f"{what}: labels must be 0 (normal) or 1 (spurious), got {bad[:5]}")
    for label, name in ((0, "normal"), (1, "spurious")):
        if not (y == label).any():
            raise ValueError(f"{what}: no {name} run (label {label}); the learner needs both")
    return y.astype(np.int64)


def _fit(fit_t: list, fit_y: np.ndarray, vt: list, vy: np.ndarray, props: list[str],
         p: LearnParams, deadline: float) -> tuple[Candidate, Candidate, Search, list[Item]]:
    """The smallest and the most specific formulas of the fitted runs (steps 1-3), the search
    and the cover's pool of candidates; each phase gets a share of the time left."""
    pos = Traces.of([t for t, v in zip(fit_t, fit_y, strict=True) if v == 0], props)
    neg = Traces.of([t for t, v in zip(fit_t, fit_y, strict=True) if v == 1], props)
    s = Search(pos, neg, p, deadline, cover.allowed_errors(p.max_error, len(fit_y)))
    n_neg = len(neg)
    s.phase(0.5)
    pool_atoms = atoms(s)
    found = chains(s, pool_atoms)
    s.phase(0.4)
    items = prune(found + others(s))
    chosen = greedy(items, n_neg, s.errors, p.max_size)
    if errors(chosen, n_neg) > s.errors:
        s.phase(0.5)
        items = prune(items + clauses(s, pool_atoms, items))
        chosen = greedy(items, n_neg, s.errors, p.max_size)
        s.notes.append("clauses of two patterns were needed")
    s.phase(0.5)
    chosen, cut = cover.exact(items, n_neg, s.errors, chosen, s.stop)
    if cut:
        s.timed_out = True
        s.notes.append("the exact cover search was cut (node or time limit): the smallest "
                       "formula is the best found, maybe not the minimum")
    if errors(chosen, n_neg) > s.errors:
        s.notes.append(f"no formula within the error budget ({s.errors} of {len(fit_y)} runs) "
                       f"was found: the best has {errors(chosen, n_neg)} errors")
    base = chosen
    if s.errors:   # noisy labels: the specific formula starts from the fewest errors instead
        base = cover.redundant(greedy(items, n_neg, -1, p.max_size, min_gain=min_gain(s)), n_neg)
        if errors(base, n_neg) > errors(chosen, n_neg):
            base = chosen
    s.phase(1.0)
    most = specific(s, base, items)

    def candidate(sel: list[Item]) -> Candidate:
        parts = tuple(it.clause for it in sel)
        f = conjunction(list(parts)) if parts else TRUE
        c = Candidate(f, parts, size(f), confusion(f, fit_t, fit_y),
                      confusion(f, vt, vy) if len(vt) else None)
        if c.fit.errors != errors(sel, n_neg):   # the fast evaluators against the monitor
            raise AssertionError(f"pattern evaluation and monitor disagree on {f}")
        return c

    return candidate(chosen), candidate(most), s, items


def learn(traces: Sequence[Trace], labels: Sequence[int], params: LearnParams | None = None,
          validation: float | tuple[Sequence[Trace], Sequence[int]] | None = None,
          refit: bool = True, **options) -> Learned:
    """Learn an LTLf formula that the label-0 traces satisfy and the label-1 traces violate.

    ``params`` (or keyword ``options``, the fields of :class:`LearnParams`) bound the search;
    ``validation`` is a share of the runs to hold out (default ``params.validation``) or explicit
    ``(traces, labels)``. With a held-out share and ``refit``, the kind chosen on it (smallest
    or specific) is learned again from every run. See the module docstring.
    """
    t0 = time.perf_counter()
    p = replace(params or LearnParams(), **options)
    y = _check(traces, labels, "training runs")
    traces = [list(t) for t in traces]
    share = 0.0
    if isinstance(validation, tuple):
        vt = [list(t) for t in validation[0]]
        vy = _check(vt, validation[1], "validation runs") if vt else np.zeros(0, dtype=np.int64)
        fit_t, fit_y = traces, y
    else:
        share = p.validation if validation is None else float(validation)
        if share:
            fi, vi = _split(y, share, p.seed)
        else:
            fi, vi = np.arange(len(y)), np.zeros(0, dtype=np.int64)
        fit_t, fit_y = [traces[i] for i in fi], y[fi]
        vt, vy = [traces[i] for i in vi], y[vi]
    everything = fit_t + vt
    all_y = np.concatenate([fit_y, vy]).astype(np.int64)
    props = sorted(set().union(*(set().union(*t) for t in everything if t)), key=natural_key)
    deadline = t0 + p.budget   # what the patterns leave is the general search's, if needed
    small, spec, s, items = _fit(fit_t, fit_y, vt, vy, props, p, deadline)
    seeds = items + s.partial      # the pool and the clauses' parts: the general search's seeds
    choice = p.prefer   # on a tie (or with no validation runs)
    if small.validation is not None and small.validation.errors != spec.validation.errors:
        choice = "smallest" if small.validation.errors < spec.validation.errors else "specific"
    n_fit, n_val, notes, complete = len(fit_t), len(vt), list(s.notes), not s.timed_out
    if refit and share and len(vt) and complete:
        # the choice made, learn the same kind again from every run (it keeps the counts it
        # had on the validation runs while they were held out)
        rs, rp, s2, items = _fit(everything, all_y, [], np.zeros(0, dtype=np.int64), props, p,
                                 deadline)
        seeds = items + s2.partial
        if not s2.timed_out:
            small = replace(rs, validation=small.validation)
            spec = replace(rp, validation=spec.validation)
            n_fit, notes = len(everything), list(s2.notes) + [
                f"chosen on {len(vt)} held-out runs, then refitted on all {len(everything)}"]
        else:
            notes.append("the budget ended the refit: the formulas of the held-out fit are kept")
    pick = small if choice == "smallest" else spec
    formula, size_, train = pick.formula, pick.size, confusion(pick.formula, everything, all_y)
    allowed = cover.allowed_errors(p.max_error, train.n)
    if train.errors > allowed and time.perf_counter() < t0 + p.budget:
        # the patterns do not fit: the general LTLf search, on every run, in the time left
        e = enumerate_learn(everything, all_y, max_size=p.max_size, max_error=p.max_error,
                            deadline=t0 + p.budget, seeds=_seeds(seeds))
        exact = confusion(e.formula, everything, all_y) if e.formula is not None else None
        if exact is not None and exact.errors <= allowed:   # re-checked, not the search's own
            notes.append(f"the patterns misclassify {train.errors} training runs; the general "
                         f"LTLf search found {e.formula}, which fits")
            formula, size_, train, choice = e.formula, e.size, exact, "general"
        else:   # no better fit, only a less readable misfit: the patterns' formula stays
            notes.append("the general LTLf search found no formula that fits either"
                         + ("" if e.complete else " within the budget"))
    if train.errors > allowed:
        notes.append(f"inconsistent: the formula misclassifies {train.errors} of the {train.n} "
                     f"training runs, more than the {allowed} max_error allows")
    return Learned(formula=formula, size=size_, choice=choice, smallest=small, specific=spec,
                   train=train,
                   dfa_states=dfa_states(formula, deadline=t0 + p.budget + max(0.05 * p.budget, 0.5)),
                   seconds=time.perf_counter() - t0, complete=complete, n_patterns=len(items),
                   n_fit=n_fit, n_validation=n_val, notes=tuple(notes), allowed_errors=allowed)


#: the pattern search's clauses the general search may combine (the most rejecting first)
SEEDS = 256


def _seeds(items: list[Item]) -> list[Formula]:
    """The formulas of the pattern search's :data:`SEEDS` most rejecting, smallest clauses."""
    best = sorted(items, key=lambda it: (-it.negrej.bit_count(), it.size))[:SEEDS]
    return [conjunction([it.clause]) for it in best]
