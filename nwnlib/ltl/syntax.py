"""LTLf syntax: the formula AST, the parser, the canonical printer (docs/design.md §3; paper §III-B).

Accepted syntax, all forms equivalent: ``F``/``<>``/``◇`` eventually, ``G``/``[]``/``□`` always,
``X`` strong next, ``N`` weak next, ``U`` until, ``R`` release, ``!``/``~``/``¬`` not,
``&``/``&&``/``∧`` and, ``|``/``||``/``∨`` or, ``->``/``→`` implies, ``<->``/``↔`` iff, ``true``,
``false``, parentheses, propositions ``[A-Za-z_][A-Za-z0-9_]*`` (other than the keywords).
Precedence, loosest first: ``<->`` (left-assoc), ``->`` (right-assoc), ``|``, ``&``, ``U``/``R``
(right-assoc), unary operators. Columns in errors are 1-based.

Formulas are immutable and hashable; ``str(f)`` is canonical ASCII that parses back to ``f``:
a binary operand that is itself binary is parenthesised, so the tree is explicit.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass

__all__ = [
    "FALSE", "TRUE", "Always", "And", "Const", "Eventually", "Formula", "Iff", "Implies",
    "LTLSyntaxError", "Next", "Not", "Or", "Prop", "Release", "Until", "WeakNext", "parse",
]

KEYWORDS = frozenset({"true", "false", "F", "G", "X", "N", "U", "R"})


class LTLSyntaxError(ValueError):
    """Bad formula text: ``.column`` (1-based), ``.token`` and ``.text`` locate the problem."""

    def __init__(self, message: str, text: str, column: int, token: str):
        self.text, self.column, self.token = text, column, token
        super().__init__(f'{message} at column {column} in "{text}"')


class Formula:
    """Base of every LTLf formula node."""

    __slots__ = ()
    children: tuple[Formula, ...] = ()

    def __str__(self) -> str:
        return _show(self)

    @property
    def props(self) -> frozenset[str]:
        """The propositions the formula mentions."""
        return _props(self)

    def subformulas(self) -> tuple[Formula, ...]:
        """Every distinct subformula, children before parents."""
        seen: dict[Formula, None] = {}

        def walk(f: Formula) -> None:
            if f in seen:
                return
            for c in f.children:
                walk(c)
            seen[f] = None

        walk(self)
        return tuple(seen)


def _props(f: Formula) -> frozenset[str]:
    if isinstance(f, Prop):
        return frozenset({f.name})
    out: frozenset[str] = frozenset()
    for c in f.children:
        out |= _props(c)
    return out


@dataclass(frozen=True, slots=True)
class Const(Formula):
    value: bool

    def __repr__(self) -> str:
        return "TRUE" if self.value else "FALSE"


TRUE, FALSE = Const(True), Const(False)


@dataclass(frozen=True, slots=True)
class Prop(Formula):
    name: str


@dataclass(frozen=True, slots=True)
class _Unary(Formula):
    arg: Formula

    @property
    def children(self) -> tuple[Formula, ...]:  # type: ignore[override]
        return (self.arg,)


@dataclass(frozen=True, slots=True)
class _Binary(Formula):
    left: Formula
    right: Formula

    @property
    def children(self) -> tuple[Formula, ...]:  # type: ignore[override]
        return (self.left, self.right)


class Not(_Unary):
    __slots__ = ()


class Next(_Unary):
    """``X φ``: there is a next position and φ holds there."""

    __slots__ = ()


class WeakNext(_Unary):
    """``N φ``: this is the last position, or φ holds at the next one."""

    __slots__ = ()


class Eventually(_Unary):
    __slots__ = ()


class Always(_Unary):
    __slots__ = ()


class And(_Binary):
    __slots__ = ()


class Or(_Binary):
    __slots__ = ()


class Implies(_Binary):
    __slots__ = ()


class Iff(_Binary):
    __slots__ = ()


class Until(_Binary):
    __slots__ = ()


class Release(_Binary):
    __slots__ = ()


_UNARY_TEXT = {Not: "!", Next: "X", WeakNext: "N", Eventually: "F", Always: "G"}
_BINARY_TEXT = {And: "&", Or: "|", Implies: "->", Iff: "<->", Until: "U", Release: "R"}


def _show(f: Formula) -> str:
    if isinstance(f, Const):
        return "true" if f.value else "false"
    if isinstance(f, Prop):
        return f.name
    if isinstance(f, _Unary):
        op, inner = _UNARY_TEXT[type(f)], _show(f.arg)
        if isinstance(f.arg, _Binary):
            return f"{op}({inner})"
        return f"{op}{inner}" if op == "!" else f"{op} {inner}"
    if isinstance(f, _Binary):
        parts = [f"({_show(c)})" if isinstance(c, _Binary) else _show(c) for c in f.children]
        return f"{parts[0]} {_BINARY_TEXT[type(f)]} {parts[1]}"
    raise TypeError(f"not a formula: {f!r}")  # pragma: no cover


# -- parser ----------------------------------------------------------------------------------
_TOKEN_RE = re.compile(r"""
    (?P<ws>\s+)
  | (?P<ident>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><->|->|&&|\|\||<>|\[\]|[&|!~()↔→∧∨¬◇□])
