"""Nets-within-Nets: robot nets, the specification net, the system net and its GEF (docs/design.md §4).

Paper §III-A/B (after Hustiu et al., arXiv 2304.08772). Tokens of the system net are nets: one
*robot net* per robot (a state machine over the environment's places, one token, a transition per
directed move carrying its duration) and the *specification net* (the mission's minimal DFA: a
place per non-trap state, a transition per guard cube, accepting states feed ``p_end``). A
system-net firing is a **macro-transition**: one spec transition together with a set S of
1 <= k <= N robots each taking one move. The **Global Enabling Function** enables it iff

* capacity: every place's occupancy stays within its capacity, and
* labels: the spec transition's guard holds on the step's observation Y,

under one of two observation semantics (used by generator and monitor alike):

* ``post`` (default): Y = labels of every robot's place after the step; capacity counts the
  occupancy after the step;
* ``renew`` (the authors' Renew nets and published data): Y = labels of every robot's place
  before the step plus the movers' destinations; capacity needs occupancy-before + entering <=
  capacity (sources are not freed).

With ``guided=True`` the GEF also requires that the step lead to a product state (team
configuration, DFA state) from which ``p_end`` stays reachable (docs/design.md §4 "Dead ends"): the
co-reachable set of :mod:`nwnlib.core.guidance`. Where the configuration graph exceeds
``max_product_edges`` the net falls back to trap avoidance and says so in ``guidance``.

The policy (``SystemNet.sample``) is the randomized backtracking search of docs/design.md §4: draw k
uniformly in 1..N and a random k-subset, depth-first search over the movers' moves in random
order with pruning (full places; destinations whose labels falsify every guard), first valid
macro-transition wins; on failure redraw. It never enumerates all combinations.
"""

from __future__ import annotations

import itertools
import math
import random
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from typing import Literal, NamedTuple

from .. import ltl
from .env import Environment, Robot
from .guidance import build as build_guidance
from .petri import NotEnabledError, PetriNet, Transition

__all__ = ["Move", "SEMANTICS", "State", "Step", "SystemNet", "robot_net", "spec_net", "system_dot"]

Semantics = Literal["post", "renew"]
SEMANTICS: tuple[str, ...] = ("post", "renew")


# -- the two kinds of token nets -----------------------------------------------------------
def robot_net(env: Environment, robot: Robot) -> PetriNet:
    """The robot net of ``robot``: its class's places, one transition per directed move (data:
    the duration in seconds, scaled by the class factor), one token at the start place.

    >>> from nwnlib.core.env import load
    >>> net = robot_net(load("shopping_mall"), load("shopping_mall").robots[0])
    >>> len(net.places), len(net.transitions), net.initial
    (10, 30, {p9: 1})
    """
    cls = env.classes.get(robot.cls) if robot.cls else None
    allowed = [p for p in env.places if cls is None or p in cls.places]
    factor = cls.duration_factor if cls else 1.0
    arcs = [(Transition(f"{a}_{b}", f"{a}->{b}", {"duration": f"{s * factor:g}"}), {a: 1}, {b: 1})
            for a, b, s in env.directed_moves() if a in allowed and b in allowed]
    return PetriNet.build(f"robot_r{robot.id}", allowed, arcs, {robot.start: 1})


