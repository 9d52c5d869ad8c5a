"""Online detection (issue "Online detection: nwn watch raises the alarm while the run happens"):
the exact monitors alarm at the earliest step (the generator's record, and a rule written out by
hand), the team detector's prefix scores equal its whole-run score at the run's end and its
step-by-step form equals one pass, the threshold keeps the false alarms it promises, and the
command's JSON lines, --follow, stdin, unreadable runs and bad flags."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import torch

from nwnlib.cli import main
from nwnlib.core.env import load as load_env
from nwnlib.data.cases import get as get_case
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import dumps, format_action, loads, observations
from nwnlib.detect import delays, detectors, online, team
from nwnlib.detect.detector_params import TeamConfig, TrainConfig

MALL = load_env("shopping_mall")
START = {r.id: MALL.labels(r.start) for r in MALL.robots}
PLACES = {r.id: MALL.place_id(r.start) for r in MALL.robots}
KEYS = {"run", "step", "detector", "robots", "witness"}


@pytest.fixture(scope="module")
def forbidden():
    return generate("forbidden_zone", 60, seed=3)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    d = generate("simultaneity", 60, seed=1)
    y = [r["label"] for r in d.labels]
    r = team.fit(d.trajectories, y, TeamConfig(d_model=16, head_hidden=8, epochs=2, counts=True,
                                               rounds=True), TrainConfig(threads=1))
    path = tmp_path_factory.mktemp("team") / "team.pt"
    detectors.save(path, r, TrainConfig())
    torch.use_deterministic_algorithms(False)
    return d, y, path


@pytest.mark.parametrize("case", ["forbidden_zone", "conditional_access", "sequentiality"])
def test_the_monitor_alarms_at_the_earliest_step_and_never_on_a_normal_run(case):
    d = generate(case, 40, seed=0)
    mission = get_case(case).normal_formula
    alarms = online.Monitors({"monitor": mission}, MALL).judge(d.trajectories)
    for i, (row, got) in enumerate(zip(d.labels, alarms, strict=True)):
        assert len(got) <= 1
        if row["label"] == 0:
            assert got == [], (i, got)
            continue
        want = row["violation_step"] + 1 if row["violation_step"] >= 0 else row["steps"]
        assert [a.step for a in got] == [want], (i, row)
        assert got[0].witness["reason"] == ("trap" if row["violation_step"] >= 0 else "end")


def test_forbidden_zone_alarm_is_the_first_step_entering_a_forbidden_place(forbidden):
    # the rule written out by hand: G(!y10 & !y9 & !y6) is condemned by the first letter with
    # one of them; the visits F(y8 & F(y7 & F y5)) only by the end
    alarms = online.Monitors({"monitor": get_case("forbidden_zone").normal_formula},
                             MALL).judge(forbidden.trajectories)
    bad = {"y10", "y9", "y6"}
    for t, got in zip(forbidden.trajectories, alarms, strict=True):
        trace = observations(t, START)
        first = next((k for k, w in enumerate(trace, 1) if w & bad), None)
        if first is not None:
            (a,) = got
            assert a.step == first and a.witness["violated"] == "G((!y10 & !y9) & !y6)"
            assert set(a.witness["trace"][-1]) & bad and not any(
                set(w) & bad for w in a.witness["trace"][:-1])
            entered = {s.robot for s in t[first - 1] if s.y_end & bad}
            assert set(a.robots) <= entered and a.robots
        else:
            assert all(x.witness["reason"] == "end" for x in got)


def test_every_formula_of_a_monitor_set_raises_its_own_alarm():
    runs = loads("r1(5):p9(y4),p6(y3)\nr2(6):p9(y4),p10(y10)\n")
    got = online.Monitors({"monitor": "G !y10", "mined": "F y1"}, MALL).judge(runs)[0]
    assert [(a.detector, a.step, a.witness["reason"]) for a in got] == [
        ("monitor", 2, "trap"), ("mined", 2, "end")]


def test_earliest_steps_and_the_monitor_agree(forbidden):
    truth = delays.earliest_of_dataset(forbidden)
    alarms = online.Monitors({"monitor": forbidden.meta["missions"]["normal"]},
                             MALL).judge(forbidden.trajectories)
    steps = np.array([a[0].step if a else 0 for a in alarms])
    assert (steps == truth).all()
    m = delays.delay_metrics(steps, truth, [r["label"] for r in forbidden.labels],
                             forbidden.trajectories)
    assert m["exact_share"] == 1.0 and m["false_alarms"] == 0 and m["caught"] == m["spurious"]


def test_team_prefix_scores_end_in_the_whole_run_score_and_stepping_gives_the_same(fitted):
    d, _, path = fitted
    det = detectors.load(path)
    runs = d.trajectories[:20]
    learned = online.Learned(det, 0.5, PLACES)
    prefix = learned.prefix_scores(runs)
    whole = det.predict(runs)
    assert np.allclose([p[-1] for p in prefix], whole, atol=1e-6)
    cut = [det.predict([r[:k] for k in range(1, len(r) + 1)]) for r in runs[:5]]
    for p, c in zip(prefix, cut, strict=False):
        assert np.allclose(p, c, atol=1e-6)   # a prefix's score is the score of the cut run
    for r, p in zip(runs[:5], prefix, strict=False):
        carry = learned.begin()
        stepped = [learned.feed(carry, s) for s in r]
        assert np.allclose(stepped, p, atol=1e-6)


def test_the_threshold_allows_the_stated_share_of_false_alarms(fitted):
    d, y, path = fitted
    learned = online.Learned(detectors.load(path), 0.5, PLACES)
    normal = [t for t, v in zip(d.trajectories, y, strict=True) if v == 0]
    scores = learned.prefix_scores(normal)
    peaks = np.array([s.max() for s in scores])
    for rate in (0.0, 0.05, 0.1, 0.5):
        t = online.prefix_threshold(scores, rate)
        assert (peaks >= t).sum() <= rate * len(normal) + 1e-9
        assert (peaks >= np.nextafter(t, -np.inf) - 1e-12).sum() > rate * len(normal) or t == 0
    learned.threshold = online.prefix_threshold(scores, 0.1)
    alarms = learned.first_alarms(normal)
    assert sum(a is not None for a in alarms) <= 0.1 * len(normal)
    for a, s in zip(alarms, scores, strict=True):
        if a is not None:   # the first step at or over the threshold, and the attribution's
            assert a.step == int(np.flatnonzero(s >= learned.threshold)[0]) + 1
            assert 1 <= a.witness["step"] <= a.step and a.robots[0] in PLACES


def _lines(out: str) -> list[dict]:
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def test_watch_prints_one_json_line_per_alarm_and_a_summary_per_run(forbidden, tmp_path, capsys):
    log = tmp_path / "log.txt"
    log.write_text(dumps(forbidden.trajectories))
    mission = forbidden.meta["missions"]["normal"]
    mined = tmp_path / "mined.json"
    mined.write_text(json.dumps({"formula": "G !y10", "train": {}}))
    assert main(["watch", str(log), "--env", "shopping_mall", "--mission", mission,
                 "--mined", str(mined), "--summary"]) == 0
    rows = _lines(capsys.readouterr().out)
    alarms = [r for r in rows if "end" not in r]
    ends = [r for r in rows if "end" in r]
    assert [e["run"] for e in ends] == list(range(len(forbidden.trajectories)))
    for a in alarms:
        assert set(a) == KEYS and a["detector"] in ("monitor", "mined")
        assert isinstance(a["step"], int) and a["step"] >= 1
        assert all(isinstance(r, str) and r.startswith("r") for r in a["robots"])
    pairs = [(a["run"], a["detector"]) for a in alarms]
    assert len(pairs) == len(set(pairs))   # at most one alarm per run and detector
    truth = delays.earliest_of_dataset(forbidden)
    got = {a["run"]: a["step"] for a in alarms if a["detector"] == "monitor"}
    assert got == {i: int(s) for i, s in enumerate(truth) if s}
    for e in ends:
        assert e["verdict"] == ("spurious" if any(a["run"] == e["run"] for a in alarms)
                                else "normal")
        assert e["steps"] == len(forbidden.trajectories[e["run"]])


def test_an_unreadable_run_is_named_and_the_others_are_judged(forbidden, tmp_path, capsys):
    runs = forbidden.trajectories[:6]
    text = dumps(runs).split("\n\n")
    bad = text[2].split("\n")
    bad[1] = bad[1].replace("):p", "):q", 1)
    text[2] = "\n".join(bad)
    log = tmp_path / "log.txt"
    log.write_text("\n\n".join(text))
    mission = forbidden.meta["missions"]["normal"]
    assert main(["watch", str(log), "--env", "shopping_mall", "--mission", mission,
                 "--summary"]) == 0
    out, err = capsys.readouterr()
    ends = {e["run"]: e for e in _lines(out) if "end" in e}
    assert ends[2]["verdict"] == "unreadable" and ends[2]["steps"] == 1
    line = sum(len(r) + 1 for r in runs[:2]) + 2
    assert f"{log}:{line}:" in ends[2]["error"] and f"{log}:{line}:" in err
    clean = online.Monitors({"monitor": mission}, MALL).judge(runs)
    for i in (0, 1, 3, 4, 5):
        assert ends[i]["verdict"] == ("spurious" if clean[i] else "normal")


def test_watch_reads_interleaved_json_lines_from_stdin(monkeypatch, capsys):
    import io

    a, b = loads("r1(5):p9(y4),p6(y3)\nr2(6):p9(y4),p10(y10)\n\n"
                 "r2(6):p9(y4),p8(y8)\nr2(7):p8(y8),p9(y4)\n")
    recs = [("a", a[0]), ("b", b[0]), ("b", b[1]), ("a", a[1])]
    text = "".join(json.dumps({"run": k, "step": "-".join(map(format_action, s))}) + "\n"
                   for k, s in recs) + json.dumps({"run": "b", "end": True}) + "\n"
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(text.encode())))
    assert main(["watch", "-", "--env", "shopping_mall", "--mission", "G !y10", "--summary"]) == 0
    rows = _lines(capsys.readouterr().out)
    # a's second step condemns it (before b ends); b ends by its record, a at the end of stdin
    assert rows[0]["run"] == 0 and rows[0]["step"] == 2 and rows[0]["robots"] == ["r2"]
    assert rows[1] == {"run": 1, "end": True, "verdict": "normal", "steps": 2, "alarms": [],
                       "id": "b"}
    assert rows[2]["id"] == "a" and rows[2]["verdict"] == "spurious"


def test_follow_raises_the_alarm_before_the_run_ends_and_waits_for_a_partial_line(tmp_path):
    log = tmp_path / "live.txt"
    log.write_text("")
    steps = ["r1(5):p9(y4),p6(y3)", "r2(6):p9(y4),p10(y10)", "r2(6):p10(y10),p9(y4)"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "nwnlib.cli", "watch", str(log), "--env",
                             "shopping_mall", "--mission", "G !y10", "--follow", "--idle-exit",
                             "1.5", "--summary"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    got: list[dict] = []
    reader = threading.Thread(target=lambda: got.extend(json.loads(x) for x in proc.stdout))
    reader.start()
    with open(log, "a") as fh:
        fh.write(steps[0] + "\n" + steps[1][:9])    # the violating step half written
        fh.flush()
        time.sleep(0.6)
        assert got == []                           # a partial line is not misread
        fh.write(steps[1][9:] + "\n")
        fh.flush()
        deadline = time.monotonic() + 20
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got and got[0]["step"] == 2         # raised before the run goes on
        fh.write(steps[2] + "\n\n")
        fh.flush()
    proc.wait(timeout=30)
    reader.join(timeout=5)
    assert proc.returncode == 0, proc.stderr.read()
    assert got[1] == {"run": 0, "end": True, "verdict": "spurious", "steps": 3,
                      "alarms": ["monitor"]}


def test_watch_with_a_model_chooses_its_threshold_on_validation_runs(fitted, tmp_path, capsys):
    d, y, path = fitted
    d.write(tmp_path / "val")
    log = tmp_path / "log.txt"
    log.write_text(dumps(d.trajectories))
    assert main(["watch", str(log), "--env", "shopping_mall", "--model", str(path),
                 "--validation", str(tmp_path / "val"), "--false-alarms", "0.1"]) == 0
    out, err = capsys.readouterr()
    assert "threshold" in err and "on 30 normal runs of the directory" in err
    alarms = _lines(out)
    assert {a["detector"] for a in alarms} <= {"team"}
    normal_alarmed = {a["run"] for a in alarms} & {i for i, v in enumerate(y) if v == 0}
    assert len(normal_alarmed) <= 3        # 10 % of the 30 normal runs the threshold saw
    for a in alarms:
        assert set(a["witness"]) == {"score", "threshold", "step", "robot"}
        assert a["witness"]["score"] >= a["witness"]["threshold"]


@pytest.mark.parametrize("args, message", [
    ([], "give a detector"),
    (["--mission", "G !"], "--mission: "),
    (["--mission", "G !y1", "--idle-exit", "2"], "--idle-exit: a positive number of seconds, "
                                                 "with --follow"),
    (["--mission", "G !y1", "--threshold", "0.5"], "--threshold: for --model"),
    (["--mined", "MISSING.json"], "--mined MISSING.json: not a JSON file"),
    (["--mission", "G !y1", "--false-alarms", "1.5"], "--false-alarms: expected a share"),
])
def test_watch_bad_flags_are_one_line_errors(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "log.txt").write_text("r1(5):p9(y4),p6(y3)\n")
    assert main(["watch", "log.txt", "--env", "shopping_mall", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error: ") and message in err and len(err.splitlines()) == 1


def test_watch_needs_a_threshold_for_a_model(fitted, tmp_path, capsys):
    _, _, path = fitted
    (tmp_path / "log.txt").write_text("r1(5):p9(y4),p6(y3)\n")
    assert main(["watch", str(tmp_path / "log.txt"), "--env", "shopping_mall", "--model",
                 str(path)]) == 2
    assert "--model: give --validation DIR" in capsys.readouterr().err


def test_a_run_the_detector_cannot_read_is_unreadable_in_a_batch_too(fitted, tmp_path, capsys):
    d, _, path = fitted
    runs = d.trajectories[:4]
    text = dumps(runs).split("\n\n")
    text[1] = text[1].replace("r2(", "r9(")            # a robot the detector's team lacks
    log = tmp_path / "log.txt"
    log.write_text("\n\n".join(text))
    assert main(["watch", str(log), "--env", "shopping_mall", "--model", str(path),
                 "--threshold", "0.5", "--summary"]) == 0
    out, err = capsys.readouterr()
    ends = {e["run"]: e for e in _lines(out) if "end" in e}
    assert sorted(ends) == [0, 1, 2, 3] and ends[1]["verdict"] == "unreadable"
    assert "robot r9 is not in the detector's team" in ends[1]["error"] and "run 1" in err
    assert all(ends[i]["verdict"] != "unreadable" for i in (0, 2, 3))


@pytest.mark.parametrize("semantics", ["post", "renew"])
def test_the_monitor_set_steps_as_the_dfa_does_over_the_observation_trace(semantics):
    # the bit-mask stepping of several formulas at once against ltl.condemned_at on the
    # observation trace trajlog builds (and the end verdict against ltl.holds)
    from nwnlib import ltl

    formulas = ["G !y10", "F y1 & G(y6 -> y3)", "!y3 U y1", "X X !y4", "G(y1 -> X !y2)",
                "F(y3 & y4 & y5)", "(F y1 & G !y3) | (F y3 & G !y1)"]
    runs = generate("mutual_exclusion", 40, seed=2).trajectories
    for a, b in zip(formulas, formulas[1:], strict=False):
        got = online.Monitors({"monitor": a, "mined": b}, MALL, semantics).judge(runs)
        for run, alarms in zip(runs, got, strict=True):
            trace = observations(run, START, semantics)
            for name, f in (("monitor", a), ("mined", b)):
                at = ltl.condemned_at(f, trace)
                want = (at + 1 if at is not None else None if ltl.holds(ltl.parse(f), trace)
                        else len(trace))
                mine = [x.step for x in alarms if x.detector == name]
                assert mine == ([] if want is None else [want]), (f, semantics, trace)
