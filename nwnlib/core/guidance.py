"""Guidance: the product states from which the mission can still be completed (docs/design.md §4).

A DFA state that is not a trap can still be hopeless *in this environment* (docs/design.md §4 "Dead
ends"). With guidance the GEF of :class:`~nwnlib.core.nwn.SystemNet` also requires that a step
lead to a product state (team configuration, DFA state) from which ``p_end`` stays reachable.
For identical robots a configuration is a multiset of places, so the **configuration graph**
(every configuration reachable from the start, and per configuration its distinct one-step
outcomes: successor configuration and observation) is small; the co-reachable product states
are a backward fixpoint over it, computed once per (environment, semantics, capacities) and
mission. Where the configuration graph exceeds its edge budget there is no guidance, and the net
falls back to trap avoidance (its ``guidance`` text says so).

In the mall, y5 (p1) is entered only from y1 (p3) or y6 (p2), and p2 only from y5 or y2 (p4):
``F y5 & G(!y1 & !y2)`` is no trap of its DFA, yet hopeless from the start.

>>> from nwnlib.core.env import load
>>> from nwnlib.core.nwn import SystemNet
>>> mall = load("shopping_mall")
>>> start = (8, 8, 8, 8)                      # the four robots in p9 (place index 8)
>>> for mission in ("F y5", "F y5 & G(!y1 & !y2)"):
...     g, why = build(SystemNet(mall, mission, guided=False), budget=2_000_000)
...     print(len(g.configs), bool(g.good[0, g.configs[start]]))
715 True
715 False
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Protocol

import numpy as np

from .. import ltl

__all__ = ["ConfigGraph", "Guidance", "build", "coreachable_states", "config_graph",
           "estimated_edges"]


@dataclass(frozen=True)
class ConfigGraph:
    """The configuration graph: canonical configs, and per config its distinct one-step outcomes
    (successor config index, observation as a bitmask over the environment's labels)."""

    configs: dict[tuple[int, ...], int]
    src: np.ndarray   # (E,) config index
    dst: np.ndarray   # (E,) successor config index
    mask: np.ndarray  # (E,) label bitmask of the observation


class SystemNet(Protocol):
    """What guidance reads of a :class:`~nwnlib.core.nwn.SystemNet` (named here, not imported:
    the net imports this module)."""

    dfa: ltl.DFA
    env: Any
    places: tuple[str, ...]
    pidx: dict[str, int]
    semantics: str
    capacity: tuple[int, ...]
    nbrs: tuple
    gmask: tuple[int, ...]
    n_robots: int
    _groups: tuple

    def initial_state(self) -> Any: ...

    def _canon(self, cfg: Any) -> tuple[int, ...]: ...


@dataclass(frozen=True)
class Guidance:
    """The co-reachable product states: ``good[q, configs[c]]`` is True iff ``p_end`` can still
    be marked from DFA state ``q`` with the team in canonical configuration ``c``."""

    configs: dict[tuple[int, ...], int]
    good: np.ndarray  # (Q, C) bool


def build(net: SystemNet, budget: int) -> tuple[Guidance | None, str]:
    """The guidance of ``net`` and a one-line description, or None (and why) when the
    configuration graph would exceed ``budget`` edges."""
    start = net._canon([net.pidx[p] for p in net.initial_state().places])
    estimate = estimated_edges(net)
    if estimate > 4 * budget:
        return None, (f"off: the configuration graph would have about {estimate:.2g} edges "
                      f"(budget {budget}); falling back to trap avoidance")
    graph = config_graph(net, start, budget)
    if graph is None:
        return None, (f"off: the configuration graph has more than {budget} edges; "
                      "falling back to trap avoidance")
    good = coreachable_states(net.dfa, net.env.label_set, graph)
    n_q, n_cfg = good.shape
    return Guidance(graph.configs, good), (
        f"on: {n_cfg} configurations x {n_q} DFA states, {len(graph.src)} "
        f"configuration edges; {int(good.sum())} co-reachable product states")


def coreachable_states(dfa: ltl.DFA, labels: tuple[str, ...], graph: ConfigGraph) -> np.ndarray:
    """The backward fixpoint: (Q, C) booleans, True where an accepting DFA state is reachable
    along the configuration graph (``labels``: the environment's labels, the bits of
    ``graph.mask``)."""
    n_cfg, n_q = len(graph.configs), dfa.n_states
    gbits = {y: i for i, y in enumerate(labels)}
    bit = {p: i for i, p in enumerate(dfa.props)}
    # observation bitmask over env labels -> DFA letter code
    masks, inverse = np.unique(graph.mask, return_inverse=True)
    codes = np.array([sum(1 << bit[y] for y, b in gbits.items() if y in bit and (m >> b) & 1)
                      for m in masks.tolist()], dtype=np.int64)[inverse]  # (E,)
    table = dfa.array
    good = np.zeros((n_q, n_cfg), dtype=bool)
    for q in dfa.accepting:
        good[q, :] = True
    nxt = table[:, codes]                                                  # (Q, E)
    while True:
        step_good = good[nxt, graph.dst[None, :]]                          # (Q, E)
        new = good.copy()
        for q in range(n_q):
            if q not in dfa.traps and q not in dfa.accepting:
                new[q] |= np.bincount(graph.src, weights=step_good[q], minlength=n_cfg) > 0
        if (new == good).all():
            break
        good = new
    return good


@lru_cache(maxsize=8)
def _config_graph_cached(gmask: tuple[int, ...], semantics: str, capacity: tuple[int, ...],
                         nbrs: tuple, groups: tuple, start: tuple[int, ...], budget: int
                         ) -> ConfigGraph | None:
    """The configuration graph, cached by everything it depends on (so equal environments loaded
    twice share it): label masks of the places, semantics, capacities, robot nets, classes."""

    def canon(cfg):
        if len(groups) == 1:
            return tuple(sorted(cfg))
        return tuple(itertools.chain.from_iterable(sorted(cfg[i] for i in g) for g in groups))

    # the canonical config lists robots class by class; map positions back to robot indices
    order = [i for g in groups for i in g]
    configs = {start: 0}
    todo = [start]
    src, dst, mask = [], [], []
    edges = 0
    post = semantics == "post"
    while todo:
        cfg = todo.pop()
        ci = configs[cfg]
        places = [0] * len(cfg)
        for pos, r in enumerate(order):
            places[r] = cfg[pos]
        occ0 = [0] * len(gmask)
        for p in places:
            occ0[p] += 1
        base = 0
        if not post:
            for p in places:
                base |= gmask[p]
        options = [(None, *nbrs[r][p]) for r, p in enumerate(places)]
        seen = set()
        for combo in itertools.product(*options):
            edges += 1
            if edges > budget:
                return None
            m = base
            after = list(places)
            occ = list(occ0)
            entering = []
            for r, d in enumerate(combo):
                if d is None:
                    if post:
                        m |= gmask[places[r]]
                    continue
                after[r] = d
                entering.append(d)
                m |= gmask[d]
                occ[d] += 1
                if post:
                    occ[places[r]] -= 1
            if not entering:
                continue
            if any(occ[d] > capacity[d] for d in entering):
                continue
            key = canon(after)
            di = configs.get(key)
            if di is None:
                di = configs[key] = len(configs)
                todo.append(key)
            if (di, m) not in seen:
                seen.add((di, m))
                src.append(ci)
                dst.append(di)
                mask.append(m)
    return ConfigGraph(configs, np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64),
                  np.asarray(mask, dtype=np.int64))


def config_graph(net: SystemNet, start: tuple[int, ...], budget: int) -> ConfigGraph | None:
    return _config_graph_cached(net.gmask, net.semantics, net.capacity, net.nbrs, net._groups,
                                start, budget)


def estimated_edges(net: SystemNet) -> float:
    """A rough size of the configuration graph: multisets of places per robot class times the
    mean number of move combinations, (1 + mean out-degree)^N."""
    total = 1.0
    for group in net._groups:
        allowed = sum(1 for p in range(len(net.places)) if net.nbrs[group[0]][p]) or 1
        total *= math.comb(allowed + len(group) - 1, len(group))
    degrees = [len(d) for r in range(net.n_robots) for d in net.nbrs[r] if d]
    mean_deg = sum(degrees) / len(degrees) if degrees else 0.0
    return total * (1 + mean_deg) ** net.n_robots