def spec_net(dfa: ltl.DFA) -> PetriNet:
    """The specification net of a mission DFA: place ``q<s>`` per non-trap state, a transition
    per (state, guard cube, next state), transitions into accepting states also mark ``p_end``.

    >>> net = spec_net(ltl.to_dfa("F(y1 & F(y2 & F y3))"))
    >>> net.places, net.initial, len(net.transitions)
    (('q0', 'q1', 'q2', 'q3', 'p_end'), {q0: 1}, 10)
    """
    if dfa.initial in dfa.traps:
        raise ValueError(f"mission {dfa.formula} is unsatisfiable: its DFA starts in a trap")
    live = [s for s in range(dfa.n_states) if s not in dfa.traps]
    arcs = []
    for s, guard, t in dfa.edges():
        if s in dfa.traps or t in dfa.traps:
            continue
        for i, cube in enumerate(guard.cubes):
            text = " & ".join(p if v else f"!{p}" for p, v in cube) or "true"
            out = {f"q{t}": 1, **({"p_end": 1} if t in dfa.accepting else {})}
            arcs.append((Transition(f"t{s}_{t}_{i}", text, {"guard": text, "source": str(s),
                                                            "target": str(t)}), {f"q{s}": 1}, out))
    return PetriNet.build("spec", [f"q{s}" for s in live] + ["p_end"], arcs, {f"q{dfa.initial}": 1})


# -- system net --------------------------------------------------------------------------------
class Move(NamedTuple):
    """Robot ``robot`` (index in the team) moves from ``source`` to ``target``."""

    robot: int
    source: str
    target: str


class State(NamedTuple):
    """A system-net marking: each robot net's place (team order) and the spec net's DFA state."""

    places: tuple[str, ...]
    q: int


class Step(NamedTuple):
    """A fired macro-transition: the moves, the observation Y, the DFA states before and after."""

    moves: tuple[Move, ...]
    observation: frozenset[str]
    q_from: int
    q_to: int


