"""Online detection's ground truth (earliest detectable steps) and delay metrics (detect.delays)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd
import pytest

from nwnlib.core.env import load as load_env
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import loads, read_dataset
from nwnlib.detect.delays import delay_metrics, delay_seconds, earliest_of_dataset, earliest_steps

MALL = load_env("shopping_mall")


@pytest.fixture(scope="module")
def datasets():
    sizes = {"forbidden_zone": 40, "sequentiality": 20, "conditional_access": 20, "low_level": 24}
    return {c: generate(c, n, seed=0) for c, n in sizes.items()}


def _by_hand_post(trajectory):
    """The post-semantics observation trace, written out again: every robot's place labels."""
    where = {r.id: MALL.labels(r.start) for r in MALL.robots}
    out = []
    for step in trajectory:
        for a in step:
            where[a.robot] = a.y_end
        out.append(frozenset().union(*where.values()))
    return out


@pytest.mark.parametrize("case", ["forbidden_zone", "sequentiality", "conditional_access"])
def test_the_dfa_agrees_with_the_generators_record(datasets, case):
    d = datasets[case]
    e = earliest_of_dataset(d)
    assert e.dtype == np.int64 and e.shape == (len(d.trajectories),)
    for row, t, k in zip(d.labels, d.trajectories, e, strict=True):
        if row["label"] == 0:
            assert k == 0
        else:
            v = row["violation_step"]
            assert k == (v + 1 if v >= 0 else len(t)), row


def test_forbidden_zone_is_detected_at_the_first_forbidden_label(datasets):
    """G(!y10 & !y9 & !y6): a spurious run (which completes the visits) is condemned at the first
    step whose observation holds a forbidden label, and at no earlier step."""
    d = datasets["forbidden_zone"]
    e = earliest_of_dataset(d)
    forbidden = {"y6", "y9", "y10"}
    spurious = 0
    for row, t, k in zip(d.labels, d.trajectories, e, strict=True):
        if row["label"] == 1:
            spurious += 1
            hit = [i for i, w in enumerate(_by_hand_post(t), 1) if w & forbidden]
            assert hit and k == hit[0]
    assert spurious == 20 and len(set(e[e > 0].tolist())) > 1  # not all at one step


def test_an_eventuality_is_condemned_only_by_the_end(datasets):
    """F(y1 & F(y2 & ...)): every prefix can still be completed; only the end shows it."""
    d = datasets["sequentiality"]
    e = earliest_of_dataset(d)
    y = np.array([r["label"] for r in d.labels])
    lengths = np.array([len(t) for t in d.trajectories])
    assert (e[y == 1] == lengths[y == 1]).all() and (e[y == 0] == 0).all()


def test_a_read_dataset_and_an_explicit_environment_give_the_same(datasets, tmp_path):
    d = datasets["forbidden_zone"]
    d.write(tmp_path / "fz")
    r = read_dataset(tmp_path / "fz")
    assert isinstance(r.labels, pd.DataFrame)
    assert earliest_of_dataset(r).tolist() == earliest_of_dataset(d).tolist()
    assert earliest_of_dataset(r, env="shopping_mall").tolist() == earliest_of_dataset(d).tolist()


def _moves(step, robot):
    return any(a.robot == robot for a in step)


def test_low_level_earliest_steps_are_where_the_anomaly_shows(datasets):
    d = datasets["low_level"]
    e = earliest_of_dataset(d)
    seen = Counter()
    start = [MALL.place_id(r.start) for r in MALL.robots]
    nominal = {p: (max(4, start.count(p)) if p in start else 2)
               for p in map(MALL.place_id, MALL.places)}
    for row, t, k in zip(d.labels, d.trajectories, e, strict=True):
        if row["label"] == 0:
            assert k == 0
            continue
        v, robot = row["variant"], row["anomalous_robot"]
        seen[v] += 1
        assert 1 <= k <= len(t) and k == row["violation_step"] + 1
        if v == "crowding":   # a place exceeds its nominal capacity after step k, never before
            places = dict(zip((r.id for r in MALL.robots), start, strict=True))
            over = []
            for step in t:
                places.update({a.robot: a.p_end for a in step})
                over.append(any(n > nominal[p] for p, n in Counter(places.values()).items()))
            assert over.index(True) == k - 1
            continue
        assert _moves(t[k - 1], robot)
        before = sum(_moves(s, robot) for s in t[:k - 1])
        assert before == 0 if v in ("slow", "fast") else 1 <= before <= 3, (v, before)
    assert set(seen) == {"slow", "fast", "slowdown", "crowding"}, seen


