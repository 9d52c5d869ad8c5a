"""``nwn reproduce -j N``: stages side by side (nwnlib.experiments.jobs: run_jobs, schedule;
issue 29). Against ``dvc repro`` itself: the same lock entries, cache and run cache, a clean
``dvc status``; independent stages overlap in time, a stage never starts before what it reads
is written, a stage whose fits take every core runs alone; a failing stage or a Ctrl-C stops
the run, which resumes where it stopped. The smoke graph runs side by side in test_pipeline.py."""

from __future__ import annotations

import io
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from nwnlib.experiments import jobs, reproduce, stages

BIN = Path(sys.executable).parent
ENV = {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}


def _run(root: Path, *cmd: str) -> str:
    run = subprocess.run(list(cmd), cwd=root, env=ENV, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    return run.stdout


def _stage(name: str, reads: list[str], seconds: float = 1.0, extra: str = "") -> str:
    """A stage command that logs its start and end times to NAME.log and writes NAME.out."""
    cat = " + ".join(f"open({r!r}).read()" for r in reads) or "''"
    return (f"python -c \"import time; t = time.time(); time.sleep({seconds}); {extra}"
            f"open('{name}.out', 'w').write({cat} + '{name}'); "
            f"open('{name}.log', 'w').write(f'{{t}} {{time.time()}}')\"")


def _project(root: Path, threads: int = 1, fail: str | None = None) -> Path:
    """a and b read a.txt, c reads their outputs, d reads a.txt and lists ``train`` (its fits on
    ``train.threads`` threads), e reads d's output."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "a.txt").write_text("1\n")
    (root / "params.yaml").write_text(f"scale: full\ntrain:\n  threads: {threads}\n")
    stages = {
        "a": {"cmd": _stage("a", ["a.txt"]), "deps": ["a.txt"], "outs": ["a.out"]},
        "b": {"cmd": _stage("b", ["a.txt"], extra="import os, sys; os.path.exists('stop') and sys.exit(3); "
                            if fail == "b" else ""), "deps": ["a.txt"], "outs": ["b.out"]},
        "c": {"cmd": _stage("c", ["a.out", "b.out"], 0.2), "deps": ["a.out", "b.out"],
              "outs": ["c.out"]},
        "d": {"cmd": _stage("d", ["a.txt"]), "deps": ["a.txt"], "params": ["train"],
              "outs": ["d.out"]},
        "e": {"cmd": _stage("e", ["d.out"], 0.2), "deps": ["d.out"], "outs": ["e.out"]},
    }
    (root / "dvc.yaml").write_text(yaml.safe_dump({"stages": stages}, sort_keys=False))
    _run(root, "git", "init", "-q")
    _run(root, str(BIN / "dvc"), "init", "-q")
    _run(root, "git", "add", "-A")
    _run(root, "git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "project")
    return root


def _times(root: Path) -> dict[str, tuple[float, float]]:
    return {f.stem: tuple(map(float, f.read_text().split())) for f in root.glob("*.log")}


def _cache(root: Path) -> list[str]:
    """The files of DVC's cache (the outputs' objects and the run cache's entries)."""
    base = root / ".dvc" / "cache"
    return sorted(str(p.relative_to(base)) for p in base.rglob("*") if p.is_file())


def test_side_by_side_leaves_what_dvc_repro_leaves(tmp_path):
    one = _project(tmp_path / "one")
    two = _project(tmp_path / "two")
    _run(one, str(BIN / "dvc"), "repro")
    out = io.StringIO()
    assert jobs.run_jobs(2, two, out=out, n_cores=2) == 0, out.getvalue()
    assert yaml.safe_load((two / "dvc.lock").read_text()) == yaml.safe_load(
        (one / "dvc.lock").read_text())
    assert _cache(two) == _cache(one) and any(c.startswith("runs") for c in _cache(two))
    assert "Data and pipelines are up to date" in _run(two, str(BIN / "dvc"), "status")
    for f in ("c.out", "e.out"):
        assert (two / f).read_text() == (one / f).read_text()
    t = _times(two)
    assert t["a"][0] < t["b"][1] and t["b"][0] < t["a"][1]           # a and b overlapped
    assert t["c"][0] >= max(t["a"][1], t["b"][1])                     # c after what it reads
    assert t["e"][0] >= t["d"][1]
    text = out.getvalue()
    assert text.startswith("5 stages to run, 2 at a time on 2 cores: expected about"), text
    assert "a | Running stage 'a':" in text and "git add" not in text.replace("(git add", "")
    assert text.rstrip().endswith("5 stages run (git add dvc.lock and the outputs to keep them)")
    assert reproduce.plan(two) == []
    assert jobs.run_jobs(2, two, out=io.StringIO(), n_cores=2) == 0   # nothing to run


def test_a_stage_whose_fits_take_every_core_runs_alone(tmp_path):
    root = _project(tmp_path / "p", threads=2)
    assert stages.stage_threads({"d": ["train"], "a": []}, root) == {"d": 2, "a": 1}
    out = io.StringIO()
    assert jobs.run_jobs(2, root, out=out, n_cores=2) == 0, out.getvalue()
    t = _times(root)
    d0, d1 = t.pop("d")
    for stage, (s0, s1) in t.items():
        assert s1 <= d0 + 0.3 or s0 >= d1 - 0.3, (stage, (s0, s1), (d0, d1))  # no overlap
    assert "d  2 threads" in out.getvalue()


def test_a_failed_stage_stops_the_run_and_it_resumes_there(tmp_path):
    root = _project(tmp_path / "p", fail="b")
    (root / "stop").write_text("")
    out = io.StringIO()
    rc = jobs.run_jobs(2, root, out=out, n_cores=2)
    text = out.getvalue()
    assert rc != 0 and f"b | failed (exit {rc})" in text and "Running stage 'c'" not in text, text
    assert "did not finish: b" in text and "Run it again to resume" in text
    left = reproduce.plan(root)
    assert "b" in left and "c" in left and "a" not in left
    (root / "stop").unlink()
    out = io.StringIO()
    assert jobs.run_jobs(2, root, out=out, n_cores=2) == 0
    assert "Running stage 'a'" not in out.getvalue() and "Running stage 'b'" in out.getvalue()
    assert reproduce.plan(root) == []


def test_a_ctrl_c_stops_every_stage_and_the_run_resumes(tmp_path):
    root = _project(tmp_path / "p")
    for name in ("a", "b"):   # long enough to be stopped while both run
        (root / "dvc.yaml").write_text((root / "dvc.yaml").read_text().replace(
            f"time.sleep(1.0); open('{name}.out'", f"time.sleep(30); open('{name}.out'"))
    proc = subprocess.Popen([str(BIN / "nwn"), "reproduce", "-j", "2"], cwd=root, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    lines, started = [], set()
    for line in proc.stdout:
        lines.append(line)
        if line.startswith(("a | > ", "b | > ")):
            started.add(line[0])
            if started == {"a", "b"}:
                time.sleep(1)
                os.killpg(proc.pid, signal.SIGINT)   # what a terminal's Ctrl-C does
    text = "".join(lines)
    assert proc.wait(timeout=60) == 130, text
    assert "(Ctrl-C)" in text and "Run it again to resume" in text, text
    assert not (root / "a.out").exists() and not (root / "b.out").exists()
    assert {"a", "b", "c"} <= set(reproduce.plan(root))
    (root / "dvc.yaml").write_text((root / "dvc.yaml").read_text().replace("sleep(30)", "sleep(0.1)"))
    assert "sleep(30)" not in (root / "dvc.yaml").read_text()
    assert jobs.run_jobs(2, root, out=io.StringIO(), n_cores=2) == 0
    assert reproduce.plan(root) == []


def _check_schedule(plan, after, seconds, threads, n_jobs, cores):
    slots = {s.stage: s for s in jobs.schedule(plan, after, seconds, threads, n_jobs, cores)}
    assert sorted(slots) == sorted(plan)
    for s in slots.values():
        assert all(slots[d].end <= s.start for d in after.get(s.stage, ()))
        on = [o for o in slots.values() if o.start <= s.start < o.end]
        assert len(on) <= n_jobs or len(on) == 1
        assert sum(threads.get(o.stage, 1) for o in on) <= cores or len(on) == 1
        # a stage waits only when it had to: an input not done, or no room beside the others
        earlier = [t for t in sorted({0.0} | {o.end for o in slots.values()}) if t < s.start]
        for t in earlier:
            ready = all(slots[d].end <= t for d in after.get(s.stage, ()))
            others = [o.stage for o in slots.values() if o.start <= t < o.end]
            assert not (ready and jobs.fits(s.stage, threads, others, n_jobs, cores)), (s, t)
    return slots


def test_schedule_keeps_order_room_and_never_idles_a_ready_stage():
    rng = random.Random(0)
    for _ in range(200):
        n = rng.randint(1, 9)
        plan = [f"s{i}" for i in range(n)]
        after = {s: {plan[j] for j in range(i) if rng.random() < 0.3} for i, s in enumerate(plan)}
        seconds = {s: float(rng.randint(1, 5)) for s in plan}
        threads = {s: rng.choice([1, 1, 2]) for s in plan}
        _check_schedule(plan, after, seconds, threads, rng.randint(1, 3), 2)


def test_schedule_with_stages_already_running_waits_for_them():
    slots = jobs.schedule(["c"], {"c": {"a"}}, {"c": 1.0}, {}, 2, 2, running={"a": 5.0})
    assert [(s.stage, s.start, s.end) for s in slots] == [("a", 0.0, 5.0), ("c", 5.0, 6.0)]
    with pytest.raises(ValueError, match="dependency order: b waits for"):
        jobs.schedule(["b", "a"], {"b": {"a"}}, {}, {}, 1, 2)


def test_the_plan_shows_which_stages_run_together(tmp_path, capsys):
    root = _project(tmp_path / "p")
    assert reproduce.cli(["--root", str(root), "--plan", "-j", "2"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("5 stages to run, 2 at a time on ")
    rows = {re.match(r"\s+\+\S+ \S+\s+(\S+)", line)[1]: line for line in text.splitlines()[1:]}
    assert sorted(rows) == list("abcde") and "beside" in rows["a"]
    assert reproduce.cli(["--root", str(root), "--plan", "-j", "1"]) == 0
    assert capsys.readouterr().out.startswith("5 stages to run, expected about")
    assert not list(root.glob("*.out"))   # --plan runs nothing


@pytest.mark.parametrize(("argv", "message"), [
    (["-j", "0"], "-j must be at least 1, got 0"),
    (["-j", "2", "-s", "a"], "-j 2 runs stages side by side; with -s a one at a time"),
    (["--plan", "--dry"], "--plan shows a plain dvc repro's stages; with --dry"),
])
def test_reproduce_refuses_options_that_do_not_go_together(tmp_path, argv, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        reproduce.cli(["--root", str(tmp_path), *argv])


def test_stage_threads_read_the_fits_parameters(tmp_path):
    (tmp_path / "params.yaml").write_text(textwrap.dedent("""\
        scale: full
        train: {threads: 2}
        parallel: {workers: 2, threads: 1}
        """))
    got = stages.stage_threads({"train@x": ["scale", "train"], "mine@x": ["train.seed"],
                                   "published": ["train", "parallel.threads"],
                                   "beyond": ["parallel.threads"]}, tmp_path)
    assert got == {"train@x": 2, "mine@x": 1, "published": 2, "beyond": 2}
    (tmp_path / "params.yaml").write_text("scale: smoke\ntrain: {threads: 2}\nsmoke: {threads: 1}\n")
    assert stages.stage_threads({"train@x": ["train"]}, tmp_path) == {"train@x": 1}
    shutil.rmtree(tmp_path)
    assert stages.stage_threads({"train@x": ["train"]}, tmp_path) == {"train@x": 1}


def test_the_stage_times_of_a_side_by_side_run_are_kept(tmp_path):
    root = _project(tmp_path / "p")
    assert jobs.run_jobs(2, root, out=io.StringIO(), n_cores=2) == 0
    times = json.loads((root / "build" / "stage_seconds.json").read_text())
    assert set(times["full"]) == set("abcde") and all(v > 0 for v in times["full"].values())
