"""Place/transition nets: immutable structure, firing as a pure function, PNML (paper §III-A).

The robot nets and the specification net of the Nets-within-Nets model (docs/design.md §4) are P/T
nets; this module holds what they share, in the style of pm4py's ``obj.py``/``semantics.py``:
``PetriNet`` is immutable data, ``enabled``/``fire`` compute, ``Marking`` is hashable. Nets
export to and import from PNML (the ISO/IEC 15909-2 P/T grammar) so Renew, pm4py or other tools
open them; each transition's ``data`` (a move's duration, a guard's cube) travels in a
``toolspecific`` element of tool ``nwnlib``. This module imports nothing else of the project but
the floor's atomic writer (:mod:`nwnlib.base.files`).
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from ..base.files import write_text_atomic

__all__ = [
    "Marking", "NotEnabledError", "PNMLError", "PetriNet", "Transition", "enabled", "fire",
    "fire_sequence", "from_pnml", "is_enabled", "read_pnml", "to_dot", "to_pnml", "write_pnml",
]

PNML_NS = "http://www.pnml.org/version-2009/grammar/pnml"
PTNET_TYPE = "http://www.pnml.org/version-2009/grammar/ptnet"
_ID_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_DIGITS = re.compile(r"[0-9]+")


class Marking(tuple):
    """A hashable marking: sorted ``(place, tokens)`` pairs with tokens > 0.

    >>> m = Marking({"p9": 1, "p1": 0}); m["p9"], m["p1"], m
    (1, 0, {p9: 1})
    """

    __slots__ = ()

    def __new__(cls, tokens: Mapping[str, int] | Iterable[tuple[str, int]] = ()) -> Marking:
        items = tokens.items() if isinstance(tokens, Mapping) else tokens
        pairs: dict[str, int] = {}
        for p, n in items:
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ValueError(f"token count for {p!r} must be an integer >= 0, got {n!r}")
            pairs[p] = pairs.get(p, 0) + n
        return super().__new__(cls, sorted((p, n) for p, n in pairs.items() if n))

    def __getitem__(self, place):  # type: ignore[override]
        if isinstance(place, str):
            for p, n in tuple.__iter__(self):
                if p == place:
                    return n
            return 0
        return tuple.__getitem__(self, place)

    def __contains__(self, place: object) -> bool:
        """Whether ``place`` holds a token (``"p9" in marking``)."""
        return isinstance(place, str) and self[place] > 0

    def as_dict(self) -> dict[str, int]:
        return dict(tuple.__iter__(self))

    def __repr__(self) -> str:
        return "{" + ", ".join(f"{p}: {n}" for p, n in tuple.__iter__(self)) + "}"


@dataclass(frozen=True)
class Transition:
    """A transition: its identifier, an optional label (the activity tools display), and data."""

    name: str
    label: str | None = None
    data: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

    def __hash__(self) -> int:
        return hash((self.name, self.label, tuple(sorted(self.data.items()))))


@dataclass(frozen=True, eq=False)
class PetriNet:
    """An immutable P/T net: places, transitions, weighted input (``pre``) and output (``post``)
    arcs per transition name, and the initial marking."""

    name: str
    places: tuple[str, ...]
    transitions: tuple[Transition, ...]
    pre: Mapping[str, Mapping[str, int]]
    post: Mapping[str, Mapping[str, int]]
    initial: Marking = field(default_factory=Marking)

    def __post_init__(self) -> None:
        names = [t.name for t in self.transitions]
        if len(set(names)) != len(names):
            raise ValueError(f"net {self.name!r}: duplicate transition names")
        if len(set(self.places)) != len(self.places):
            raise ValueError(f"net {self.name!r}: duplicate place names")
        both = sorted(set(self.places) & set(names))
        if both:
            raise ValueError(f"net {self.name!r}: {both[0]!r} names both a place and a transition")
        known = set(self.places)
        for arcs_name, arcs in (("pre", self.pre), ("post", self.post)):
            for t, weights in arcs.items():
                if t not in names:
                    raise ValueError(f"net {self.name!r}: {arcs_name} arcs of unknown transition {t!r}")
                for p, w in weights.items():
                    if p not in known:
                        raise ValueError(f"net {self.name!r}: arc {t} - {p} to unknown place {p!r}")
                    if isinstance(w, bool) or not isinstance(w, int) or w < 1:
                        raise ValueError(f"net {self.name!r}: arc {t} - {p} weight {w!r} is not >= 1")
        for p, _ in tuple.__iter__(self.initial):
            if p not in known:
                raise ValueError(f"net {self.name!r}: initial marking on unknown place {p!r}")
        object.__setattr__(self, "_by_name", {t.name: t for t in self.transitions})

    def transition(self, name: str) -> Transition:
        try:
            return self._by_name[name]  # type: ignore[attr-defined]
        except KeyError:
            raise KeyError(f"net {self.name!r} has no transition {name!r}") from None

    @staticmethod
    def build(name: str, places: Iterable[str],
              arcs: Iterable[tuple[Transition, Mapping[str, int], Mapping[str, int]]],
              initial: Mapping[str, int] | None = None) -> PetriNet:
        """Build a net from ``(transition, inputs, outputs)`` triples."""
        ts, pre, post = [], {}, {}
        for t, inputs, outputs in arcs:
            ts.append(t)
            pre[t.name] = MappingProxyType(dict(inputs))
            post[t.name] = MappingProxyType(dict(outputs))
        return PetriNet(name, tuple(places), tuple(ts), MappingProxyType(pre),
                        MappingProxyType(post), Marking(initial or {}))


class NotEnabledError(ValueError):
    """Firing a transition that is not enabled; the message names the transition and marking."""


def _name(t: Transition | str) -> str:
    return t if isinstance(t, str) else t.name


def is_enabled(net: PetriNet, marking: Marking, t: Transition | str) -> bool:
    """Whether ``t`` may fire in ``marking`` (every input place holds the arc weight)."""
    name = _name(t)
    net.transition(name)
    return all(marking[p] >= w for p, w in net.pre.get(name, {}).items())


def enabled(net: PetriNet, marking: Marking) -> tuple[Transition, ...]:
    """The transitions enabled in ``marking``, in net order.

    >>> net = PetriNet.build("r", ["p1", "p2"], [(Transition("t12"), {"p1": 1}, {"p2": 1})], {"p1": 1})
    >>> [t.name for t in enabled(net, net.initial)], fire(net, net.initial, "t12")
    (['t12'], {p2: 1})
    """
    return tuple(t for t in net.transitions if is_enabled(net, marking, t))


def fire(net: PetriNet, marking: Marking, t: Transition | str) -> Marking:
    """The marking after firing ``t``; raises :class:`NotEnabledError` if it is not enabled."""
    name = _name(t)
    if not is_enabled(net, marking, name):
        need = ", ".join(f"{p} >= {w}" for p, w in net.pre.get(name, {}).items())
        raise NotEnabledError(f"transition {name!r} not enabled in marking {marking!r} "
                              f"of net {net.name!r} (needs {need})")
    tokens = marking.as_dict()
    for p, w in net.pre.get(name, {}).items():
        tokens[p] -= w
    for p, w in net.post.get(name, {}).items():
        tokens[p] = tokens.get(p, 0) + w
    return Marking(tokens)


def fire_sequence(net: PetriNet, sequence: Iterable[Transition | str],
                  marking: Marking | None = None) -> list[Marking]:
    """The markings after each transition of ``sequence`` from ``marking`` (default: initial)."""
    m = net.initial if marking is None else marking
    out = []
    for t in sequence:
        m = fire(net, m, t)
        out.append(m)
    return out


def to_dot(net: PetriNet, marking: Marking | None = None, rankdir: str = "LR") -> str:
    """Graphviz DOT source of the net: places as circles with their tokens, transitions as boxes
    labelled with their label (and ``data``), weighted arcs.

    >>> net = PetriNet.build("r", ["p1", "p2"], [(Transition("t12"), {"p1": 1}, {"p2": 1})], {"p1": 1})
    >>> "p1 [shape=circle" in to_dot(net)
    True
    """
    m = net.initial if marking is None else marking
    out = [f'digraph "{net.name}" {{', f"  rankdir={rankdir};",
           '  node [fontname="Helvetica", fontsize=10]; edge [fontname="Helvetica", fontsize=9];']
    for p in net.places:
        tokens = m[p]
        label = p if not tokens else f"{p}\\n{'●' * tokens if tokens <= 3 else tokens}"
        out.append(f'  {p} [shape=circle, label="{label}"];')
    for t in net.transitions:
        text = t.label if t.label is not None else t.name
        extra = "\\n".join(f"{k}={v}" for k, v in t.data.items()
                             if k not in ("guard", "source", "target"))
        label = text + ("\\n" + extra if extra else "")
        out.append(f'  "{t.name}" [shape=box, height=0.2, label="{_dot_escape(label)}"];')
    for t in net.transitions:
        for p, w in net.pre.get(t.name, {}).items():
            out.append(f'  {p} -> "{t.name}"' + (f' [label="{w}"]' if w > 1 else "") + ";")
        for p, w in net.post.get(t.name, {}).items():
            out.append(f'  "{t.name}" -> {p}' + (f' [label="{w}"]' if w > 1 else "") + ";")
    out.append("}")
    return "\n".join(out) + "\n"


def _dot_escape(text: str) -> str:
    return text.replace('"', '\\"')


# -- PNML ------------------------------------------------------------------------------------
class PNMLError(ValueError):
    """A PNML document this reader does not accept; the message names the element."""


def _xml_id(name: str) -> str:
    if not _ID_RE.fullmatch(name):
        raise ValueError(f"{name!r} is not usable as a PNML id ([A-Za-z_][A-Za-z0-9_.-]*)")
    return name


def _text(parent: ET.Element, tag: str, value: str) -> None:
    ET.SubElement(ET.SubElement(parent, tag), "text").text = value


def to_pnml(net: PetriNet) -> str:
    """The net as a PNML P/T document (one page; arcs carry their weight as inscription)."""
    root = ET.Element("pnml", xmlns=PNML_NS)
    n = ET.SubElement(root, "net", id=_xml_id(net.name), type=PTNET_TYPE)
    _text(n, "name", net.name)
    page = ET.SubElement(n, "page", id="page0")
    for p in net.places:
        el = ET.SubElement(page, "place", id=_xml_id(p))
        _text(el, "name", p)
        if net.initial[p]:
            _text(el, "initialMarking", str(net.initial[p]))
    for t in net.transitions:
        el = ET.SubElement(page, "transition", id=_xml_id(t.name))
        _text(el, "name", t.label if t.label is not None else t.name)
        if t.data:
            tool = ET.SubElement(el, "toolspecific", tool="nwnlib", version="1")
            for k, v in t.data.items():
                ET.SubElement(tool, "data", key=str(k), value=str(v))
    used = {net.name, "page0", *net.places, *(t.name for t in net.transitions)}
    k = 0
    for t in net.transitions:
        for src, dst, w in ([(p, t.name, w) for p, w in net.pre.get(t.name, {}).items()]
                            + [(t.name, p, w) for p, w in net.post.get(t.name, {}).items()]):
            while f"a{k}" in used:  # ids are unique across the document (ISO/IEC 15909-2)
                k += 1
            arc = ET.SubElement(page, "arc", id=f"a{k}", source=src, target=dst)
            _text(arc, "inscription", str(w))
            k += 1
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child_text(el: ET.Element, tag: str) -> str | None:
    for c in el:
        if _local(c.tag) == tag:
            for cc in c:
                if _local(cc.tag) == "text":
                    return (cc.text or "").strip()
    return None


def from_pnml(text: str, source: str = "<pnml>") -> PetriNet:
    """Read a PNML P/T net (the first net of the document; all its pages)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise PNMLError(f"{source}: not XML: {exc}") from None
    nets = [el for el in root.iter() if _local(el.tag) == "net"]
    if not nets:
        raise PNMLError(f"{source}: no <net> element")
    net_el = nets[0]
    name = _child_text(net_el, "name") or net_el.get("id") or "net"
    places, marking, transitions, pre, post = [], {}, [], {}, {}
    ids: dict[str, str] = {}
    for el in net_el.iter():
        tag = _local(el.tag)
        if tag == "place":
            pid = el.get("id")
            if pid is None:
                raise PNMLError(f"{source}: <place> without id")
            places.append(pid)
            ids[pid] = "place"
            m = _child_text(el, "initialMarking")
            if m:
                if not _DIGITS.fullmatch(m):
                    raise PNMLError(f"{source}: place {pid!r}: initialMarking {m!r} is not an integer")
                marking[pid] = int(m)
        elif tag == "transition":
            tid = el.get("id")
            if tid is None:
                raise PNMLError(f"{source}: <transition> without id")
            data = {}
            for tool in el:
                if _local(tool.tag) == "toolspecific" and tool.get("tool") == "nwnlib":
                    data = {d.get("key"): d.get("value") for d in tool if _local(d.tag) == "data"}
            label = _child_text(el, "name")
            transitions.append(Transition(tid, None if label == tid else label,
                                          MappingProxyType(data)))
            ids[tid] = "transition"
            pre[tid], post[tid] = {}, {}
    for el in net_el.iter():
        if _local(el.tag) != "arc":
            continue
        src, dst = el.get("source"), el.get("target")
        w_text = _child_text(el, "inscription") or "1"
        if not _DIGITS.fullmatch(w_text) or int(w_text) < 1:
            raise PNMLError(f"{source}: arc {el.get('id')!r}: weight {w_text!r} is not an integer >= 1")
        kinds = (ids.get(src), ids.get(dst))
        if kinds == ("place", "transition"):
            pre[dst][src] = pre[dst].get(src, 0) + int(w_text)
        elif kinds == ("transition", "place"):
            post[src][dst] = post[src].get(dst, 0) + int(w_text)
        else:
            raise PNMLError(f"{source}: arc {el.get('id')!r} from {src!r} to {dst!r} does not join "
                            "a place and a transition of the net")
    return PetriNet(name, tuple(places), tuple(transitions),
                    MappingProxyType({t: MappingProxyType(a) for t, a in pre.items()}),
                    MappingProxyType({t: MappingProxyType(a) for t, a in post.items()}),
                    Marking(marking))


def write_pnml(net: PetriNet, path: str | os.PathLike) -> None:
    """Write the net's PNML atomically (temp file + rename, :mod:`nwnlib.base.files`)."""
    write_text_atomic(path, to_pnml(net))


def read_pnml(path: str | os.PathLike) -> PetriNet:
    """Read a PNML file."""
    return from_pnml(Path(path).read_text(encoding="utf-8"), str(path))