def test_low_level_labels_as_a_frame_and_without_a_record():
    t = loads("r1(1):p9(y4),p6(y3)\nr1(1):p6(y3),p9(y4)\n\nr1(1):p9(y4),p6(y3)\n")
    frame = pd.DataFrame({"index": [0, 1], "label": [1, 0], "violation_step": [1, -1]})
    assert earliest_steps(t, frame, "low_level").tolist() == [2, 0]
    frame.loc[0, "violation_step"] = -1
    with pytest.raises(ValueError, match=r"run 0 \(index 0\).*violation_step"):
        earliest_steps(t, frame, "low_level")
    with pytest.raises(ValueError, match="run 0.*violation_step"):
        earliest_steps(t, [{"label": 1}, {"label": 0}], "low_level")
    with pytest.raises(ValueError, match="needs the normal mission"):
        earliest_steps(t, frame, "mission")
    with pytest.raises(ValueError, match="kind"):
        earliest_steps(t, frame, "both")


# -- delay metrics -------------------------------------------------------------------------
RUN = "r1(2):p9(y4),p6(y3)\nr1(3):p6(y3),p9(y4)-r2(4):p9(y4),p8(y8)\nr1(5):p9(y4),p6(y3)\n"
RUNS = loads("\n".join([RUN] * 6))   # six runs of three steps: 2, 3 + 4, 5 robot-seconds


def test_robot_seconds_between_two_steps():
    t = RUNS[0]
    assert [delay_seconds(t, 1, a) for a in (1, 2, 3)] == [0.0, 7.0, 12.0]
    assert delay_seconds(t, 3, 1) == -12.0 and delay_seconds(t, 0, 1) == 2.0


def test_delay_metrics_by_hand():
    #         late  early exact missed false-alarm quiet
    alarms = [3,    1,    2,    0,     2,          0]
    earliest = [1,  3,    2,    2,     0,          0]
    y = [1, 1, 1, 1, 0, 0]
    m = delay_metrics(alarms, earliest, y, RUNS)
    assert m == {"spurious": 4, "normal": 2, "caught": 3, "caught_share": 0.75,
                 "false_alarms": 1, "false_alarms_per_run": 0.5, "early": 1, "exact": 1,
                 "exact_share": pytest.approx(1 / 3), "median_delay_steps": 0.0,
                 "p90_delay_steps": pytest.approx(1.6), "median_delay_s": 0.0,
                 "p90_delay_s": pytest.approx(9.6)}   # delays [2, -2, 0] steps, [12, -12, 0] s


def test_no_caught_runs_leave_the_delays_undefined():
    m = delay_metrics([0, 0, 1], [2, 3, 0], [1, 1, 0], RUNS[:3])
    assert (m["caught"], m["caught_share"], m["false_alarms_per_run"]) == (0, 0.0, 1.0)
    for k in ("exact_share", "median_delay_steps", "p90_delay_steps", "median_delay_s",
              "p90_delay_s"):
        assert m[k] is None, k
    empty = delay_metrics([], [], [], [])
    assert empty["caught_share"] is None and empty["false_alarms_per_run"] is None


def test_delay_metrics_errors():
    with pytest.raises(ValueError, match="one per run"):
        delay_metrics([1], [1, 1], [1, 1], RUNS[:2])
    with pytest.raises(ValueError, match="run 1: alarm step 4"):
        delay_metrics([1, 4], [1, 1], [1, 1], RUNS[:2])
    with pytest.raises(ValueError, match="run 0: a spurious run's earliest step 0"):
        delay_metrics([1], [0], [1], RUNS[:1])