class SystemNet:
    """The system net of an environment and a mission (see the module docstring).

    >>> from nwnlib.core.env import load
    >>> net = SystemNet(load("shopping_mall"), "F(y1 & F(y2 & F y3))")
    >>> s = net.initial_state(); s
    State(places=('p9', 'p9', 'p9', 'p9'), q=0)
    >>> s2, step = net.fire(s, [Move(0, "p9", "p6")]); sorted(step.observation), s2.q
    (['y3', 'y4'], 0)
    """

    def __init__(self, env: Environment, mission: ltl.DFA | ltl.Formula | str,
                 semantics: Semantics = "post", guided: bool = True,
                 capacity: Mapping[str, int] | None = None, max_product_edges: int = 2_000_000,
                 max_redraws: int = 1000, max_enumeration: int = 100_000):
        if semantics not in SEMANTICS:
            raise ValueError(f"unknown semantics {semantics!r} (expected one of {SEMANTICS})")
        self.env, self.semantics = env, semantics
        self.dfa = mission if isinstance(mission, ltl.DFA) else ltl.to_dfa(mission)
        missing = sorted(set(self.dfa.props) - set(env.label_set))
        if missing:
            raise ValueError(f"mission {self.dfa.formula} mentions {', '.join(missing)}, which no "
                             f"place of environment {env.name!r} carries "
                             f"(labels: {', '.join(env.label_set)})")
        self.places = env.places
        self.pidx = {p: i for i, p in enumerate(env.places)}
        caps = dict(env.capacities)
        for p, c in (capacity or {}).items():
            if p not in caps:
                raise ValueError(f"capacity override for unknown place {p!r}")
            if isinstance(c, bool) or not isinstance(c, int) or c < 1:
                raise ValueError(f"capacity override for {p} must be an integer >= 1, got {c!r}")
            caps[p] = c
        self.capacity = tuple(caps[p] for p in env.places)
        for p, k in Counter(r.start for r in env.robots).items():
            if k > caps[p]:
                raise ValueError(f"{k} robots start in {p}, over its capacity {caps[p]}")
        self.n_robots = env.n_robots
        self.max_redraws = max_redraws
        self.max_enumeration = max_enumeration
        self.robot_nets = tuple(robot_net(env, r) for r in env.robots)
        self.spec = spec_net(self.dfa)
        # per robot, per place index: the destinations its robot net allows
        self.nbrs: tuple[tuple[tuple[int, ...], ...], ...] = tuple(
            tuple(tuple(self.pidx[b] for b in env.neighbours(p) if b in net.places)
                  if p in net.places else () for p in env.places)
            for net in self.robot_nets)
        self.labels = tuple(env.labels(p) for p in env.places)
        self._seen_cache: dict[int, tuple[int, frozenset[str]]] = {}
        bit = {p: i for i, p in enumerate(self.dfa.props)}
        self.pcode = tuple(sum(1 << bit[y] for y in ys if y in bit) for ys in self.labels)
        gbit = {y: i for i, y in enumerate(env.label_set)}
        self.gmask = tuple(sum(1 << gbit[y] for y in ys) for ys in self.labels)
        self.table = self.dfa.table
        self.traps = self.dfa.traps
        self.accepting = self.dfa.accepting
        # for pruning: per state and partial observation code, whether some cube of a non-trap
        # edge has no negative literal already observed (positive ones may still come)
        negs = [[sum(1 << bit[p] for p, v in cube if not v)
                 for _, g, t in self._edges_from(s) if t not in self.traps for cube in g.cubes]
                for s in range(self.dfa.n_states)]
        self.alive = tuple(tuple(any(code & neg == 0 for neg in ns) for code in range(1 << len(bit)))
                           for ns in negs)
        classes = [r.cls for r in env.robots]
        self._groups = tuple(tuple(i for i, c in enumerate(classes) if c == cls)
                             for cls in dict.fromkeys(classes))
        self.guided = False
        self.guidance = "off"
        if guided:
            guide, self.guidance = build_guidance(self, max_product_edges)
            if guide is not None:
                self._configs, self._good = guide.configs, guide.good
                self.guided = True

    def _edges_from(self, s: int):
        return [(a, g, t) for a, g, t in self.dfa.edges() if a == s]

    # -- configurations -----------------------------------------------------------------
    def _canon(self, cfg: Sequence[int]) -> tuple[int, ...]:
        """Canonical form: robots of one class are interchangeable, so sort within classes."""
        if len(self._groups) == 1:
            return tuple(sorted(cfg))
        return tuple(itertools.chain.from_iterable(sorted(cfg[i] for i in g) for g in self._groups))

    def coreachable(self, state: State) -> bool:
        """Whether ``p_end`` can still be marked from ``state`` (always True when unguided)."""
        if not self.guided:
            return state.q not in self.traps
        c = self._configs.get(self._canon([self.pidx[p] for p in state.places]))
        return c is not None and bool(self._good[state.q, c])

    # -- the GEF --------------------------------------------------------------------------
    def initial_state(self) -> State:
        return State(tuple(r.start for r in self.env.robots), self.dfa.initial)

    def observation(self, state: State, moves: Sequence[Move]) -> frozenset[str]:
        """The step's observation Y under this net's semantics."""
        return self._seen(self._observed(state, moves))[1]

    def _observed(self, state: State, moves: Sequence[Move]) -> list[int]:
        dest = {m.robot: self.pidx[m.target] for m in moves}
        if self.semantics == "post":
            return [dest.get(r, self.pidx[p]) for r, p in enumerate(state.places)]
        return [self.pidx[p] for p in state.places] + list(dest.values())

    def check(self, state: State, moves: Sequence[Move], guided: bool | None = None) -> str | None:
        """Why the macro-transition is not enabled (None when it is)."""
        if not moves:
            return "a macro-transition moves at least one robot"
        seen = set()
        for m in moves:
            if not 0 <= m.robot < self.n_robots:
                return f"no robot {m.robot} in a team of {self.n_robots}"
            if m.robot in seen:
                return f"robot r{self.env.robots[m.robot].id} moves twice in one step"
            seen.add(m.robot)
            here = state.places[m.robot]
            if m.source != here:
                return f"robot r{self.env.robots[m.robot].id} is in {here}, not {m.source}"
            net = self.robot_nets[m.robot]
            if f"{m.source}_{m.target}" not in {t.name for t in net.transitions}:
                return (f"robot r{self.env.robots[m.robot].id} has no move {m.source} -> "
                        f"{m.target} in its robot net")
        over = self._over_capacity(state, moves)
        if over is not None:
            return over
        code = 0
        for i in self._observed(state, moves):
            code |= self.pcode[i]
        q2 = self.table[state.q][code]
        if q2 in self.traps:
            y = ",".join(sorted(self.observation(state, moves))) or "nothing"
            return f"the observation {{{y}}} enables no spec transition from q{state.q} (trap)"
        if (self.guided if guided is None else guided) and self.guided:
            nxt = self._after(state, moves, q2)
            if not self.coreachable(nxt):
                return f"leads to a dead end: p_end unreachable from q{q2} and {nxt.places}"
        return None

    def _over_capacity(self, state: State, moves: Sequence[Move]) -> str | None:
        occ = [0] * len(self.places)
        for p in state.places:
            occ[self.pidx[p]] += 1
        if self.semantics == "post":
            for m in moves:
                occ[self.pidx[m.source]] -= 1
        for m in moves:
            occ[self.pidx[m.target]] += 1
        for i, n in enumerate(occ):
            if n > self.capacity[i]:
                rule = "after the step" if self.semantics == "post" else "before + entering"
                return (f"{self.places[i]} would hold {n} robots ({rule}), over its capacity "
                        f"{self.capacity[i]}")
        return None

    def _after(self, state: State, moves: Sequence[Move], q2: int) -> State:
        places = list(state.places)
        for m in moves:
            places[m.robot] = m.target
        return State(tuple(places), q2)

    def fire(self, state: State, moves: Sequence[Move], guided: bool | None = None,
             check: bool = True) -> tuple[State, Step]:
        """Fire the macro-transition (pure): the next state and the step; raises
        :class:`~nwnlib.core.petri.NotEnabledError` naming the reason when the GEF disables it.
        ``check=False`` skips the GEF (for moves that :meth:`sample` just drew)."""
        why = self.check(state, moves, guided) if check else None
        if why is not None:
            raise NotEnabledError(f"macro-transition {_show(moves)} not enabled in {state}: {why}")
        code, y = self._seen(self._observed(state, moves))
        q2 = self.table[state.q][code]
        return self._after(state, moves, q2), Step(tuple(moves), y, state.q, q2)

    def _seen(self, observed: Sequence[int]) -> tuple[int, frozenset[str]]:
        """Letter code and label set of an observation given as place indices (cached by the
        set of places)."""
        key = 0
        for i in observed:
            key |= 1 << i
        hit = self._seen_cache.get(key)
        if hit is None:
            code = 0
            for i in set(observed):
                code |= self.pcode[i]
            hit = self._seen_cache[key] = (code, frozenset().union(
                *[self.labels[i] for i in set(observed)]))
        return hit

    def is_final(self, state: State) -> bool:
        """Whether ``p_end`` is marked: the DFA state is accepting."""
        return state.q in self.accepting

    def enabled_steps(self, state: State, guided: bool | None = None) -> Iterator[tuple[Move, ...]]:
        """Every enabled macro-transition, by full enumeration (for tests and the naive baseline:
        their number is |out(q)| * ((1 + d)^N - 1))."""
        options = [[None] + [Move(r, p, self.places[d]) for d in self.nbrs[r][self.pidx[p]]]
                   for r, p in enumerate(state.places)]
        for combo in itertools.product(*options):
            moves = tuple(m for m in combo if m is not None)
            if moves and self.check(state, moves, guided) is None:
                yield moves

    # -- the policy ---------------------------------------------------------------------
    def sample(self, state: State, rng: random.Random) -> tuple[Move, ...] | None:
        """One macro-transition drawn by the randomized backtracking policy; None if there is
        none (deadlock). The moves come in random order (the order of actions in a log line)."""
        n = self.n_robots
        cur = [self.pidx[p] for p in state.places]
        if self.guided and not self.coreachable(state):
            return None
        rand = rng.random
        for _ in range(self.max_redraws):
            k = int(rand() * n) + 1                 # uniform in 1..n
            robots = list(range(n))
            for i in range(k):                      # partial Fisher-Yates: a uniform k-subset,
                j = i + int(rand() * (n - i))       # in uniformly random order
                robots[i], robots[j] = robots[j], robots[i]
            found = self._dfs(state.q, cur, robots[:k], rng)
            if found is not None:
                return tuple(Move(r, self.places[cur[r]], self.places[d]) for r, d in found)
        # Redraws exhausted (rare): enumerate, where that is affordable, to tell a true deadlock.
        combos = math.prod(1 + len(self.nbrs[r][p]) for r, p in enumerate(cur))
        if combos <= self.max_enumeration:
            steps = list(self.enabled_steps(state))
            if steps:
                moves = list(rng.choice(steps))
                rng.shuffle(moves)
                return tuple(moves)
        return None

    def _dfs(self, q: int, cur: list[int], movers: list[int], rng: random.Random
             ) -> list[tuple[int, int]] | None:
        post = self.semantics == "post"
        occ = [0] * len(self.places)
        for p in cur:
            occ[p] += 1
        moving = set(movers)
        base = 0
        for r, p in enumerate(cur):
            if r not in moving or not post:
                base |= self.pcode[p]  # post: non-movers stay observed; renew: every source is
            elif post:
                occ[p] -= 1            # post: a mover frees its source
        alive, cap, pcode, nbrs = self.alive[q], self.capacity, self.pcode, self.nbrs
        rand = rng.random
        chosen: list[tuple[int, int]] = []

        def go(i: int, code: int) -> bool:
            if i == len(movers):
                q2 = self.table[q][code]
                if q2 in self.traps:
                    return False
                if self.guided:
                    after = list(cur)
                    for r, d in chosen:
                        after[r] = d
                    c = self._configs.get(self._canon(after))
                    return c is not None and bool(self._good[q2, c])
                return True
            r = movers[i]
            options = list(nbrs[r][cur[r]])
            for j in range(len(options) - 1, 0, -1):  # Fisher-Yates shuffle
                x = int(rand() * (j + 1))
                options[j], options[x] = options[x], options[j]
            for d in options:
                if occ[d] + 1 > cap[d]:
                    continue
                code2 = code | pcode[d]
                if not alive[code2]:
                    continue
                occ[d] += 1
                chosen.append((r, d))
                if go(i + 1, code2):
                    return True
                chosen.pop()
                occ[d] -= 1
            return False

        if not alive[base]:
            return None
        return list(chosen) if go(0, base) else None


def system_dot(net: SystemNet, state: State | None = None) -> str:
    """Graphviz DOT of the system net: its net tokens (each robot net at its place, the spec net
    at its DFA state) and the macro-transition whose firing the GEF decides."""
    s = net.initial_state() if state is None else state
    lines = ["digraph system {", "  rankdir=LR;", '  node [fontname="Helvetica", fontsize=10];',
             '  robots [shape=circle, width=1.4, label="robots\\n' + "\\n".join(
                 f"r{r.id}@{p}" for r, p in zip(net.env.robots, s.places, strict=True)) + '"];',
             f'  spec [shape=circle, width=1.1, label="spec\\nq{s.q}"];',
             '  macro [shape=box, label="macro-transition\\nGEF: capacity (' + net.semantics
             + ') and guard(Y)"];',
             "  robots -> macro; spec -> macro; macro -> robots; macro -> spec;", "}"]
    return "\n".join(lines) + "\n"


def _show(moves: Sequence[Move]) -> str:
    return "{" + ", ".join(f"r{m.robot}: {m.source}->{m.target}" for m in moves) + "}"
