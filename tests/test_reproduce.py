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
from collections.abc import Sequence
from pathlib import Path

import pytest
import torch

from nwnlib.data.generate import generate
from nwnlib.detect import progress, train
from nwnlib.detect.detector_params import ModelConfig, TrainConfig
from nwnlib.experiments import jobs, reproduce, stages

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
    # fits two at a time (published's runtime record): half their summed seconds
    (tmp_path / "p.json").write_text(json.dumps({"rows": [{"train_seconds": 60}] * 4, "runtime": {
        "side_by_side": {"workers": 2, "threads": 1}}}))
    (tmp_path / "b.json").write_text(json.dumps({"train_seconds": 60, "runtime": {
        "threads": 2, "side_by_side": {"workers": 2, "threads": 1}}}))   # one fit of its own too
    est = reproduce.expected_seconds(["p", "b"], {"p": ["p.json"], "b": ["b.json"]}, {}, tmp_path)
    assert est == {"p": 120 + reproduce.STAGE_OVERHEAD, "b": 60 + reproduce.STAGE_OVERHEAD}


def test_the_time_left_follows_the_pace_of_the_finished_stages():
    """A long stage twice as slow as expected doubles most of the rest; a short one barely
    moves it (the plan counts as PACE_PRIOR seconds of stages on time)."""
    clock = iter([0.0, 0.0, 3000.0, 3000.0, 3010.0]).__next__
    p = reproduce.Progress(["a", "b", "c"], {"a": 1500.0, "b": 600.0, "c": 1200.0}, clock=clock)
    assert "about 55.0 min left" in p.line("Running stage 'a':")
    p.line("Updating lock file 'dvc.lock'")                 # a: 3000 s for 1500 expected
    pace = (3000 + stages.PACE_PRIOR) / (1500 + stages.PACE_PRIOR)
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


# nwn reproduce's own arguments: --root and --plan anywhere, the rest dvc repro's, -- dropped

@pytest.fixture()
def fake_dvc(tmp_path, monkeypatch) -> Path:
    """``dvc`` replaced by a script that writes the arguments it got (JSON) and exits 0."""
    log, script = tmp_path / "fake" / "argv.json", tmp_path / "fake" / "dvc"
    script.parent.mkdir()
    script.write_text(f"#!{sys.executable}\nimport json, sys\n"
                      f"open({str(log)!r}, 'w').write(json.dumps(sys.argv[1:]))\n")
    script.chmod(0o755)
    monkeypatch.setattr(reproduce, "dvc_executable", lambda: str(script))   # one at a time
    monkeypatch.setattr(jobs, "dvc_executable", lambda: str(script))        # side by side
    return log


@pytest.mark.parametrize(("argv", "to_dvc"), [
    (["--force", "--root", "ROOT"], ["--force"]),
    (["--root", "ROOT", "--dry"], ["--dry"]),
    (["--root=ROOT", "--", "--dry"], ["--dry"]),
    (["--", "--force", "-s", "c"], ["--force", "-s", "c"]),            # --root left out: .
    (["-s", "--root", "ROOT", "b", "--", "--force-downstream", "--"], ["-s", "b", "--force-downstream"]),
    (["c", "--root", "ROOT", "--", "--root", "-h"], ["c", "--root", "-h"]),   # after --: DVC's
    (["--root", "ROOT"], []),
])
def test_reproduce_takes_its_options_anywhere_and_hands_dvc_the_rest(chain, fake_dvc, monkeypatch,
                                                                       argv, to_dvc):
    """One at a time (``-j 1``, anywhere): one ``dvc repro`` with the rest of the arguments."""
    monkeypatch.chdir(chain)
    out = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    argv = [a.replace("ROOT", str(chain)) for a in argv]
    assert reproduce.cli(["-j", "1", *argv]) == 0
    assert json.loads(fake_dvc.read_text()) == ["repro", *to_dvc]
    first = out.getvalue().splitlines()[0]
    assert first.startswith("4 stages to run" if not to_dvc else "dvc repro with options"), first


