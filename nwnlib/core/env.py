"""Environments: labelled places, moves with durations, capacities, the team (docs/design.md §2).

The environment is what the paper's robot nets are built from (paper §III-A, Table I): a finite set
of places of a cell decomposition, each carrying atomic propositions (labels), a directed adjacency
with a nominal duration per move, a capacity per place shared by all robots, the team with its
start places, and optional geometry for the low-level simulator (paper §III-C).

The YAML format::

    name: shopping_mall
    places: {p1: [y5], p2: [y6], ...}       # place -> non-empty list of labels
    moves:                                 # [a, b, s]: both directions, s seconds each way
      - [p1, p2, 5]                        # [a, b, s_ab, s_ba]: other return duration
      - [p3, p4, 8, null]                  # s_ba null: one-way move a -> b
    capacity: {default: 5, p9: 4}          # default and per-place overrides
    team: {robots: 4, start: p9}           # or start: {r1: p9, r2: p8, ...}
    geometry:                              # optional, metres in the simulator's world frame
      bounds: [xmin, ymin, xmax, ymax]
      walls: [[x1, y1, x2, y2], ...]       # axis-aligned boxes given by two corners
      goals: {y1: [x, y], ...}             # one target point for every label

Heterogeneous teams add ``classes: {name: {places: [...], duration_factor: f}}`` and list the
robots as ``team: {robots: [{id: 1, class: name, start: p9}, ...]}``.

Places are named ``p<integer>`` and robots ``r<integer>`` because the trajectory log writes them as
such; labels follow the LTLf proposition syntax. Every error is an :class:`EnvFileError` naming the
file and the key path (``moves[3]: unknown place 'p11'``). Environments are immutable.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from ..base.errors import LocatedError

__all__ = [
    "EnvFileError",
    "Environment",
    "Geometry",
    "Robot",
    "RobotClass",
    "available",
    "from_dict",
    "load",
    "YamlFileError",
    "read_yaml",
    "shipped_path",
]

SHIPPED_DIR = Path(__file__).parents[1] / "environments"  # nwnlib/environments
_PLACE_RE = re.compile(r"p(0|[1-9][0-9]*)")
_LABEL_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_KEYWORDS = {"true", "false", "F", "G", "X", "N", "U", "R"}  # LTLf reserved words (docs/design.md §3)


#: a malformed environment: ``str(err)`` is ``"<file>: <key path>: <what was expected>"`` (the
#: package's one located error, :class:`nwnlib.base.errors.LocatedError`).
EnvFileError = LocatedError


@dataclass(frozen=True)
class Geometry:
    """Optional geometry: world bounds, wall boxes normalised to (xmin, ymin, xmax, ymax), goals."""

    bounds: tuple[float, float, float, float]
    walls: tuple[tuple[float, float, float, float], ...]
    goals: Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class RobotClass:
    """A robot class of a heterogeneous team: the places it may use and its duration factor."""

    name: str
    places: frozenset[str]
    duration_factor: float = 1.0


@dataclass(frozen=True)
class Robot:
    """One robot of the team: its integer id (``r<id>`` in logs), class name and start place."""

    id: int
    start: str
    cls: str | None = None


@dataclass(frozen=True, eq=False)
class Environment:
    """An immutable labelled environment (see the module docstring for the file format).

    >>> env = load("shopping_mall")
    >>> env.labels("p3"), env.neighbours("p9"), env.duration("p9", "p6"), env.capacity("p9")
    (frozenset({'y1'}), ('p6', 'p8', 'p10'), 5.0, 5)

    The paper's running mission ``F(y1 & F(y2 & F y3))`` visits y1, y2, y3: places p3, p4, p6.

    >>> [env.places_with("y" + str(i)) for i in (1, 2, 3)]
    [('p3',), ('p4',), ('p6',)]
    """

    name: str
    places: tuple[str, ...]
    place_labels: Mapping[str, frozenset[str]]
    moves: Mapping[tuple[str, str], float]
    capacities: Mapping[str, int]
    robots: tuple[Robot, ...]
    classes: Mapping[str, RobotClass] = field(default_factory=lambda: MappingProxyType({}))
    geometry: Geometry | None = None
    source: str = "<dict>"

    def __post_init__(self) -> None:
        adjacency: dict[str, list[str]] = {p: [] for p in self.places}
        for a, b in self.moves:
            adjacency[a].append(b)
        order = {p: i for i, p in enumerate(self.places)}
        object.__setattr__(self, "_adj", {p: tuple(sorted(n, key=order.__getitem__))
                                          for p, n in adjacency.items()})
        object.__setattr__(self, "_first_label", {p: min(ys, key=natural_key)
                                                  for p, ys in self.place_labels.items()})

    # -- queries ---------------------------------------------------------------------------
    def _check_place(self, place: str) -> None:
        if place not in self.place_labels:
            raise KeyError(f"unknown place {place!r} in environment {self.name!r} "
                           f"(places: {', '.join(self.places)})")

    def neighbours(self, place: str) -> tuple[str, ...]:
        """Places reachable from ``place`` in one move, in file order of the places."""
        self._check_place(place)
        return self._adj[place]  # type: ignore[attr-defined]

    def labels(self, place: str) -> frozenset[str]:
        """The atomic propositions that hold in ``place``."""
        self._check_place(place)
        return self.place_labels[place]

    def duration(self, a: str, b: str) -> float:
        """Nominal duration in seconds of the directed move ``a -> b``."""
        self._check_place(a)
        self._check_place(b)
        try:
            return self.moves[(a, b)]
        except KeyError:
            raise KeyError(f"no move {a} -> {b} in environment {self.name!r} "
                           f"(from {a}: {', '.join(self.neighbours(a)) or 'none'})") from None

    def capacity(self, place: str) -> int:
        """How many robots ``place`` can hold at once (shared by the whole team)."""
        self._check_place(place)
        return self.capacities[place]

    def places_with(self, label: str) -> tuple[str, ...]:
        """The places where ``label`` holds, in file order."""
        return tuple(p for p in self.places if label in self.place_labels[p])

    def goal(self, place: str) -> tuple[float, float]:
        """Target point of ``place``: the goal of its first label in natural order (needs geometry)."""
        self._check_place(place)
        if self.geometry is None:
            raise ValueError(f"environment {self.name!r} ({self.source}) has no geometry")
        return self.geometry.goals[self._first_label[place]]  # type: ignore[attr-defined]

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    @property
    def label_set(self) -> tuple[str, ...]:
        """Every label of the environment, in natural order (y2 before y10)."""
        return tuple(sorted({y for ys in self.place_labels.values() for y in ys}, key=natural_key))

    def directed_moves(self) -> tuple[tuple[str, str, float], ...]:
        """Every directed move ``(a, b, seconds)`` in file order."""
        return tuple((a, b, s) for (a, b), s in self.moves.items())

    @staticmethod
    def place_id(place: str) -> int:
        """The integer the log writes for a place: ``p9`` -> 9."""
        m = _PLACE_RE.fullmatch(place)
        if m is None:
            raise ValueError(f"expected a place name p<integer>, got {place!r}")
        return int(m.group(1))


def natural_key(label: str) -> tuple[str, int, str]:
    """Sort key putting ``y2`` before ``y10``."""
    m = re.fullmatch(r"(.*?)([0-9]+)", label)
    return (m.group(1), int(m.group(2)), label) if m else (label, -1, label)


# -- loading ---------------------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader that rejects duplicate mapping keys instead of keeping the last one."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)  # resolve YAML merge keys (<<) first
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable mapping key {key!r}", key_node.start_mark) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})",
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class YamlFileError(EnvFileError):
    """A YAML file that does not parse: one line, ``FILE: invalid YAML at line L, column C: why``."""


def read_yaml(path: str | Path) -> Any:
    """The YAML document of a file, strictly: safe types only, a duplicate mapping key is an
    error (not the last value silently kept), as are bytes that are not UTF-8. Raises
    :class:`YamlFileError` naming the file, line and column.

    >>> import tempfile; f = Path(tempfile.mkdtemp()) / "a.yaml"
    >>> _ = f.write_text("a: 1\\na: 2\\n")
    >>> read_yaml(f)
    Traceback (most recent call last):
    ...
    nwnlib.core.env.YamlFileError: .../a.yaml: invalid YAML at line 2, column 1: duplicate key 'a' ...
    """
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise YamlFileError(str(path), "", f"not UTF-8 text (byte {exc.start})") from None
    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        why = " ".join(str(x) for x in (getattr(exc, "context", None),
                                        getattr(exc, "problem", None)) if x) or str(exc)
        raise YamlFileError(str(path), "", f"invalid YAML{at}: {why}") from None


def available() -> tuple[str, ...]:
    """Names of the environments shipped with the package.

    >>> "shopping_mall" in available()
    True
    """
    return tuple(sorted(p.stem for p in SHIPPED_DIR.glob("*.yaml")))


def shipped_path(name: str) -> Path:
    """Path of a shipped environment file by name."""
    path = SHIPPED_DIR / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no shipped environment {name!r} (shipped: {', '.join(available())})")
    return path


def load(path: str | Path) -> Environment:
    """Load an environment from a YAML file, or a shipped one by name (``"shopping_mall"``).

    >>> load("shopping_mall").n_robots
    4
    """
    p = Path(path)
    if not p.is_file():
        if isinstance(path, str) and re.fullmatch(r"[A-Za-z0-9_]+", path) and path in available():
            p = shipped_path(path)
        else:
            raise FileNotFoundError(f"environment file {str(path)!r} not found "
                                    f"(shipped environments: {', '.join(available())})")
    source = str(p)
    return from_dict(read_yaml(p), source=source)


def from_dict(data: Any, source: str = "<dict>") -> Environment:
    """Build an environment from the parsed YAML mapping; ``source`` names it in errors."""
    return _Builder(source).build(data)


class _Builder:
    """Validates the parsed YAML, one key path at a time."""

    TOP = {"name", "places", "moves", "capacity", "team", "geometry", "classes"}
    REQUIRED = ("name", "places", "moves", "capacity", "team")

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, message: str) -> EnvFileError:
        return EnvFileError(self.source, key, message)

    def mapping(self, value: Any, key: str, allowed: set[str] | None = None) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a mapping, got {_show(value)}")
        if allowed is not None:
            for k in value:
                if k not in allowed:
                    raise self.fail(f"{key}.{k}" if key else str(k),
                                    f"unknown key (expected one of: {', '.join(sorted(allowed))})")
        return value

    def seq(self, value: Any, key: str) -> list:
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list, got {_show(value)}")
        return value

    def number(self, value: Any, key: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {_show(value)}")
        if positive and value <= 0:
            raise self.fail(key, f"expected a positive number, got {_show(value)}")
        return float(value)

    def count(self, value: Any, key: str, minimum: int = 1) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.fail(key, f"expected an integer >= {minimum}, got {_show(value)}")
        return value

    def place(self, value: Any, key: str, places: Mapping[str, Any]) -> str:
        if not isinstance(value, str) or value not in places:
            raise self.fail(key, f"unknown place {_show(value)} (places: {', '.join(places)})")
        return value

    # -- sections ------------------------------------------------------------------------
    def build(self, data: Any) -> Environment:
        data = self.mapping(data, "", self.TOP)
        for k in self.REQUIRED:
            if k not in data:
                raise self.fail(k, "missing required key")
        name = data["name"]
        if not isinstance(name, str) or not name:
            raise self.fail("name", f"expected a non-empty string, got {_show(name)}")
        labels = self.places(data["places"])
        moves = self.moves(data["moves"], labels)
        capacities = self.capacity(data["capacity"], labels)
        classes = self.classes(data.get("classes"), labels)
        robots = self.team(data["team"], labels, classes)
        occupancy: dict[str, int] = {}
        for r in robots:
            occupancy[r.start] = occupancy.get(r.start, 0) + 1
        for p, n in occupancy.items():
            if n > capacities[p]:
                raise self.fail("team", f"{n} robots start in {p}, over its capacity {capacities[p]}")
        geometry = self.geometry(data["geometry"], labels) if "geometry" in data else None
        return Environment(
            name=name,
            places=tuple(labels),
            place_labels=MappingProxyType({p: frozenset(ys) for p, ys in labels.items()}),
            moves=MappingProxyType(moves),
            capacities=MappingProxyType(capacities),
            robots=robots,
            classes=MappingProxyType(classes),
            geometry=geometry,
            source=self.source,
        )

    def places(self, value: Any) -> dict[str, list[str]]:
        value = self.mapping(value, "places")
        if not value:
            raise self.fail("places", "expected at least one place")
        out: dict[str, list[str]] = {}
        for p, ys in value.items():
            key = f"places.{p}"
            if not isinstance(p, str) or not _PLACE_RE.fullmatch(p):
                raise self.fail(key, "expected a place name p<integer> (the log writes p<id>)")
            ys = self.seq(ys, key)
            if not ys:
                raise self.fail(key, "a place needs at least one label")
            for i, y in enumerate(ys):
                if not isinstance(y, str) or not _LABEL_RE.fullmatch(y) or y in _KEYWORDS:
                    raise self.fail(f"{key}[{i}]", f"expected a label name [A-Za-z_][A-Za-z0-9_]* "
                                                   f"that is not an LTLf keyword, got {_show(y)}")
            if len(set(ys)) != len(ys):
                raise self.fail(key, f"duplicate label in {ys}")
            out[p] = list(ys)
        return out

    def moves(self, value: Any, places: Mapping[str, Any]) -> dict[tuple[str, str], float]:
        value = self.seq(value, "moves")
        out: dict[tuple[str, str], float] = {}
        for i, m in enumerate(value):
            key = f"moves[{i}]"
            m = self.seq(m, key)
            if len(m) not in (3, 4):
                raise self.fail(key, f"expected [a, b, seconds] or [a, b, s_ab, s_ba], got {m}")
            a = self.place(m[0], f"{key}[0]", places)
            b = self.place(m[1], f"{key}[1]", places)
            if a == b:
                raise self.fail(key, f"a move needs two different places, got {a} -> {b}")
            forward = self.number(m[2], f"{key}[2]", positive=True)
            back = forward if len(m) == 3 else (
                None if m[3] is None else self.number(m[3], f"{key}[3]", positive=True))
            for edge, s in (((a, b), forward), ((b, a), back)):
                if s is None:
                    continue
                if edge in out:
                    raise self.fail(key, f"duplicate move {edge[0]} -> {edge[1]}")
                out[edge] = s
        return out

    def capacity(self, value: Any, places: Mapping[str, Any]) -> dict[str, int]:
        value = self.mapping(value, "capacity", {"default", *places})
        if "default" not in value:
            raise self.fail("capacity.default", "missing required key")
        default = self.count(value["default"], "capacity.default")
        return {p: self.count(value.get(p, default), f"capacity.{p}") for p in places}

    def classes(self, value: Any, places: Mapping[str, Any]) -> dict[str, RobotClass]:
        if value is None:
            return {}
        value = self.mapping(value, "classes")
        out = {}
        for name, spec in value.items():
            key = f"classes.{name}"
            spec = self.mapping(spec, key, {"places", "duration_factor"})
            if "places" not in spec:
                raise self.fail(f"{key}.places", "missing required key")
            ps = frozenset(self.place(p, f"{key}.places[{i}]", places)
                           for i, p in enumerate(self.seq(spec["places"], f"{key}.places")))
            factor = self.number(spec.get("duration_factor", 1.0), f"{key}.duration_factor",
                                 positive=True)
            out[str(name)] = RobotClass(str(name), ps, factor)
        return out

    def team(self, value: Any, places: Mapping[str, Any],
             classes: Mapping[str, RobotClass]) -> tuple[Robot, ...]:
        value = self.mapping(value, "team", {"robots", "start"})
        if "robots" not in value:
            raise self.fail("team.robots", "missing required key")
        robots = value["robots"]
        if isinstance(robots, list):
            return self.robot_list(robots, value, places, classes)
        n = self.count(robots, "team.robots")
        if classes:
            raise self.fail("team.robots", "with classes, list the robots as {id, class, start}")
        if "start" not in value:
            raise self.fail("team.start", "missing required key")
        start = value["start"]
        if isinstance(start, dict):
            expected = {f"r{i}" for i in range(1, n + 1)}
            if set(start) != expected:
                raise self.fail("team.start", f"expected exactly the robots "
                                              f"{', '.join(sorted(expected, key=natural_key))}, "
                                              f"got {', '.join(map(str, start))}")
            return tuple(Robot(i, self.place(start[f"r{i}"], f"team.start.r{i}", places))
                         for i in range(1, n + 1))
        p = self.place(start, "team.start", places)
        return tuple(Robot(i, p) for i in range(1, n + 1))

    def robot_list(self, robots: list, team: dict, places: Mapping[str, Any],
                   classes: Mapping[str, RobotClass]) -> tuple[Robot, ...]:
        if "start" in team:
            raise self.fail("team.start", "give each listed robot its own start")
        if not robots:
            raise self.fail("team.robots", "expected at least one robot")
        out: list[Robot] = []
        for i, spec in enumerate(robots):
            key = f"team.robots[{i}]"
            spec = self.mapping(spec, key, {"id", "class", "start"})
            for k in ("id", "start"):
                if k not in spec:
                    raise self.fail(f"{key}.{k}", "missing required key")
            rid = self.count(spec["id"], f"{key}.id", minimum=0)
            if any(r.id == rid for r in out):
                raise self.fail(f"{key}.id", f"duplicate robot id {rid}")
            start = self.place(spec["start"], f"{key}.start", places)
            cls = spec.get("class")
            if cls is not None:
                if cls not in classes:
                    raise self.fail(f"{key}.class", f"unknown class {_show(cls)} "
                                                    f"(classes: {', '.join(classes) or 'none'})")
                if start not in classes[cls].places:
                    raise self.fail(f"{key}.start", f"class {cls!r} may not use {start}")
            elif classes:
                raise self.fail(f"{key}.class", "missing required key (the team has classes)")
            out.append(Robot(rid, start, cls))
        return tuple(out)

    def geometry(self, value: Any, labels: Mapping[str, list[str]]) -> Geometry:
        value = self.mapping(value, "geometry", {"bounds", "walls", "goals"})
        for k in ("bounds", "walls", "goals"):
            if k not in value:
                raise self.fail(f"geometry.{k}", "missing required key")
        bounds = self.box(value["bounds"], "geometry.bounds", ordered=True)
        walls = tuple(self.box(w, f"geometry.walls[{i}]")
                      for i, w in enumerate(self.seq(value["walls"], "geometry.walls")))
        goals_in = self.mapping(value["goals"], "geometry.goals")
        used = {y for ys in labels.values() for y in ys}
        goals = {}
        for y, pt in goals_in.items():
            key = f"geometry.goals.{y}"
            if y not in used:
                raise self.fail(key, f"label {_show(y)} is on no place")
            pt = self.seq(pt, key)
            if len(pt) != 2:
                raise self.fail(key, f"expected a point [x, y], got {pt}")
            x, yy = (self.number(c, f"{key}[{j}]") for j, c in enumerate(pt))
            if not (bounds[0] <= x <= bounds[2] and bounds[1] <= yy <= bounds[3]):
                raise self.fail(key, f"point {pt} lies outside bounds {list(bounds)}")
            goals[y] = (x, yy)
        missing = sorted(used - set(goals), key=natural_key)
        if missing:
            raise self.fail("geometry.goals", f"missing a goal point for {', '.join(missing)}")
        return Geometry(bounds, walls, MappingProxyType(goals))

    def box(self, value: Any, key: str, ordered: bool = False) -> tuple[float, float, float, float]:
        value = self.seq(value, key)
        if len(value) != 4:
            raise self.fail(key, f"expected [x1, y1, x2, y2], got {value}")
        x1, y1, x2, y2 = (self.number(c, f"{key}[{j}]") for j, c in enumerate(value))
        if ordered and not (x1 < x2 and y1 < y2):
            raise self.fail(key, f"expected xmin < xmax and ymin < ymax, got {value}")
        if x1 == x2 or y1 == y2:
            raise self.fail(key, f"expected a box of non-zero area, got {value}")
        return (min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2))


def _show(value: Any) -> str:
    return repr(value) if isinstance(value, str) else f"{value!r} ({type(value).__name__})"
