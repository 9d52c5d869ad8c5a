"""The reproduction pipeline end to end (issue "Reproduction"): ``make reproduce``'s command
(``nwn reproduce``, i.e. ``dvc repro`` with progress) at smoke scale in a copy of the working
tree, interrupted by a Ctrl-C inside a stage and run again (it resumes: the finished stages are not
run again), its outputs, nbval over the notebooks in that copy (where the pipeline's build/
exists), ``dvc status`` of the repository itself, and that every stage's deps hold every project
module its notebook loads (recorded by :mod:`nwnlib.experiments.notebook` in the smoke graph).

The smoke graph is the whole graph of ``dvc.yaml`` with ``scale: smoke``: every stage and every
notebook runs, with few trajectories, 1 epoch and 2 simulator samples per move.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from nwnlib.data.cases import CASES
from nwnlib.experiments.notebook import MODULES_ENV

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _env(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env['PATH']}"
    env["PYTHONPATH"] = str(copy)  # the copy's package, not the editable install's
    env["DVC_NO_ANALYTICS"] = "1"
    env["NWN_SCALE"] = "smoke"
    env["NWN_FIGURES"] = str(copy / "figures")
    return env


def copy_tree(dest: Path) -> Path:
    """The working tree (tracked and untracked files git does not ignore) copied to ``dest``."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split("\0")
    for f in filter(None, files):
        src = ROOT / f
        if src.is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    return dest


LOADED = Path("build") / "loaded_modules"   # in the smoke copy: each stage's modules (MODULES_ENV)


def stage_deps(root: Path) -> dict[str, tuple[list[str], str | None]]:
    """Every stage of ``root``'s dvc.yaml as DVC resolves it (a foreach's items: ``train@case``):
    its deps and its executed notebook (its output under build/notebooks/)."""
    from dvc.repo import Repo

    with contextlib.chdir(root), Repo(".") as repo:
        return {st.name: ([d.def_path for d in st.deps],
                          next((o.def_path for o in st.outs
                                if o.def_path.startswith("build/notebooks/")), None))
                for st in repo.index.stages}


def uncovered(files: list[str], deps: list[str]) -> list[str]:
    """The paths of ``files`` that neither ``deps`` nor a folder above them in ``deps`` hold."""
    held = set(deps)
    return [f for f in files if f not in held and not any(str(p) in held
                                                           for p in Path(f).parents)]


def undeclared(records: dict[str, dict], stages: dict[str, tuple[list[str], str | None]]
               ) -> list[str]:
    """One line per module a stage loaded (``records``: the runner's JSON by executed notebook)
    that none of its deps holds."""
    out = []
    for name, (deps, executed) in stages.items():
        modules = records.get(executed, {}).get("modules", {})
        files = {f: m for m, f in modules.items()}
        out += [f"{name}: {f} ({files[f]}) is loaded but not among its deps"
                for f in uncovered(sorted(files), deps)]
    return out


def test_uncovered_accepts_a_file_or_a_folder_above_it():
    assert uncovered(["nwnlib/ltl/syntax.py", "nwnlib/core/env.py", "nwnlib/core/nwn.py",
                      "/elsewhere/nwnlib/x.py"], ["nwnlib/ltl", "nwnlib/core/nwn.py"]) == [
        "nwnlib/core/env.py", "/elsewhere/nwnlib/x.py"]
    stages = {"a": (["nwnlib/ltl"], "build/notebooks/a.ipynb"), "b": ([], None)}
    records = {"build/notebooks/a.ipynb": {"modules": {"nwnlib.ltl.syntax": "nwnlib/ltl/syntax.py",
                                                       "nwnlib": "nwnlib/__init__.py"}}}
    assert undeclared(records, stages) == [
        "a: nwnlib/__init__.py (nwnlib) is loaded but not among its deps"]


INTERRUPTED = "train@forbidden_zone"   # the stage the Ctrl-C stops (after model, lowlevel, generate)


