"""The online stage's function (``nwnlib.experiments.watching``, notebook 12) at toy scale without
DVC: a small dataset, tiny detectors fitted by the train stage's function, then
:func:`watching.online_case` — the exact monitor against the labels, the learned detectors'
thresholds against their validation split, the table's rows."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from nwnlib import pipeline, watching
from nwnlib.data.generate import generate

# the tiny team detector sees few moves: its unseen-move warning says nothing here
pytestmark = pytest.mark.filterwarnings("ignore:moves unseen in the training runs")
ROOT = Path(__file__).resolve().parents[1]
CASE = "forbidden_zone"


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A 60-run dataset, the paper's and the team detector fitted on it (1 epoch, small), a
    mined formula: the paths and the params."""
    tmp = tmp_path_factory.mktemp("online")
    params = pipeline.load(ROOT / "params.yaml", "smoke")
    params = dataclasses.replace(
        params,
        model=dataclasses.replace(params.model, d_model=32, heads=4, ff=64, head_hidden=16),
        team=dataclasses.replace(params.team, d_model=16, place_dim=4, head_hidden=8, epochs=1),
        train=dataclasses.replace(params.train, epochs=1, threads=1))
    data_dir = tmp / CASE
    generate(CASE, 60, seed=0).write(data_dir)
    paper, team = tmp / f"{CASE}.pt", tmp / f"team_{CASE}.pt"
    pipeline.train_case(params, CASE, data_dir, paper, progress=False)
    pipeline.train_case(params, CASE, data_dir, team, progress=False, family="team")
    mined = tmp / f"mine_{CASE}.json"
    mined.write_text(json.dumps({"formula": "F(y8 & F(y7 & F y5)) & G !y10"}))
    return params, data_dir, paper, team, mined


@pytest.fixture(scope="module")
def result(fitted):
    params, data_dir, paper, team, mined = fitted
    return watching.online_case(params, CASE, data_dir, paper, team, mined)


def test_the_exact_monitor_is_the_ground_truth(fitted, result):
    _, data_dir, *_ = fitted
    m = result["detectors"]["monitor"]
    assert m["spurious"] > 0 and m["caught"] == m["spurious"]
    assert m["exact_share"] == 1.0 and m["false_alarms"] == 0 and m["early"] == 0
    assert m["median_delay_steps"] == 0.0 and m["threshold"] is None
    # independently of delays.py: labels.csv's violation_step (+1, 1-based), else the run's end
    from nwnlib.data.trajlog import read_dataset
    from nwnlib.detect.train import split

    labels = pd.read_csv(data_dir / "labels.csv")
    data = read_dataset(data_dir)
    tc = fitted[0].train
    test = list(split(data.trajectories, data.y, tc.seed, tc.val_fraction, tc.test_fraction).test)
    assert result["n_test"] == len(test)
    for i, alarm in zip(test, m["alarms"], strict=True):
        row = labels.iloc[i]
        if int(row["label"]) == 0:
            assert alarm == 0
        else:
            v = int(row["violation_step"])
            assert alarm == (v + 1 if v >= 0 else len(data.trajectories[i])), i


def test_every_detector_is_scored(result):
    assert list(result["detectors"]) == ["monitor", "mined", "team", "paper"]
    assert result["false_alarms"] == 0.01 and result["runtime"]["device"] in ("cpu", "cuda")
    for name, d in result["detectors"].items():
        assert d["spurious"] + d["normal"] == result["n_test"], name
        assert len(d["alarms"]) == result["n_test"] and d["seconds"] >= 0, name
        assert d["steps_per_s"] > 0, name
    assert result["detectors"]["team"]["prefix_equals_whole"] < 1e-5
    json.dumps(result)   # JSON-ready


def test_learned_thresholds_keep_the_validation_false_alarms(fitted, result):
    """Recomputed from the prefix scores of the validation split's normal runs."""
    from nwnlib.data.trajlog import read_dataset
    from nwnlib.detect import detectors, online
    from nwnlib.detect.train import split

    params, data_dir, paper, team, _ = fitted
    data = read_dataset(data_dir)
    tc = params.train
    val = split(data.trajectories, data.y, tc.seed, tc.val_fraction, tc.test_fraction).val
    normal = [data.trajectories[i] for i in val if data.y[i] == 0]
    assert normal
    for name, path in (("team", team), ("paper", paper)):
        d = result["detectors"][name]
        scores = online.Learned(detectors.load(path), d["threshold"], {}).prefix_scores(normal)
        raised = sum(float(np.max(s)) >= d["threshold"] for s in scores)
        assert raised / len(normal) <= params.online.false_alarms, name
        assert raised == d["val_false_alarms"] and d["val_normal"] == len(normal), name


def test_a_checkpoint_of_another_split_is_refused(fitted, tmp_path):
    params, data_dir, paper, team, _ = fitted
    other = dataclasses.replace(params, train=dataclasses.replace(params.train, seed=7))
    with pytest.raises(ValueError, match=f"{team.name}: its test_indices"):
        watching.online_case(other, CASE, data_dir, paper, team)


def test_the_rows_of_the_table(result):
    rows = watching.online_rows({CASE: result, "other": result})
    assert [(r["case"], r["detector"]) for r in rows][:4] == [
        (CASE, "monitor"), (CASE, "mined"), (CASE, "team"), (CASE, "paper")]
    assert len(rows) == 8 and all(tuple(r) == watching.COLUMNS for r in rows)
    assert rows[0]["threshold"] == "" and isinstance(rows[2]["threshold"], float)