""", re.VERBOSE)
_CANON = {"&&": "&", "∧": "&", "||": "|", "∨": "|", "~": "!", "¬": "!", "<>": "F", "◇": "F",
          "[]": "G", "□": "G", "→": "->", "↔": "<->"}
_UNARY = {"!": Not, "X": Next, "N": WeakNext, "F": Eventually, "G": Always}


@dataclass(frozen=True, slots=True)
class _Tok:
    kind: str    # canonical operator text, "ident", or "end"
    text: str    # as written
    column: int  # 1-based


def _tokenize(text: str) -> list[_Tok]:
    toks, i = [], 0
    while i < len(text):
        m = _TOKEN_RE.match(text, i)
        if m is None:
            raise LTLSyntaxError(f"unexpected {text[i]!r}", text, i + 1, text[i])
        if m.lastgroup == "ident":
            word = m.group()
            kind = word if word in KEYWORDS else "ident"
            toks.append(_Tok(kind, word, i + 1))
        elif m.lastgroup == "op":
            toks.append(_Tok(_CANON.get(m.group(), m.group()), m.group(), i + 1))
        i = m.end()
    toks.append(_Tok("end", "", len(text) + 1))
    return toks


MAX_DEPTH = 200  # nesting levels (parentheses and unary operators) a formula may have


class _Parser:
    def __init__(self, text: str):
        self.text, self.toks, self.i, self.depth = text, _tokenize(text), 0, 0

    def enter(self, tok: _Tok) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise LTLSyntaxError(f"formula nested deeper than {MAX_DEPTH} levels", self.text,
                                 tok.column, tok.text)

    def peek(self) -> _Tok:
        return self.toks[self.i]

    def take(self) -> _Tok:
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def error(self, tok: _Tok, expected: str) -> LTLSyntaxError:
        what = "unexpected end of input" if tok.kind == "end" else f"unexpected {tok.text!r}"
        return LTLSyntaxError(f"{what} (expected {expected})", self.text, tok.column, tok.text)

    def formula(self) -> Formula:
        f = self.iff()
        if self.peek().kind != "end":
            tok = self.peek()
            raise LTLSyntaxError(f"unexpected {tok.text!r}", self.text, tok.column, tok.text)
        return f

    def iff(self) -> Formula:
        f = self.implies()
        while self.peek().kind == "<->":
            self.take()
            f = Iff(f, self.implies())
        return f

    def implies(self) -> Formula:
        f = self.disjunction()
        if self.peek().kind == "->":
            self.take()
            return Implies(f, self.implies())
        return f

    def disjunction(self) -> Formula:
        f = self.conjunction()
        while self.peek().kind == "|":
            self.take()
            f = Or(f, self.conjunction())
        return f

    def conjunction(self) -> Formula:
        f = self.until()
        while self.peek().kind == "&":
            self.take()
            f = And(f, self.until())
        return f

    def until(self) -> Formula:
        f = self.unary()
        kind = self.peek().kind
        if kind in ("U", "R"):
            self.take()
            return (Until if kind == "U" else Release)(f, self.until())
        return f

    def unary(self) -> Formula:
        tok = self.peek()
        if tok.kind in _UNARY:
            self.take()
            self.enter(tok)
            f = _UNARY[tok.kind](self.unary())
            self.depth -= 1
            return f
        return self.atom()

    def atom(self) -> Formula:
        tok = self.take()
        if tok.kind == "ident":
            return Prop(tok.text)
        if tok.kind in ("true", "false"):
            return TRUE if tok.kind == "true" else FALSE
        if tok.kind == "(":
            self.enter(tok)
            f = self.iff()
            close = self.take()
            if close.kind != ")":
                raise self.error(close, "')'")
            self.depth -= 1
            return f
        raise self.error(tok, "a proposition, 'true', 'false', a unary operator or '('")


def parse(text: str) -> Formula:
    """Parse LTLf text (ASCII, Spin-style or Unicode operators) into a formula.

    >>> f = parse("F(y1 & F(y2 & F y3))"); str(f)
    'F(y1 & F(y2 & F y3))'
    >>> parse("◇(y1 ∧ ◇(y2 ∧ ◇ y3))") == parse("<>(y1 && <>(y2 && <> y3))") == f
    True
    >>> parse("F(y1 & F y2))")
    Traceback (most recent call last):
    ...
    nwnlib.ltl.syntax.LTLSyntaxError: unexpected ')' at column 13 in "F(y1 & F y2))"
    """
    if not isinstance(text, str):
        raise TypeError(f"expected formula text, got {type(text).__name__}")
    need = 10 * MAX_DEPTH + 500  # about 8 frames per nesting level, plus the caller's
    old = sys.getrecursionlimit()
    if old < need:
        sys.setrecursionlimit(need)
    try:
        return _Parser(text).formula()
    finally:
        if old < need:
            sys.setrecursionlimit(old)
