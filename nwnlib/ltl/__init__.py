"""Missions as LTL over finite traces: parser, semantics, minimal DFA, exact monitor.

docs/design.md §3, paper §III-B. The running mission of the paper is ``F(y1 & F(y2 & F y3))``:

>>> from nwnlib import ltl
>>> f = ltl.parse("F(y1 & F(y2 & F y3))")
>>> trace = [{"y4"}, {"y1"}, {"y2"}, {"y3"}]
>>> ltl.holds(f, trace), ltl.to_dfa(f).accepts(trace), ltl.monitor(f, trace).decided_at
(True, True, 3)

Modules: ``syntax`` (AST, parser, printer), ``semantics`` (the reference oracle ``holds``),
``bdd`` (canonical state representation), ``automaton`` (``to_dfa``), ``monitor``, ``compare``
(language equivalence), ``evaluate`` (every subformula at every position of many traces at
once), and the mission learner: ``patterns``, ``search``, ``cover``, ``enumerate`` (the general
LTLf search), ``learn``.

Layer rule: imports ``nwnlib.base`` only, the floor of shared helpers (docs/design.md §10).
"""

from .automaton import DFA, Guard, to_dfa
from .monitor import (
    BatchVerdict,
    Verdict,
    condemned_at,
    condemned_codes,
    encode_traces,
    monitor,
    monitor_batch,
    monitor_codes,
)
from .semantics import holds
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
    LTLSyntaxError,
    Next,
    Not,
    Or,
    Prop,
    Release,
    Until,
    WeakNext,
    parse,
)

__all__ = [
    "DFA", "FALSE", "TRUE", "Always", "And", "BatchVerdict", "Const", "Eventually", "Formula",
    "Guard", "Iff", "Implies", "LTLSyntaxError", "Next", "Not", "Or", "Prop", "Release", "Until",
    "Verdict", "WeakNext", "condemned_at", "condemned_codes", "encode_traces", "holds", "monitor",
    "monitor_batch", "monitor_codes", "parse", "to_dfa",
]