@pytest.mark.parametrize("argv", [["--root", "ROOT"], ["--force", "--root", "ROOT", "-j", "2"]])
def test_reproduce_runs_each_stage_as_its_own_dvc_repro_by_default(chain, fake_dvc, monkeypatch,
                                                                   argv):
    """Side by side (the default on 2 cores, or ``-j 2``): each stage its own
    ``dvc --wait-for-lock repro --single-item [--force] STAGE``."""
    monkeypatch.setattr(reproduce, "cores", lambda: 2)
    out = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    order = reproduce.plan(chain)
    assert reproduce.cli([a.replace("ROOT", str(chain)) for a in argv]) == 0
    last = json.loads(fake_dvc.read_text())
    force = ["--force"] if "--force" in argv else []
    assert last[:-1] == ["--wait-for-lock", "repro", "--single-item", *force] and last[-1] in order
    text = out.getvalue()
    assert text.startswith("4 stages to run, 2 at a time on 2 cores"), text
    assert all(f"] {s} | " in text for s in order), text


def test_reproduce_plan_lists_the_stages_and_runs_nothing(chain, fake_dvc, monkeypatch, capsys):
    class NoSubprocess:
        def __getattr__(self, name):
            raise AssertionError(f"--plan started a process (subprocess.{name})")

    order = reproduce.plan(chain)
    monkeypatch.setattr(reproduce, "subprocess", NoSubprocess())
    assert reproduce.cli(["--plan", "--root", str(chain), "-j", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("4 stages to run, expected about") and out.count("\n") == 1, out
    assert out.index(f"({order[0]} ") < out.index(f", {order[1]} ") < out.index(f", {order[2]} ")
    assert not fake_dvc.exists() and not list(chain.glob("*.out"))
    with pytest.raises(ValueError, match="--plan"):   # a plain dvc repro's plan, not --force's
        reproduce.cli([f"--root={chain}", "--force", "--plan", "-j", "1"])
    assert reproduce.cli([f"--root={chain}", "--force", "--plan", "-j", "2"]) == 0   # side by side
    assert capsys.readouterr().out.startswith("4 stages to run, 2 at a time on ")
    with pytest.raises(FileNotFoundError, match="dvc.yaml: no pipeline there"):
        reproduce.cli(["--plan", f"--root={chain / 'fake'}"])
    with pytest.raises(SystemExit) as help_:
        reproduce.cli(["-h"])
    assert help_.value.code == 0 and "--plan" in capsys.readouterr().out


# a run that stops: the committed files DVC removed are put back

def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=repo,
                          check=True, capture_output=True, text=True).stdout


COMMITTED = {"figures/table1.md": b"| case |\r\n|---|\n", "figures/metrics/m.json": b'{"f1": 1}\n',
             "figures/[v] 1.csv": bytes(range(256)), "README.md": b"readme\n", "gone.txt": b"gone\n"}


@pytest.fixture()
def committed(tmp_path) -> Path:
    """A git repository with :data:`COMMITTED` committed (one name a pathspec would read as a
    pattern, one file not text), then: README.md edited, notes.txt new, gone.txt deleted."""
    repo = tmp_path / "repo"
    for name, data in COMMITTED.items():
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        (repo / name).write_bytes(data)
    _git(repo, "init", "-q")
    _git(repo, "config", "core.autocrlf", "false")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "results")
    (repo / "README.md").write_bytes(b"readme, edited\n")
    (repo / "notes.txt").write_bytes(b"mine\n")
    (repo / "gone.txt").unlink()          # deleted before the run: stays deleted
    return repo


def _stage(removes: Sequence[str], rewrites: Sequence[str] = (), then: str = "sys.exit(1)") -> list[str]:
    """A fake ``dvc repro``: stage table1 starts, removes and rewrites files as DVC and a
    notebook would, then ``then``."""
    return [sys.executable, "-c", textwrap.dedent(f"""\
        import os, signal, sys, time
        print("Running stage 'table1':", flush=True)
        for f in {list(removes)!r}:
            os.remove(f)
        for f in {list(rewrites)!r}:
            open(f, "wb").write(b"half written")
        {then}
        """)]


