"""Tests of :mod:`nwnlib.core.env`: the environment YAML format of docs/design.md §2.

The ShoppingMall oracle below (labels, moves, durations, goals) is hand-typed from docs/design.md §2,
and the walls come from ``tests/data/env/mall_walls.csv`` (a copy of the project's
``data/mall_walls.csv``), so neither is read from the shipped YAML file under test. The bad-input
cases mutate a valid environment dict, dump it to a temporary file and check that the loader
names the file and the key path of the error.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
from collections import deque
from pathlib import Path

import pytest
import yaml

from nwnlib import env as envmod
from nwnlib.core.env import EnvFileError, Environment, Robot, available, from_dict, load, shipped_path

DATA = Path(__file__).parent / "data" / "env"

# -- the ShoppingMall oracle (docs/design.md §2) ---------------------------------------------------
MALL_LABELS = {"p1": "y5", "p2": "y6", "p3": "y1", "p4": "y2", "p5": "y7",
               "p6": "y3", "p7": "y9", "p8": "y8", "p9": "y4", "p10": "y10"}
MALL_MOVES = {("p1", "p2"): 5, ("p1", "p3"): 7, ("p2", "p4"): 7, ("p3", "p4"): 8, ("p3", "p5"): 4,
              ("p3", "p6"): 9, ("p4", "p6"): 9, ("p4", "p7"): 4, ("p5", "p6"): 6, ("p5", "p8"): 7,
              ("p6", "p7"): 6, ("p6", "p9"): 5, ("p7", "p10"): 7, ("p8", "p9"): 6, ("p9", "p10"): 6}
MALL_GOALS = {"y1": (-.35, .45), "y2": (.35, .45), "y3": (0, 0), "y4": (0, -.65),
              "y5": (-.45, .75), "y6": (.45, .75), "y7": (-.5, -.15), "y8": (-.5, -.55),
              "y9": (.5, -.15), "y10": (.5, -.55)}


@pytest.fixture(scope="module")
def mall() -> Environment:
    return load("shopping_mall")


def mall_walls_csv() -> list[tuple[float, float, float, float]]:
    with open(DATA / "mall_walls.csv", newline="") as f:
        rows = [tuple(float(r[k]) for k in ("x1", "y1", "x2", "y2")) for r in csv.DictReader(f)]
    return [(min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2)) for x1, y1, x2, y2 in rows]


# -- the shipped mall ---------------------------------------------------------------------------
def test_mall_loads_by_name_and_by_path(mall):
    by_path = load(shipped_path("shopping_mall"))
    by_str_path = load(str(shipped_path("shopping_mall")))
    assert mall.name == "shopping_mall"
    for other in (by_path, by_str_path):
        assert other.places == mall.places
        assert dict(other.place_labels) == dict(mall.place_labels)
        assert dict(other.moves) == dict(mall.moves)
        assert other.robots == mall.robots
        assert other.geometry == mall.geometry
    assert Path(mall.source) == shipped_path("shopping_mall")


def test_mall_places_and_labels(mall):
    assert mall.places == tuple(f"p{i}" for i in range(1, 11))
    for p, y in MALL_LABELS.items():
        assert mall.labels(p) == frozenset({y})
        assert mall.places_with(y) == (p,)
    assert mall.label_set == tuple(f"y{i}" for i in range(1, 11))


def test_mall_moves_are_symmetric_with_design_durations(mall):
    expected = {**MALL_MOVES, **{(b, a): s for (a, b), s in MALL_MOVES.items()}}
    assert len(expected) == 30
    assert dict(mall.moves) == expected
    assert len(mall.directed_moves()) == 30
    for (a, b), s in MALL_MOVES.items():
        assert mall.duration(a, b) == mall.duration(b, a) == s


def test_mall_neighbours_match_adjacency(mall):
    for p in mall.places:
        expected = {b for a, b in MALL_MOVES if a == p} | {a for a, b in MALL_MOVES if b == p}
        assert set(mall.neighbours(p)) == expected
        assert len(mall.neighbours(p)) == len(expected)
    assert mall.neighbours("p9") == ("p6", "p8", "p10")  # file order of the places


def test_mall_capacity_and_team(mall):
    assert all(mall.capacity(p) == 5 for p in mall.places)
    assert mall.n_robots == 4
    assert mall.robots == tuple(Robot(i, "p9") for i in range(1, 5))
    assert mall.classes == {}


def test_mall_geometry(mall):
    g = mall.geometry
    assert g is not None
    assert g.goals.keys() == MALL_GOALS.keys()
    for y, pt in MALL_GOALS.items():
        assert g.goals[y] == pytest.approx(pt)
    walls = mall_walls_csv()
    assert len(walls) == 24
    assert len(g.walls) == 24
    for got, want in zip(g.walls, walls, strict=True):
        assert got == pytest.approx(want)
        assert got[0] < got[2] and got[1] < got[3]
    xmin, ymin, xmax, ymax = g.bounds
    for y, (x, yy) in g.goals.items():
        assert xmin <= x <= xmax and ymin <= yy <= ymax, y
        for w in g.walls:
            assert not (w[0] <= x <= w[2] and w[1] <= yy <= w[3]), (y, w)
    for p, y in MALL_LABELS.items():
        assert mall.goal(p) == pytest.approx(MALL_GOALS[y])


def test_mall_graph_is_connected(mall):
    seen, todo = {"p9"}, deque(["p9"])
    while todo:
        for q in mall.neighbours(todo.popleft()):
            if q not in seen:
                seen.add(q)
                todo.append(q)
    assert seen == set(mall.places)


def test_available_and_place_id():
    assert "shopping_mall" in available()
    assert Environment.place_id("p9") == 9
    assert Environment.place_id("p10") == 10
    with pytest.raises(ValueError):
        Environment.place_id("q9")


# -- immutability and query errors ----------------------------------------------------------------
def test_environment_is_frozen(mall):
    with pytest.raises(dataclasses.FrozenInstanceError):
        mall.name = "other"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        mall.geometry.bounds = (0, 0, 1, 1)  # type: ignore[misc, union-attr]
    with pytest.raises(dataclasses.FrozenInstanceError):
        mall.robots[0].start = "p1"  # type: ignore[misc]
    mappings = [mall.moves, mall.place_labels, mall.capacities, mall.classes, mall.geometry.goals]
    for m in mappings:
        with pytest.raises(TypeError):
            m["p1"] = 1  # type: ignore[index]
    with pytest.raises(TypeError):
        del mall.moves[("p1", "p2")]  # type: ignore[attr-defined]
    assert mall.duration("p1", "p2") == 5


def test_query_errors_name_the_place_or_move(mall):
    with pytest.raises(KeyError) as exc:
        mall.labels("p11")
    assert "p11" in exc.value.args[0]
    with pytest.raises(KeyError) as exc:
        mall.duration("p1", "p9")
    assert "p1 -> p9" in exc.value.args[0]
    for query in (mall.neighbours, mall.capacity, mall.goal):
        with pytest.raises(KeyError, match="p11"):
            query("p11")


# -- bad inputs -----------------------------------------------------------------------------------
def _walk(d, path: str):
    *head, last = [int(k) if k.isdigit() else k for k in path.split(".")]
    for k in head:
        d = d[k]
    return d, last


def put(path: str, value):
    def mutate(d):
        parent, last = _walk(d, path)
        parent[last] = copy.deepcopy(value)  # cases must not share (and mutate) values
    return mutate


def add(path: str, value):
    def mutate(d):
        parent, last = _walk(d, path)
        parent[last].append(copy.deepcopy(value))
    return mutate


def drop(path: str):
    def mutate(d):
        parent, last = _walk(d, path)
        del parent[last]
    return mutate


def chain(*mutations):
    def mutate(d):
        for m in mutations:
            m(d)
    return mutate


def mall_dict() -> dict:
    return yaml.safe_load(shipped_path("shopping_mall").read_text(encoding="utf-8"))


HETERO = chain(put("classes", {"a": {"places": ["p8", "p9"], "duration_factor": 2}}),
               put("team", {"robots": [{"id": 1, "class": "a", "start": "p9"}]}))

BAD = [  # (mutation, expected key path, expected message fragment)
    (put("colour", "red"), "colour", "unknown key"),
    *[(drop(k), k, "missing required key") for k in ("name", "places", "moves", "capacity", "team")],
    (put("places.q1", ["y11"]), "places.q1", "p<integer>"),
    (put("places.p01", ["y11"]), "places.p01", "p<integer>"),
    (put("places.p1", []), "places.p1", "at least one label"),
    (put("places.p1", None), "places.p1", "expected a list"),
    (put("places.p1", ["F"]), "places.p1[0]", "LTLf keyword"),
    (put("places.p1", ["y5", "true"]), "places.p1[1]", "LTLf keyword"),
    (put("places.p1", ["U"]), "places.p1[0]", "LTLf keyword"),
    (put("places.p1", ["1y"]), "places.p1[0]", "label name"),
    (put("places.p1", ["y-5"]), "places.p1[0]", "label name"),
    (put("places.p1", [5]), "places.p1[0]", "label name"),
    (put("places.p1", ["y5", "y5"]), "places.p1", "duplicate label"),
    (put("moves.3.1", "p11"), "moves[3][1]", "unknown place 'p11'"),
    (put("moves.0.0", "p11"), "moves[0][0]", "unknown place 'p11'"),
    (put("moves.2", ["p2", "p2", 5]), "moves[2]", "two different places"),
    (put("moves.2", ["p2", "p4"]), "moves[2]", "expected [a, b, seconds]"),
    (put("moves.2", ["p2", "p4", 1, 2, 3]), "moves[2]", "expected [a, b, seconds]"),
    (put("moves.2", "p2"), "moves[2]", "expected a list"),
    (put("moves.4.2", -3), "moves[4][2]", "positive number"),
    (put("moves.4.2", 0), "moves[4][2]", "positive number"),
    (put("moves.4", ["p3", "p4", 8, 0]), "moves[4][3]", "positive number"),
    (put("moves.4.2", "8"), "moves[4][2]", "finite number"),
    (put("moves.4.2", True), "moves[4][2]", "finite number"),
    (put("moves.4.2", float("inf")), "moves[4][2]", "finite number"),
    (put("moves.1", ["p2", "p1", 5]), "moves[1]", "duplicate move p2 -> p1"),
    (put("capacity", {"p1": 3}), "capacity.default", "missing required key"),
    (put("capacity.default", 0), "capacity.default", "integer >= 1"),
    (put("capacity.default", -2), "capacity.default", "integer >= 1"),
    (put("capacity.p9", 0), "capacity.p9", "integer >= 1"),
    (put("capacity.p11", 3), "capacity.p11", "unknown key"),
    (put("team.robots", 0), "team.robots", "integer >= 1"),
    (put("team.start", "p11"), "team.start", "unknown place 'p11'"),
    (chain(put("team.robots", 5), put("capacity.default", 4)), "team", "over its capacity 4"),
    (put("team.start", {"r1": "p1", "r2": "p2", "r3": "p3"}), "team.start", "expected exactly"),
    (put("team.start", {f"r{i}": "p1" for i in range(1, 6)}), "team.start", "expected exactly"),
    (put("geometry.goals", {f"y{i}": [0, 0] for i in range(1, 10)}), "geometry.goals", "y10"),
    (put("geometry.goals.y99", [0, 0]), "geometry.goals.y99", "on no place"),
    (put("geometry.goals.y1", [5, 0]), "geometry.goals.y1", "outside bounds"),
    (put("geometry.goals.y1", [0, 0, 0]), "geometry.goals.y1", "expected a point"),
    (put("geometry.walls.0", [0, 0, 0, 1]), "geometry.walls[0]", "non-zero area"),
    (put("geometry.walls.0", [0, 0, 1]), "geometry.walls[0]", "expected [x1, y1, x2, y2]"),
    (put("geometry.bounds", [0.85, -0.9, -0.85, 1.0]), "geometry.bounds", "xmin < xmax"),
    (drop("geometry.goals"), "geometry.goals", "missing required key"),
    (chain(HETERO, put("team.robots.0.class", "b")), "team.robots[0].class", "unknown class 'b'"),
    (chain(HETERO, put("team.robots.0.start", "p1")), "team.robots[0].start", "may not use p1"),
    (chain(HETERO, add("team.robots", {"id": 1, "class": "a", "start": "p8"})),
     "team.robots[1].id", "duplicate robot id 1"),
    (chain(HETERO, put("team.start", "p9")), "team.start", "own start"),
    (chain(HETERO, drop("team.robots.0.class")), "team.robots[0].class", "missing required key"),
    (chain(HETERO, put("team.robots", 4)), "team.robots", "list the robots"),
    (chain(HETERO, put("classes.a.places", ["p11"])), "classes.a.places[0]", "unknown place"),
    (chain(HETERO, put("classes.a.duration_factor", 0)), "classes.a.duration_factor", "positive"),
]


@pytest.mark.parametrize(("mutation", "key", "fragment"), BAD,
                         ids=[f"{i}-{k}" for i, (_, k, _) in enumerate(BAD)])
def test_bad_input_names_file_and_key(tmp_path, mutation, key, fragment):
    data = mall_dict()
    mutation(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    with pytest.raises(EnvFileError) as exc:
        load(path)
    err = exc.value
    assert isinstance(err, ValueError)
    assert (err.source, err.key) == (str(path), key)
    assert str(err).startswith(f"{path}: {key}: ")
    assert fragment in str(err)


def test_bad_example_message_of_the_brief(tmp_path):
    data = mall_dict()
    data["moves"][3][1] = "p11"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    with pytest.raises(EnvFileError, match=r"moves\[3\]\[1\]: unknown place 'p11'"):
        load(path)


def test_from_dict_errors_name_the_source():
    with pytest.raises(EnvFileError) as exc:
        from_dict({**mall_dict(), "moves": [["p1", "p1", 3]]}, source="mine.yaml")
    assert str(exc.value).startswith("mine.yaml: moves[0]: ")
    with pytest.raises(EnvFileError, match="expected a mapping"):
        from_dict([1, 2])


def test_duplicate_yaml_key_is_rejected_with_lines(tmp_path):
    text = shipped_path("shopping_mall").read_text(encoding="utf-8")
    lines = text.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("capacity:")) + 1
    lines.insert(first, "capacity: {default: 4}")  # becomes line first + 1 (1-based)
    path = tmp_path / "dup.yaml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(EnvFileError) as exc:
        load(path)
    msg = str(exc.value)
    assert str(path) in msg
    assert "duplicate key 'capacity'" in msg
    assert f"first at line {first}" in msg
    assert f"line {first + 1}" in msg


def test_duplicate_nested_yaml_key_is_rejected(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: m\nplaces: {p1: [y1], p1: [y2]}\n", encoding="utf-8")
    with pytest.raises(EnvFileError, match="duplicate key 'p1'"):
        load(path)


@pytest.mark.parametrize("text", ["name: m\nplaces: {p1: [y1]\n", "name: [m\n", "a: b: c\n",
                                  "{[a, b]: 1}\n"])
def test_invalid_yaml_is_an_env_file_error(tmp_path, text):
    path = tmp_path / "broken.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(EnvFileError) as exc:
        load(path)
    assert str(exc.value).startswith(f"{path}: ")
    assert "YAML" in str(exc.value)


@pytest.mark.parametrize("text", ["", "- 1\n- 2\n", "just a string\n"])
def test_top_level_not_a_mapping(tmp_path, text):
    path = tmp_path / "odd.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(EnvFileError, match="expected a mapping"):
        load(path)


@pytest.mark.parametrize("name", ["no_such_env", "dir/none.yaml"])
def test_file_not_found_lists_shipped(tmp_path, name):
    with pytest.raises(FileNotFoundError) as exc:
        load(name)
    assert "shopping_mall" in str(exc.value)
    with pytest.raises(FileNotFoundError, match="shopping_mall"):
        load(tmp_path / "missing.yaml")
    with pytest.raises(FileNotFoundError, match="shopping_mall"):
        shipped_path(name)


# -- valid variants -------------------------------------------------------------------------------
def small(**overrides) -> dict:
    base = {"name": "tiny", "places": {"p1": ["a"], "p2": ["b", "c"], "p3": ["d"]},
            "moves": [["p1", "p2", 2], ["p2", "p3", 3]],
            "capacity": {"default": 2}, "team": {"robots": 2, "start": "p1"}}
    return {**base, **overrides}


def test_asymmetric_move():
    e = from_dict(small(moves=[["p1", "p2", 3, 4], ["p2", "p3", 1.5]]))
    assert (e.duration("p1", "p2"), e.duration("p2", "p1")) == (3, 4)
    assert e.duration("p3", "p2") == 1.5
    assert len(e.moves) == 4


def test_one_way_move():
    e = from_dict(small(moves=[["p1", "p2", 3, None], ["p2", "p3", 1]]))
    assert e.duration("p1", "p2") == 3
    assert ("p2", "p1") not in e.moves
    assert e.neighbours("p1") == ("p2",)
    assert e.neighbours("p2") == ("p3",)
    with pytest.raises(KeyError, match="p2 -> p1"):
        e.duration("p2", "p1")
    # the way back may be given by a separate one-way move
    e2 = from_dict(small(moves=[["p1", "p2", 3, None], ["p2", "p1", 7, None]]))
    assert dict(e2.moves) == {("p1", "p2"): 3, ("p2", "p1"): 7}


def test_per_place_capacity_override():
    e = from_dict(small(capacity={"default": 1, "p1": 4}))
    assert [e.capacity(p) for p in e.places] == [4, 1, 1]


def test_start_mapping():
    e = from_dict(small(team={"robots": 2, "start": {"r1": "p1", "r2": "p2"}}))
    assert e.robots == (Robot(1, "p1"), Robot(2, "p2"))


def test_several_labels_and_goal_of_first_label():
    geometry = {"bounds": [0, 0, 10, 10], "walls": [[4, 4, 3, 3]],
                "goals": {"a": [1, 1], "b": [2, 2], "c": [3, 9], "d": [9, 9]}}
    e = from_dict(small(places={"p1": ["a"], "p2": ["c", "b"], "p3": ["d"]}, geometry=geometry))
    assert e.labels("p2") == frozenset({"b", "c"})
    assert e.goal("p2") == (2, 2)  # b before c in natural order
    assert e.geometry.walls == ((3, 3, 4, 4),)


def test_heterogeneous_team():
    e = from_dict(small(
        classes={"fast": {"places": ["p1", "p2", "p3"], "duration_factor": 0.5},
                 "slow": {"places": ["p2"], "duration_factor": 2}},
        team={"robots": [{"id": 1, "class": "fast", "start": "p1"},
                         {"id": 7, "class": "slow", "start": "p2"}]}))
    assert e.robots == (Robot(1, "p1", "fast"), Robot(7, "p2", "slow"))
    assert e.classes["fast"].duration_factor == 0.5
    assert e.classes["slow"].duration_factor == 2
    assert e.classes["slow"].places == frozenset({"p2"})
    assert e.n_robots == 2


def test_without_geometry_goal_raises():
    e = from_dict(small())
    assert e.geometry is None
    with pytest.raises(ValueError, match="no geometry"):
        e.goal("p1")


def test_module_exports():
    assert set(envmod.__all__) >= {"EnvFileError", "Environment", "load", "available", "from_dict"}


def test_environment_and_config_errors_are_the_one_located_error():
    """``EnvFileError`` and ``ConfigError`` name one class (:mod:`nwnlib.base.errors`): same
    parts, same message."""
    from nwnlib.base.errors import LocatedError
    from nwnlib.core.env import YamlFileError
    from nwnlib.experiments.config import ConfigError

    assert EnvFileError is LocatedError is ConfigError
    assert issubclass(YamlFileError, LocatedError)
    with pytest.raises(ConfigError) as exc:   # an environment error is caught as either name
        from_dict({"name": "x"}, source="e.yaml")
    assert str(exc.value) == f"e.yaml: {exc.value.key}: {exc.value.message}"
