"""``make reproduce``'s progress (nwnlib.experiments.reproduce, nwnlib.detect.progress): the plan
of stages against what DVC then runs, the stage lines and their times, the exit status, and a
fit's epoch lines. The whole smoke graph, interrupted and resumed, is in test_pipeline.py."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from nwnlib.data.generate import generate
from nwnlib.detect import progress, train
from nwnlib.detect.detector_params import ModelConfig, TrainConfig
from nwnlib.experiments import reproduce

BIN = Path(sys.executable).parent


def _dvc(root: Path, *args: str) -> str:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
    run = subprocess.run([str(BIN / "dvc"), *args], cwd=root, env=env, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout


@pytest.fixture()
def chain(tmp_path) -> Path:
    """A DVC project of three stages: a (reads a.txt) -> b (reads a's output) -> c, and d alone."""
    (tmp_path / "a.txt").write_text("1\n")
    (tmp_path / "d.txt").write_text("1\n")
    (tmp_path / "params.yaml").write_text("scale: smoke\n")
    (tmp_path / "dvc.yaml").write_text(textwrap.dedent("""\
        stages:
          a: {cmd: cp a.txt a.out, deps: [a.txt], outs: [a.out]}
          b: {cmd: cp a.out b.out, deps: [a.out], outs: [b.out]}
          c: {cmd: cp b.out c.out, deps: [b.out], outs: [c.out]}
          d: {cmd: cp d.txt d.out, deps: [d.txt], outs: [d.out]}
        """))
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    _dvc(tmp_path, "init", "-q")
    return tmp_path


def _ran(dvc_output: str) -> list[str]:
    return [line.split("'")[1] for line in dvc_output.splitlines()
            if line.startswith("Running stage")]


def test_the_plan_is_what_dvc_repro_then_runs(chain):
    first = reproduce.plan(chain)                # nothing run yet: a fresh clone
    assert sorted(first) == ["a", "b", "c", "d"] and first.index("a") < first.index("b") < first.index("c")
    assert _ran(_dvc(chain, "repro")) == first
    assert reproduce.plan(chain) == []
    (chain / "a.txt").write_text("2\n")        # upstream change: everything downstream reruns
    assert reproduce.plan(chain) == ["a", "b", "c"]
    assert _ran(_dvc(chain, "repro")) == ["a", "b", "c"]
    (chain / "dvc.yaml").write_text((chain / "dvc.yaml").read_text().replace(
        "cp d.txt d.out", "cp  d.txt d.out"))   # a command edited: that stage only
    assert reproduce.plan(chain) == ["d"]
    assert _ran(_dvc(chain, "repro")) == ["d"]


def test_run_shows_each_stage_and_keeps_its_seconds(chain):
    order, out = reproduce.plan(chain), io.StringIO()
    assert reproduce.run(root=chain, out=out) == 0
    text = out.getvalue()
    assert text.splitlines()[0].startswith("4 stages to run, expected about")
    for k, stage in enumerate(order, 1):
        assert f"[{k}/4] {stage} | " in text and f"Running stage '{stage}':" in text
    assert text.splitlines()[-1].startswith("done in ") and "4 stages run" in text
    times = json.loads((chain / "build" / "stage_seconds.json").read_text())
    assert set(times) == {"smoke"} and set(times["smoke"]) == set("abcd")
    out = io.StringIO()
    assert reproduce.run(root=chain, out=out) == 0
    assert out.getvalue().startswith("every stage is up to date: nothing to run")


def test_run_reports_a_failed_stage_and_how_to_resume(chain):
    (chain / "dvc.yaml").write_text((chain / "dvc.yaml").read_text().replace(
        "cp b.out c.out", "exit 3"))
    out = io.StringIO()
    k = reproduce.plan(chain).index("c") + 1
    rc = reproduce.run(root=chain, out=out)
    text = out.getvalue()
    assert rc != 0 and f"[{k}/4] c | " in text, text
    assert "Run it again to resume" in text and "from c" in text


def test_estimates_come_from_the_metrics_a_stage_wrote(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps({"train_seconds": 100.0,
                                                 "rows": [{"seconds": 5}, {"n": 9}]}))
    est = reproduce.expected_seconds(["s", "t", "u"], {"s": ["m.json"], "t": ["missing.json"]},
                                     {"u": 7.5}, tmp_path)
    assert est == {"s": 100.0 + 5 + reproduce.STAGE_OVERHEAD, "t": reproduce.STAGE_OVERHEAD,
                   "u": 7.5}


def test_the_time_left_follows_the_pace_of_the_finished_stages():
    """A long stage twice as slow as expected doubles most of the rest; a short one barely
    moves it (the plan counts as PACE_PRIOR seconds of stages on time)."""
    clock = iter([0.0, 0.0, 3000.0, 3000.0, 3010.0]).__next__
    p = reproduce.Progress(["a", "b", "c"], {"a": 1500.0, "b": 600.0, "c": 1200.0}, clock=clock)
    assert "about 55.0 min left" in p.line("Running stage 'a':")
    p.line("Updating lock file 'dvc.lock'")                 # a: 3000 s for 1500 expected
    pace = (3000 + reproduce.PACE_PRIOR) / (1500 + reproduce.PACE_PRIOR)
    assert pace > 1.8
    assert (f"[2/3] b | 50.0 min elapsed | about {reproduce.duration(pace * 1800)} left"
            in p.line("Running stage 'b':"))
    assert p.line("Running stage 'zz':").startswith("[?] zz | ")   # one the plan did not name
    clock = iter([0.0, 0.0, 13.0, 13.0]).__next__
    q = reproduce.Progress(["m", "n"], {"m": 20.0, "n": 6000.0}, clock=clock)
    q.line("Running stage 'm':")
    q.line("Updating lock file 'dvc.lock'")                 # m: 13 s for 20 expected
    assert 0.97 < q.left() / 6000 < 1.0
    assert "about 1 h 38 min left" in q.line("Running stage 'n':")


def test_a_fit_prints_one_line_per_epoch_and_a_last_line(capsys):
    d = generate("forbidden_zone", 40, 0)
    tc = TrainConfig(epochs=3, patience=10, threads=1)
    y = [int(r["label"]) for r in d.labels]
    result = train.fit(d.trajectories, y, ModelConfig(d_model=16, heads=2, ff=16, layers=1,
                                                        head_hidden=8), tc, progress="tiny fz")
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split(" | ")[0].split(" val_loss")[0] for ln in lines[:-1]] == [
        f"tiny fz: epoch {k}/3 loss {h['train_loss']:.3f}" for k, h in
        enumerate(result.history, 1)]
    assert lines[-1].startswith("tiny fz: done, 3 epochs in ")
    quiet = train.fit(d.trajectories, y, ModelConfig(d_model=16, heads=2, ff=16, layers=1,
                                                     head_hidden=8), tc)
    assert capsys.readouterr().err == ""                  # progress=False: silent
    assert quiet.history == result.history                # and the same fit, bit for bit
    for (k, a), (_, b) in zip(quiet.model.state_dict().items(), result.model.state_dict().items(),
                              strict=True):
        assert torch.equal(a, b), k


def test_durations_read_as_a_person_would():
    assert [progress.duration(s) for s in (0.4, 89, 90, 3599, 3600, 7260)] == [
        "0 s", "89 s", "1.5 min", "60.0 min", "1 h 00 min", "2 h 01 min"]


def test_reproduce_outside_a_pipeline_or_with_a_broken_dvc_yaml_names_the_file(tmp_path, capsys):
    from nwnlib.cli import main

    assert main(["reproduce", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'dvc.yaml'}: no pipeline there" in err
    (tmp_path / "dvc.yaml").write_text("stages:\n  a: {cmd: true, deps: [x\n")
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    _dvc(tmp_path, "init", "-q")
    assert main(["reproduce", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'dvc.yaml'}: unable to read" in err and "line 2" in err, err