def _reproduce(copy: Path, interrupt_at: str | None = None) -> tuple[int, str]:
    """``nwn reproduce`` in ``copy``: its exit status and output; with ``interrupt_at``, a
    Ctrl-C (SIGINT to its process group, as a terminal sends it) 2 s into that stage."""
    env = {**_env(copy), MODULES_ENV: str(copy / LOADED)}   # each stage's modules recorded
    proc = subprocess.Popen([str(BIN / "nwn"), "reproduce"], cwd=copy, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if interrupt_at and f"Running stage '{interrupt_at}'" in line:   # after "stage | "
            time.sleep(2)
            os.killpg(proc.pid, signal.SIGINT)
            interrupt_at = None
    return proc.wait(timeout=600), "".join(lines)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> tuple[Path, str, str]:
    """The smoke graph in a copy: interrupted in :data:`INTERRUPTED`, then resumed. The copy
    and the two outputs."""
    copy = copy_tree(tmp_path_factory.mktemp("repo"))
    for stale in (copy / "figures").glob("**/*"):
        if stale.is_file():
            stale.unlink()  # every figure must come from this run
    params = yaml.safe_load((copy / "params.yaml").read_text())
    params["scale"] = "smoke"
    (copy / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    (copy / LOADED).mkdir(parents=True)
    rc, first = _reproduce(copy, INTERRUPTED)
    assert rc != 0 and f"] {INTERRUPTED} | " in first, first[-4000:]
    rc, resumed = _reproduce(copy)
    assert rc == 0, resumed[-8000:]
    return copy, first, resumed


@pytest.fixture(scope="module")
def smoke_repo(smoke_run) -> Path:
    return smoke_run[0]


def test_an_interrupted_reproduce_resumes_at_the_stage_it_stopped_in(smoke_run):
    """``nwn reproduce`` runs the stages side by side (as many as the cores allow): the Ctrl-C
    stops every running stage; each stage DVC had recorded before it runs once, and not again."""
    copy, first, resumed = smoke_run
    finished = [m[1] for m in re.finditer(r"^(\S+) \| Updating lock file", first, re.M)]
    assert {"model", "lowlevel", "generate@forbidden_zone"} <= set(finished), first[-2000:]
    stopped = first.rstrip().splitlines()[-1]
    assert "(Ctrl-C)" in stopped and "Run it again to resume" in stopped, first[-2000:]
    assert INTERRUPTED in stopped.split("did not finish: ")[1].split(".")[0], stopped
    for stage in finished:   # done before the Ctrl-C: each ran once, and not again
        assert f"Running stage '{stage}':" in first and f"Running stage '{stage}':" not in resumed
    assert f"Running stage '{INTERRUPTED}':" in resumed
    plan = [line for line in resumed.splitlines() if re.match(r"\[\d+/\d+\] ", line)]
    n = int(plan[0].split("/")[1].split("]")[0])
    assert len(plan) == n and f": {n} stages run" in resumed.rstrip().splitlines()[-1], resumed[-500:]
    times = json.loads((copy / "build" / "stage_seconds.json").read_text())["smoke"]
    assert set(finished) <= set(times) and all(v > 0 for v in times.values())
    head = first.splitlines()[0]
    assert "stages to run, " in head and " at a time on " in head and "expected about" in head


def test_reproduce_shows_every_fits_epochs(smoke_run):
    _, _, resumed = smoke_run
    # papermill --log-output forwards the notebooks' output; each fit prints its epochs
    assert "paper forbidden_zone: epoch 1/1" in resumed and "team recurrency: epoch 1/1" in resumed
    assert "conditioned: epoch 1/1" in resumed and "ablation onehot: epoch 1/1" in resumed
    assert "paper Dataset1 readme (1/" in resumed


def test_every_stage_depends_on_every_module_it_loads(smoke_repo):
    """Issue 27: ``dvc repro`` reruns a stage when its code changed only if each project module
    its notebook loads (its kernel's ``sys.modules`` after the last cell, and the runner's) is a
    dep, or a folder above it is. Every stage is recorded (each runs through the runner)."""
    records = {f"build/notebooks/{f.stem}.ipynb": json.loads(f.read_text())
               for f in (smoke_repo / LOADED).glob("*.json") if not f.name.startswith(".")}
    stages = stage_deps(smoke_repo)
    assert sorted(records) == sorted(nb for _, nb in stages.values()), sorted(records)
    assert all("nwnlib/experiments/notebook.py" in r["modules"].values() for r in records.values())
    problems = undeclared(records, stages)
    assert not problems, "\n".join(problems)


def test_smoke_repro_writes_table1_with_seven_cases(smoke_repo):
    rows = list(csv.DictReader((smoke_repo / "figures" / "table1.csv").open()))
    assert [r["case"] for r in rows] == list(CASES)
    for r in rows:
        for k in ("accuracy", "precision", "recall", "f1", "paper_accuracy", "paper_f1",
                  "monitor_f1"):
            assert 0.0 <= float(r[k]) <= 1.0, (r["case"], k, r[k])


def test_smoke_repro_writes_every_declared_figure(smoke_repo):
    stages = yaml.safe_load((smoke_repo / "dvc.yaml").read_text())["stages"]
    params = yaml.safe_load((smoke_repo / "params.yaml").read_text())
    declared = []
    for stage in stages.values():
        items: list[tuple[str, str] | None] = [None]   # (${key}, ${item}) of each instance
        if isinstance(stage.get("foreach"), dict):       # a mapping written in dvc.yaml
            items = [(str(k), str(v)) for k, v in stage["foreach"].items()]
        elif "foreach" in stage:   # "${section.key}" of params.yaml
            section, key = stage["foreach"].strip("${}").split(".")
            items = [(str(v), str(v)) for v in params[section][key]]
        body = stage.get("do", stage)
        for item in items:
            for key in ("outs", "metrics", "plots"):
                for out in body.get(key, []):
                    path = next(iter(out)) if isinstance(out, dict) else out
                    if item is not None:
                        path = path.replace("${key}", item[0]).replace("${item}", item[1])
                    if path.startswith("figures/"):
                        declared.append(path)
    assert len(declared) > 60 and "figures/metrics/ablation_layers_1.json" in declared
    assert "figures/table2.md" in declared and "figures/metrics/beyond.json" in declared
    assert "figures/metrics/online_low_level.json" in declared
    for path in declared:
        f = smoke_repo / path
        assert f.is_file() and f.stat().st_size > 0, path


def test_smoke_metrics_record_their_runtime(smoke_repo):
    """Every metrics JSON of the graph says what ran it (``nwnlib.experiments.runtime``): the
    device, the threads of its fits as params.yaml sets them at smoke scale, torch's version."""
    import torch

    params = yaml.safe_load((smoke_repo / "params.yaml").read_text())
    threads = params["smoke"]["threads"]
    side = {"workers": params["parallel"]["workers"],
            "threads": min(threads, params["parallel"]["threads"])}
    files = sorted((smoke_repo / "figures" / "metrics").glob("*.json"))
    assert len(files) > 40
    for f in files:
        rt = json.loads(f.read_text())["runtime"]
        assert rt["device"] == "cpu" and rt["gpu"] is None, f.name
        assert rt["torch"] == torch.__version__ and rt["cores"] == os.cpu_count(), f.name
        if f.name.startswith(("train_", "ablation_")) or f.name == "beyond.json":
            assert rt["threads"] == threads, f.name
        if f.name.startswith("published") or f.name == "beyond.json":
            assert rt["side_by_side"] == side, f.name
        else:
            assert "side_by_side" not in rt, f.name
        if f.name.startswith("published"):
            assert "threads" not in rt, f.name


def test_smoke_monitor_is_exact_on_mission_cases(smoke_repo):
    for case in CASES:
        m = json.loads((smoke_repo / "figures" / "metrics" / f"train_{case}.json").read_text())
        if CASES[case].kind == "mission":
            assert m["monitor"]["f1"] == 1.0 and m["monitor"]["accuracy"] == 1.0, case
        else:  # the monitor cannot see timing: it calls every low-level run normal
            assert m["monitor"]["tp"] == 0, case


def test_smoke_published_stage(smoke_repo):
    out = json.loads((smoke_repo / "figures" / "metrics" / "published.json").read_text())
    assert out["available"]
    labels = {(r["dataset"], r["labels"]) for r in out["rows"]}
    assert len(labels) == 8 + 4


def test_smoke_table2_and_the_choice_of_layers(smoke_repo):
    all_params = yaml.safe_load((smoke_repo / "params.yaml").read_text())
    params, cap = all_params["ablation"], min(all_params["smoke"]["epochs"], all_params["ablation"]["epochs"])
    rows = list(csv.DictReader((smoke_repo / "figures" / "table2.csv").open()))
    assert [r["ablation"] for r in rows] == [*params["configs"], "paper"]
    layers = list(csv.DictReader((smoke_repo / "figures" / "layers.csv").open()))
    assert [int(r["layers"]) for r in layers] == sorted(params["layers"])
    assert [r["chosen"] for r in layers].count("yes") == 1
    summary = json.loads((smoke_repo / "figures" / "metrics" / "ablation.json").read_text())
    best = min(layers, key=lambda r: (float(r["val_loss"]), int(r["layers"])))
    assert summary["chosen_layers"] == int(best["layers"])
    for name in params["configs"]:   # at most ablation.epochs (shrunk by smoke), on the same split
        run = json.loads((smoke_repo / "figures" / "metrics" / f"ablation_{name}.json").read_text())
        assert run["trained"] == "here" and 1 <= run["epochs"] <= cap and run["n"] == int(rows[-1]["n"])


def test_smoke_beyond_stage(smoke_repo):
    out = json.loads((smoke_repo / "figures" / "metrics" / "beyond.json").read_text())
    assert list(out["localisation"]) == list(CASES)
    assert list(out["conditioned"]["cases"]) == list(CASES)
    assert len(out["conditioned"]["held_out"]) == 4
    assert list(out["cross_environment"]["cases"]) == list(CASES)
    assert out["cross_environment"]["environment"] == "office_floor"
    for row in out["cross_environment"]["cases"].values():   # every fit says how long it took
        assert row["epochs_here"] >= 1 and row["train_seconds_here"] > 0


def test_nbval_over_the_notebooks_after_the_smoke_graph(smoke_repo):
    run = subprocess.run([str(BIN / "pytest"), "--nbval-lax", "-p", "no:cacheprovider", "-q",
                          "-o", "addopts=", "notebooks"], cwd=smoke_repo, env=_env(smoke_repo),
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-6000:]


def committed_changes(status: dict) -> list[str]:
    """What ``dvc status --json`` reports beyond the pipeline's intermediates under build/ (a
    clone has no DVC cache, so those are absent by design): changed sources, parameters,
    commands or committed figures — what would mean dvc.lock does not match the commit."""
    out = []
    for stage, entries in status.items():
        for entry in entries:
            if isinstance(entry, str):  # "changed command", "always changed", ...
                out.append(f"{stage}: {entry}")
                continue
            for kind, paths in entry.items():
                if not isinstance(paths, dict):
                    out.append(f"{stage}: {kind}: {paths}")
                    continue
                out += [f"{stage}: {kind}: {p} {what}" for p, what in paths.items()
                        if not p.startswith("build/")]
    return out


def test_committed_changes_ignores_only_build_intermediates():
    status = {"lowlevel": [{"changed outs": {"build/lowlevel": "not in cache"}}],
              "generate@x": [{"changed deps": {"build/lowlevel": "deleted",
                                               "nwnlib/generate.py": "modified"}}],
              "train@x": [{"changed deps": {"params.yaml": {"train.epochs": 3}}}],
              "report": ["changed command"]}
    assert committed_changes(status) == [
        "generate@x: changed deps: nwnlib/generate.py modified",
        "train@x: changed deps: params.yaml {'train.epochs': 3}", "report: changed command"]


def test_dvc_lock_matches_the_committed_pipeline():
    run = subprocess.run([str(BIN / "dvc"), "status", "--json"], cwd=ROOT, env=_env(ROOT),
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert committed_changes(json.loads(run.stdout)) == []


def marked(status: dict, path: str) -> set[str]:
    """The stages ``dvc status --json`` reports ``path``, or a folder above it, changed in."""
    out = set()
    for stage, entries in status.items():
        for entry in entries:
            changed = entry.get("changed deps", {}) if isinstance(entry, dict) else {}
            if uncovered([path], [p for p, what in changed.items() if isinstance(what, str)]) == []:
                out.add(stage)
    return out


ALL_STAGES = "*"
# a module edited -> (stages that load it, some stages that do not), as the smoke graph records
EDITED = {
    "nwnlib/experiments/config.py": (ALL_STAGES, []),   # params.yaml as dataclasses: all of them
    # the detector families behind one interface: whatever fits or reads a checkpoint
    "nwnlib/detect/team.py": ([*(f"train@{c}" for c in CASES), *(f"team@{c}" for c in CASES),
                               "published", "published_team", "beyond", "report"],
                              ["model", "lowlevel", *(f"generate@{c}" for c in CASES)]),
    # the simulators: the low-level stage only
    "nwnlib/lowlevel/planner.py": (["lowlevel"], ["model", "table1",
                                                  *(f"generate@{c}" for c in CASES),
                                                  *(f"train@{c}" for c in CASES)]),
}


def test_editing_a_module_marks_the_stages_that_load_it(tmp_path):
    """``dvc status`` before and after editing modules in a copy of the tree (no stage runs):
    each stage that loads one is marked (changed deps: the file or a folder above it), a stage
    that does not is not. Before and after, not a clean status: dvc.lock may lag dvc.yaml."""
    copy = copy_tree(tmp_path / "repo")

    def status() -> dict:
        run = subprocess.run([str(BIN / "dvc"), "status", "--json"], cwd=copy, env=_env(copy),
                             capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        return json.loads(run.stdout or "{}")

    stages = stage_deps(copy)
    before = status()
    for module in EDITED:
        with (copy / module).open("a") as f:
            f.write("\n# edited\n")
    after = status()
    for module, (loads, skips) in EDITED.items():
        loads = set(stages) if loads == ALL_STAGES else set(loads)
        assert loads <= set(stages) and set(skips) <= set(stages), module
        now = marked(after, module)
        assert loads <= now, (module, "not marked:", sorted(loads - now))
        assert not now & set(skips), (module, "marked, not loading it:", sorted(now & set(skips)))
        was = marked(before, module)   # where dvc.lock is up to date: exactly those depending
        depending = {s for s, (deps, _) in stages.items() if not uncovered([module], deps)}
        assert now - was == depending - was, module


def test_ablation_run_trains_at_most_ablation_epochs_and_reuses_the_configured_layers(tmp_path):
    import dataclasses

    from nwnlib import pipeline
    from nwnlib.data.generate import generate
    from nwnlib.data.trajlog import write_dataset

    params = pipeline.load(ROOT / "params.yaml", "smoke")
    small = dataclasses.replace(params.model, d_model=32, heads=4, ff=64, head_hidden=16)
    params = dataclasses.replace(params, model=small,
                                 ablation=dataclasses.replace(params.ablation, epochs=1))
    d = generate("simultaneity", 40, seed=2)
    write_dataset(tmp_path / "sim", d.trajectories, d.labels, d.meta)
    paper_row = {"n": 40, "model": {"accuracy": 0.5, "f1": 0.5}, "epochs": 2, "train_seconds": 1.0,
                 "validation": {"val_loss": 0.69, "val_f1": 0.5, "val_accuracy": 0.5}}
    row = pipeline.ablation_run(params, tmp_path / "sim", "mean_pool", paper_row)
    assert (row["ablation"], row["trained"], row["epochs"], row["n"]) == ("mean_pool", "here", 1, 4)
    same = pipeline.ablation_run(params, tmp_path / "sim", f"layers_{small.layers}", paper_row)
    assert same["trained"] == "train stage" and same["val_loss"] == 0.69 and same["epochs"] == 2
    other = 1 if small.layers != 1 else 2
    assert f"layers_{other}" in [f"layers_{n}" for n in params.ablation.layers]
    fewer = pipeline.ablation_run(params, tmp_path / "sim", f"layers_{other}", paper_row)
    assert fewer["trained"] == "here" and fewer["layers"] == other
    assert 1 <= fewer["epochs"] <= params.train.epochs            # train's epochs, not ablation's
    with pytest.raises(ValueError, match="has 40 runs, the train stage's result 41"):
        pipeline.ablation_run(params, tmp_path / "sim", "raw", {**paper_row, "n": 41})


def test_report_stage_depends_on_every_ablation_run():
    """dvc.yaml cannot derive deps from a foreach: the report stage lists the ablation runs' metrics
    by hand, and they must be exactly the runs params.yaml asks for (else Table II reads stale
    or missing files)."""
    from nwnlib.experiments.config import load_params

    runs = load_params(ROOT / "params.yaml").ablation.runs
    deps = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["report"]["deps"]
    listed = [d.removeprefix("figures/metrics/ablation_").removesuffix(".json") for d in deps
              if d.startswith("figures/metrics/ablation_")]
    assert listed == list(runs)


def test_report_stage_depends_on_every_cases_model_and_dataset():
    """Notebook 08 predicts each case's test split again (the errors by kind of run): the report
    stage must list each case's checkpoint and dataset, as it lists its metrics."""
    from nwnlib.experiments.config import load_params

    names = load_params(ROOT / "params.yaml").cases.names
    deps = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["report"]["deps"]
    for kind, fmt in (("metrics", "figures/metrics/train_{}.json"), ("models", "build/models/{}.pt"),
                      ("datasets", "build/datasets/{}")):
        prefix, suffix = fmt.split("{}")
        listed = [d.removeprefix(prefix).removesuffix(suffix) for d in deps
                  if d.startswith(prefix) and d.endswith(suffix)]
        assert listed == list(names), kind


def test_test_predictions_recheck_a_train_case_checkpoint(tmp_path):
    import dataclasses

    import torch

    from nwnlib import pipeline, report
    from nwnlib.data.generate import generate
    from nwnlib.data.trajlog import write_dataset

    params = pipeline.load(ROOT / "params.yaml", "smoke")
    small = dataclasses.replace(params.model, d_model=32, heads=4, ff=64, head_hidden=16)
    params = dataclasses.replace(params, model=small)
    d = generate("simultaneity", 40, seed=3)
    write_dataset(tmp_path / "sim", d.trajectories, d.labels, d.meta)
    ck_path = tmp_path / "sim.pt"
    result = pipeline.train_case(params, "simultaneity", tmp_path / "sim", ck_path)
    data, idx, p, threshold = pipeline.test_predictions(ck_path, tmp_path / "sim")
    assert [data.y[i] for i in idx] == result["test_scores"]["y"]
    assert [round(float(v), 6) for v in p] == result["test_scores"]["p"]    # the same scores
    assert threshold == pytest.approx(result["threshold"], abs=1e-4)
    rows = report.errors_by_variant("simultaneity", [data.labels["variant"].iloc[i] for i in idx],
                                    [data.y[i] for i in idx], [int(v >= threshold) for v in p])
    m = result["model"]
    assert sum(r["n"] for r in rows) == m["n"]
    assert sum(r["wrong"] for r in rows) == m["fp"] + m["fn"]
    assert sum(r["wrong"] for r in rows if r["label"] == 0) == m["fp"]

    other = generate("simultaneity", 40, seed=4)                      # another dataset
    write_dataset(tmp_path / "other", other.trajectories, other.labels, other.meta)
    with pytest.raises(ValueError, match="trained on another dataset than .*other"):
        pipeline.test_predictions(ck_path, tmp_path / "other")
    ck = torch.load(ck_path, weights_only=True)                      # counts it did not record
    ck["extra"]["test_metrics"]["tp"] += 1
    torch.save(ck, tmp_path / "tampered.pt")
    with pytest.raises(ValueError, match="predicting its test split again gives"):
        pipeline.test_predictions(tmp_path / "tampered.pt", tmp_path / "sim")
    del ck["extra"]["test_indices"]          # saved by train.save_checkpoint without the split
    torch.save(ck, tmp_path / "cli.pt")
    with pytest.raises(ValueError, match="cli.pt: not a train stage checkpoint .no test_indices"):
        pipeline.test_predictions(tmp_path / "cli.pt", tmp_path / "sim")


def test_errors_by_variant_needs_one_prediction_per_run():
    from nwnlib import report

    with pytest.raises(ValueError, match="2 variants, 2 labels and 1 predictions"):
        report.errors_by_variant("x", ["normal", "spurious"], [0, 1], [0])


def test_table1_stage_depends_on_every_train_and_mine_result():
    """The table1 stage lists the metrics it reads by hand (dvc.yaml cannot derive them from a
    foreach): every case's train and team results and every mined case's result."""
    from nwnlib.experiments.config import load_params

    params = load_params(ROOT / "params.yaml")
    deps = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]["table1"]["deps"]
    for kind, names in (("train", params.cases.names), ("train_team", params.cases.names),
                        ("mine", params.mine.cases)):
        prefix = f"figures/metrics/{kind}_"
        listed = [d.removeprefix(prefix).removesuffix(".json") for d in deps if d.startswith(prefix)
                  and not (kind == "train" and d.startswith("figures/metrics/train_team_"))]
        assert listed == list(names), kind


def test_smoke_mine_stages(smoke_repo):
    from nwnlib.experiments.config import load_params

    names = load_params(smoke_repo / "params.yaml").mine.cases
    rows = list(csv.DictReader((smoke_repo / "figures" / "table1.csv").open()))
    for r in rows:
        if r["case"] in names:
            m = json.loads((smoke_repo / "figures" / "metrics" / f"mine_{r['case']}.json").read_text())
            assert float(r["mined_f1"]) == m["test"]["f1"] and r["mined_formula"] == m["formula"]
            assert m["train"]["n"] == m["split"]["train"] + m["split"]["val"]
            assert m["efficiency"] and {e["runs"] for e in m["efficiency"]} <= {10, 20, 50}
        else:
            assert r["mined_f1"] == "" and r["mined_formula"] == ""
    mined = list(csv.DictReader((smoke_repo / "figures" / "mined.csv").open()))
    assert [r["case"] for r in mined] == list(names)
    out = json.loads((smoke_repo / "figures" / "metrics" / "mine_published.json").read_text())
    assert out["available"] and len(out["rows"]) == 8 + 4