def test_a_failed_run_puts_back_the_committed_files_it_removed(committed):
    out = io.StringIO()
    rc = reproduce.run(root=committed, out=out, command=_stage(
        ["figures/table1.md", "figures/[v] 1.csv", "figures/metrics/m.json"],
        rewrites=["figures/metrics/m.json"]))
    text = out.getvalue()
    assert rc == 1
    for name in ("figures/table1.md", "figures/[v] 1.csv"):
        assert (committed / name).read_bytes() == COMMITTED[name], name
    assert (committed / "figures/metrics/m.json").read_bytes() == b"half written"   # the stage's
    assert (committed / "README.md").read_bytes() == b"readme, edited\n"           # not overwritten
    assert (committed / "notes.txt").read_bytes() == b"mine\n" and not (committed / "gone.txt").exists()
    assert sorted(_git(committed, "status", "--porcelain").splitlines()) == [
        " D gone.txt", " M README.md", " M figures/metrics/m.json", "?? notes.txt"]
    assert "restored 2 committed files" in text and "table1" in text.splitlines()[-1], text


def test_an_interrupted_run_puts_back_the_committed_files_it_removed(committed):
    out = io.StringIO()   # a Ctrl-C: this process gets a SIGINT while DVC stops its stage
    rc = reproduce.run(root=committed, out=out, command=_stage(
        ["figures/table1.md"], then="os.kill(os.getppid(), signal.SIGINT); time.sleep(0.5)"))
    assert rc == 130, out.getvalue()
    assert (committed / "figures/table1.md").read_bytes() == COMMITTED["figures/table1.md"]
    assert "restored 1 committed file " in out.getvalue(), out.getvalue()


@pytest.mark.parametrize("why", ["not a work tree", "no git"])
def test_without_git_a_stopped_run_says_it_restores_nothing(tmp_path, monkeypatch, why):
    (tmp_path / "t.md").write_text("x\n")
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    if why == "no git":
        monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    out = io.StringIO()
    assert reproduce.run(root=tmp_path, out=out, command=_stage(["t.md"])) == 1
    lines = [ln for ln in out.getvalue().splitlines() if "restore" in ln]
    assert len(lines) == 1 and "nothing restored" in lines[0], out.getvalue()
    assert ("git not found" if why == "no git" else "not a git repository") in lines[0], lines


def test_a_stage_that_stops_still_runs_again_after_the_restore(chain):
    """With DVC: b's committed output is put back, and b still runs next time (its dependency,
    a's output, changed; DVC compares dependencies as well as outputs with dvc.lock). Outputs
    put back that match dvc.lock for unchanged inputs are the stage's result: it counts as done."""
    (chain / "dvc.yaml").write_text(textwrap.dedent("""\
        stages:
          a: {cmd: cp a.txt a.out, deps: [a.txt], outs: [{a.out: {cache: false}}]}
          b: {cmd: test ! -e stop && cp a.out b.out, deps: [a.out], outs: [{b.out: {cache: false}}]}
          c: {cmd: cp b.out c.out, deps: [b.out], outs: [{c.out: {cache: false}}]}
        """))
    _dvc(chain, "repro")
    _git(chain, "add", "-A")
    _git(chain, "commit", "-qm", "results")
    (chain / "a.txt").write_text("2\n")
    (chain / "stop").write_text("")               # b fails (after DVC removed b.out)
    assert reproduce.plan(chain) == ["a", "b", "c"]
    out = io.StringIO()
    assert reproduce.run(root=chain, out=out) != 0
    text = out.getvalue()
    assert (chain / "b.out").read_text() == "1\n" and (chain / "a.out").read_text() == "2\n"
    assert "restored 1 committed file " in text and "b did not finish and runs again" in text, text
    assert "Run it again to resume: 2 stages left from b" in text
    assert reproduce.plan(chain) == ["b", "c"]
    (chain / "stop").unlink()
    assert reproduce.run(root=chain, out=io.StringIO()) == 0 and (chain / "c.out").read_text() == "2\n"
    _git(chain, "commit", "-qam", "rerun")
    (chain / "b.out").write_text("edited\n")      # b runs: its output is not dvc.lock's
    (chain / "stop").write_text("")
    assert reproduce.plan(chain) == ["b", "c"]
    out = io.StringIO()
    assert reproduce.run(root=chain, out=out) != 0
    assert (chain / "b.out").read_text() == "2\n" and reproduce.plan(chain) == []
    assert "b's restored outputs match dvc.lock: it counts as done" in out.getvalue(), out.getvalue()
