"""The research scripts under ``scripts/``: ``learning_curve.py`` (the detector trained on
growing, balanced subsets of one generated dataset, tested on the same runs) and
``capacity_anomaly.py`` (two halves that differ only in the places' capacities)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


lc = _load("learning_curve")
cap = _load("capacity_anomaly")


def test_subsets_are_nested_balanced_and_seeded():
    y = [i % 3 == 0 for i in range(300)]            # 100 spurious, 200 normal
    idx = list(range(300))
    a = lc.subsets(idx, y, [20, 40, 200], seed=0)
    assert [len(s) for s in a] == [20, 40, 200]
    for s in a:
        assert len(set(s)) == len(s) and sum(y[i] for i in s) == len(s) // 2
    for small, big in zip(a, a[1:], strict=False):  # every subset holds the smaller ones
        assert set(small) <= set(big)
    assert a == lc.subsets(idx, y, [20, 40, 200], seed=0)
    assert a[0] != lc.subsets(idx, y, [20], seed=1)[0]


@pytest.mark.parametrize("sizes, message", [
    ([202], "202 needs 101 training runs of each label, the split has 200 normal and 100 spurious"),
    ([7], "expected positive even sizes, got 7"),
])
def test_subsets_bad_sizes(sizes, message):
    y = [i % 3 == 0 for i in range(300)]
    with pytest.raises(ValueError, match=message):
        lc.subsets(range(300), y, sizes, seed=0)


def test_learning_curve_names_a_malformed_sizes_flag(tmp_path):
    with pytest.raises(ValueError, match=r"--sizes: expected comma-separated integers, got '16,x'"):
        lc.main(["--case", "forbidden_zone", "--n", "60", "--sizes", "16,x", "--scale", "smoke",
                 "--params", str(ROOT / "params.yaml"), "--data", str(tmp_path / "d")])
    assert not (tmp_path / "d").exists()        # rejected before anything is generated


def test_learning_curve_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "curve.json"
    data = tmp_path / "data"
    args = ["--case", "forbidden_zone", "--n", "60", "--sizes", "16,32", "--scale", "smoke",
            "--params", str(ROOT / "params.yaml"), "--data", str(data), "--out", str(out)]
    assert lc.main(args) == 0
    rows = json.loads(out.read_text())
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rows == printed and [r["n_train"] for r in rows] == [16, 32]
    assert len({(r["val_n"], r["test_n"]) for r in rows}) == 1       # the same held-out runs
    for r in rows:
        m = r["test"]
        assert m["n"] == r["test_n"] == m["tp"] + m["fp"] + m["fn"] + m["tn"]
        assert all(0 <= m[k] <= 1 for k in ("accuracy", "precision", "recall", "f1", "roc_auc"))
    assert (data / "labels.csv").exists()
    assert lc.main(args) == 0                                          # reuses the dataset
    again = json.loads(out.read_text())
    assert [{**r, "seconds": 0} for r in again] == [{**r, "seconds": 0} for r in rows]  # seeded
    with pytest.raises(ValueError, match="holds 60 runs, --n is 80"):
        lc.main([*args[:3], "80", *args[4:]])


def test_learning_curve_trains_each_size_with_each_number_of_layers(tmp_path, capsys):
    data = tmp_path / "data"
    base = ["--case", "forbidden_zone", "--n", "60", "--sizes", "16", "--scale", "smoke",
            "--params", str(ROOT / "params.yaml"), "--data", str(data)]
    assert lc.main([*base, "--layers", "1,2"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["n_train"], r["layers"]) for r in rows] == [(16, 1), (16, 2)]
    assert rows[0]["val_loss"] != rows[1]["val_loss"]          # the depth reached the model
    assert lc.main(base) == 0                                  # default: params.yaml's L = 2
    (default,) = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert default["layers"] == 2
    assert {**default, "seconds": 0} == {**rows[1], "seconds": 0}


@pytest.mark.parametrize("layers, message", [
    ("2,x", r"--layers: expected comma-separated integers, got '2,x'"),
    ("0", r"--layers: expected numbers >= 1, got '0'"),
])
def test_learning_curve_names_a_malformed_layers_flag(tmp_path, layers, message):
    with pytest.raises(ValueError, match=message):
        lc.main(["--case", "forbidden_zone", "--n", "60", "--layers", layers, "--scale", "smoke",
                 "--params", str(ROOT / "params.yaml"), "--data", str(tmp_path / "d")])
    assert not (tmp_path / "d").exists()


def test_learning_curve_trains_the_team_detector(tmp_path, capsys):
    data = tmp_path / "data"
    args = ["--case", "forbidden_zone", "--n", "60", "--sizes", "16,32", "--scale", "smoke",
            "--params", str(ROOT / "params.yaml"), "--data", str(data), "--family", "team"]
    assert lc.main(args) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["family"], r["n_train"], r["layers"]) for r in rows] == [("team", 16, 1), ("team", 32, 1)]
    assert lc.main([*args[:-1], "paper", "--sizes", "16"]) == 0
    (paper,) = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert paper["family"] == "paper" and paper["layers"] == 2
    assert paper["val_loss"] != rows[0]["val_loss"]


def test_capacity_anomaly_halves_differ_only_in_capacities():
    from nwnlib.core.env import load
    from nwnlib.data.cases import get

    base = load("office_floor")
    tight, loose = cap.with_capacity(base, 1), cap.with_capacity(base, 4)
    assert tight.places == loose.places == base.places and tight.moves == base.moves
    assert tight.capacities["p1"] == 4 and tight.capacities["p5"] == 1   # p1: the 4 robots' start
    assert set(loose.capacities.values()) == {4}
    runs = cap.normal_runs(get("sequentiality"), tight, 10, seed=0)
    assert len(runs) == 10 and not any(cap.crowded(t, base) for t in runs)   # capacity 1 holds
    crowded = cap.normal_runs(get("sequentiality"), loose, 10, seed=1)
    assert sum(cap.crowded(t, base) for t in crowded) >= 5
