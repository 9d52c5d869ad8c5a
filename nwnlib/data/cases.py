"""The registry of the paper's seven cases (Table "LTL formulas"; docs/design.md §3).

Each case pairs a normal mission with a spurious one on the ShoppingMall. Six are mission
cases: spurious runs come from the spurious mission and are labelled by the exact monitor
against the normal mission. ``low_level`` runs the forbidden-zone normal mission throughout; its
spurious runs differ in execution (slow or fast robots, crowded places; docs/design.md §8).

The paper writes recurrency as φ∧φ∧φ, which in LTL is just φ; the nested three-round form here is
what the case means (docs/design.md §3).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from .. import ltl

__all__ = ["CASES", "Case", "get"]


@dataclass(frozen=True)
class Case:
    """One case: name, normal and spurious mission texts, a one-line description, its kind."""

    name: str
    normal: str
    spurious: str
    description: str
    kind: str = "mission"  # "mission": spurious mission; "low_level": anomalous execution

    @cached_property
    def normal_formula(self) -> ltl.Formula:
        return ltl.parse(self.normal)

    @cached_property
    def spurious_formula(self) -> ltl.Formula:
        return ltl.parse(self.spurious)


_FORBIDDEN = "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)"

CASES: dict[str, Case] = {c.name: c for c in (
    Case("forbidden_zone", _FORBIDDEN, "F(y8 & F(y7 & F y5))",
         "visit y8, then y7, then y5, never entering y10, y9 or y6"),
    Case("sequentiality", "F(y1 & F(y2 & F(y3 & F(y4 & F y5))))",
         "F(y1 & F(y4 & F(y3 & F(y2 & F y5))))",
         "visit y1, y2, y3, y4, y5 in this order (spurious: y2 and y4 swapped)"),
    Case("mutual_exclusion",
         "((F y1 & F y2 & G(!y3 & !y4)) | (F y3 & F y4 & G(!y1 & !y2))) & F y5",
         "(F y1 | F y3) & (F y2 | F y4) & F y5",
         "visit y1 and y2 avoiding y3, y4, or the converse; then y5 (spurious: mix the branches)"),
    Case("conditional_access",
         "F(y1 & F(y2 & F(y6 & F(y7 & F y8)))) & G((y6 | y7) -> (y1 & y2))",
         "F y1 & F y2 & F y6 & F y7 & F y8",
         "y6 and y7 only while y1 and y2 are held, in the order y1 y2 y6 y7 y8"),
    Case("simultaneity", "F(y3 & y4 & y5) & F y6", "F y3 & F y4 & F y5 & F y6",
         "occupy y3, y4 and y5 at the same time, and visit y6"),
    Case("recurrency",
         "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F y3))))))))",
         "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y3 & F(y2 & F y1))))))))",
         "three rounds of y1 -> y2 -> y3 (spurious: the third round reversed)"),
    Case("low_level", _FORBIDDEN, _FORBIDDEN,
         "the forbidden-zone mission; spurious runs have slow/fast robots or crowded places",
         kind="low_level"),
)}


def get(name: str) -> Case:
    """The registered case called ``name``.

    >>> get("forbidden_zone").spurious
    'F(y8 & F(y7 & F y5))'
    """
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"unknown case {name!r} (cases: {', '.join(CASES)})") from None
