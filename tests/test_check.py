"""The claims check, ``make check`` (nwnlib.experiments.check, issue 29): the comparison against
the committed tables (tolerances, exact claims), ``--list``, bad input (exit 2, one line), and a
real regeneration at smoke scale of the cheap claims (the exact monitor and the mined formula on
one case) against values recomputed here from the regenerated dataset."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from nwnlib import ltl
from nwnlib.core.env import load as load_env
from nwnlib.data import trajlog
from nwnlib.data.mine import observation_traces
from nwnlib.detect import train
from nwnlib.experiments import check, mining, pipeline, report

ROOT = Path(__file__).resolve().parents[1]
HEADER = "case,monitor_f1,mined_f1,mined_formula,team_f1,team_roc_auc\n"


def _root(tmp_path: Path, rows: str, params: str = "scale: smoke\n") -> Path:
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "table1.csv").write_text(HEADER + rows)
    (tmp_path / "params.yaml").write_text(params)
    return tmp_path


def _regenerates(monkeypatch, **values) -> list[str]:
    """Jobs that return ``values`` (by column) for their case instead of computing; the jobs run."""
    ran: list[str] = []

    def job(kind):
        def run(self, case):
            ran.append(f"{kind}:{case}")
            return {((case,), col): v for col, v in values.items()}
        return run

    for kind in ("monitor", "mined", "team", "model", "published"):
        monkeypatch.setattr(check._Run, kind, job(kind))
    return ran


def _main(root: Path, *args: str) -> int:
    """The check in this process (the jobs patched here: the machine's kernels, no re-run)."""
    return check.main(["--root", str(root), "--out", str(root / "out"), "--native-kernels", *args])


def test_on_x86_the_check_runs_itself_again_with_the_committed_fits_kernels(tmp_path, monkeypatch):
    root = _root(tmp_path, ROW)
    seen = {}

    def child(cmd, env):
        seen.update(cmd=cmd, env=env)
        return subprocess.CompletedProcess(cmd, 7)

    monkeypatch.setattr(check.platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(check.subprocess, "run", child)
    for k in check.KERNELS:
        monkeypatch.delenv(k, raising=False)
    assert check.main(["--root", str(root), "--claims", "team_f1.recurrency"]) == 7   # the child's status
    assert seen["cmd"][1:] == ["-m", "nwnlib.experiments.check", "--root", str(root), "--claims",
                               "team_f1.recurrency"]
    assert {k: seen["env"][k] for k in check.KERNELS} == {
        "ATEN_CPU_CAPABILITY": "avx2", "MKL_ENABLE_INSTRUCTIONS": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
    seen.clear()
    monkeypatch.setattr(check.platform, "machine", lambda: "aarch64")   # no such kernels: as it is
    _regenerates(monkeypatch, team_f1=0.9519)
    assert check.main(["--root", str(root), "--out", str(root / "o"), "--claims",
                       "team_f1.recurrency"]) == 0 and not seen


ROW = "recurrency,1.0000,1.0000,F y1,0.9519,0.9748\n"


@pytest.mark.parametrize(("team_f1", "code", "verdict"), [
    (0.9519, 0, "pass"), (0.9719, 0, "pass"), (0.9320, 0, "pass"), (0.9720, 1, "FAIL"),
    (0.9318, 1, "FAIL")])
def test_a_learned_detector_passes_within_its_tolerance_and_fails_beyond(
        tmp_path, monkeypatch, capsys, team_f1, code, verdict):
    _regenerates(monkeypatch, team_f1=team_f1)
    root = _root(tmp_path, ROW)
    assert _main(root, "--claims", "team_f1.recurrency") == code
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:5] == ["team_f1.recurrency", "committed", "0.9519", "regenerated",
                                  f"{team_f1:.4f}"]
    assert out[0].endswith(verdict) and "±0.02" in out[0]
    assert out[-1].startswith(f"check: 1 claims, {1 - code} passed, {code} failed")
    report = json.loads((root / "out" / "claims.json").read_text())
    assert [(c["claim"], c["passed"]) for c in report["claims"]] == [
        ("team_f1.recurrency", not code)]


@pytest.mark.parametrize(("monitor_f1", "formula", "code"), [
    (1.0, "F y1", 0), (0.99996, "F y1", 0), (0.9999, "F y1", 1), (1.0, "F(y1)", 1)])
def test_exact_claims_fail_on_any_difference_in_the_tables_cell(
        tmp_path, monkeypatch, capsys, monitor_f1, formula, code):
    _regenerates(monkeypatch, monitor_f1=monitor_f1, mined_formula=formula)
    root = _root(tmp_path, ROW)
    assert _main(root, "--claims", "monitor_f1.recurrency,mined_formula.recurrency") == code
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[-1] for line in lines[:2]].count("FAIL") == code
    assert all("exact" in line for line in lines[:2])


def test_a_failed_regeneration_fails_its_claims_and_the_others_still_run(tmp_path, monkeypatch,
                                                                        capsys):
    ran = _regenerates(monkeypatch, team_f1=0.9519)

    def broken(self, case):
        raise RuntimeError("no simulator")

    monkeypatch.setattr(check._Run, "monitor", broken)
    root = _root(tmp_path, ROW)
    assert _main(root, "--claims", "monitor_f1.recurrency,team_f1.recurrency") == 1
    out = capsys.readouterr().out
    assert "RuntimeError: no simulator" in out and ran == ["team:recurrency"]
    assert "team_f1.recurrency" in out and out.count("FAIL") == 1


def test_list_names_every_claim_with_its_stage_and_minutes_and_runs_nothing(tmp_path, monkeypatch,
                                                                           capsys):
    ran = _regenerates(monkeypatch, team_f1=0.5)
    root = _root(tmp_path, ROW, "scale: full\n")
    assert _main(root, "--list") == 0
    lines = capsys.readouterr().out.splitlines()
    assert ran == [] and not (root / "out").exists()
    every = check.claims(pipeline.load(root / "params.yaml"))
    assert [line.split()[0] for line in lines[:-1]] == [c.name for c in every]
    team = next(line for line in lines if line.startswith("team_f1.conditional_access "))
    assert "dvc repro team@conditional_access" in team and "min" in team
    assert lines[-1].startswith(f"{len(every)} claims, 22 jobs, ~")


@pytest.mark.parametrize(("args", "params", "message"), [
    (["--claims", "team_f1.recurrency,monitor_f2"], "scale: smoke\n", "unknown claim 'monitor_f2'"),
    ([], "scale: smoke\ntrain:\n  epochs: many\n", "train.epochs"),
    ([], "scale: [\n", "params.yaml: invalid YAML"),
    (["--params", "nowhere.yaml"], "", "nowhere.yaml: no such file"),
])
def test_bad_input_is_one_line_naming_it_and_exit_2(tmp_path, monkeypatch, capsys, args, params,
                                                   message):
    ran = _regenerates(monkeypatch, team_f1=0.5)
    root = _root(tmp_path, ROW, params)
    monkeypatch.chdir(tmp_path)
    assert _main(root, *args) == 2
    err = capsys.readouterr().err
    assert err.startswith("check: error: ") and message in err and err.count("\n") == 1
    assert ran == []


def test_a_missing_committed_table_or_row_is_named_and_exit_2(tmp_path, monkeypatch, capsys):
    ran = _regenerates(monkeypatch, team_f1=0.5)
    root = _root(tmp_path, ROW)
    assert _main(root, "--claims", "team_f1.low_level") == 2
    assert "table1.csv: no row low_level" in capsys.readouterr().err
    (root / "figures" / "table1.csv").unlink()
    assert _main(root, "--claims", "team_f1.recurrency") == 2
    err = capsys.readouterr().err
    assert f"{root / 'figures' / 'table1.csv'}: no such file" in err and ran == []


def _f1(y, flagged) -> float:
    tp = sum(1 for a, b in zip(y, flagged, strict=True) if a and b)
    fp = sum(1 for a, b in zip(y, flagged, strict=True) if b and not a)
    fn = sum(1 for a, b in zip(y, flagged, strict=True) if a and not b)
    return 2 * tp / (2 * tp + fp + fn) if tp else 0.0


def test_the_cheap_claims_regenerated_at_smoke_scale_agree_with_the_stages_and_a_recomputation(
        tmp_path, capsys):
    """The lowlevel tables, forbidden_zone's dataset, its monitor and mined formula, really
    regenerated at smoke scale. A table holding wrong values fails; Table I as notebook 11 builds
    it from the train and mine stages' own functions on that dataset passes, and its numbers are
    recomputed here with the LTLf semantics (``ltl.holds``) on the test split."""
    params_text = (ROOT / "params.yaml").read_text().replace("scale: full ", "scale: smoke", 1)
    names = "monitor_f1.forbidden_zone,mined_f1.forbidden_zone,mined_formula.forbidden_zone"
    root = _root(tmp_path, "forbidden_zone,0.1234,0.1234,G !y6,,\n", params_text)
    assert _main(root, "--claims", names) == 1
    assert capsys.readouterr().out.count("FAIL") == 3
    report_ = json.loads((root / "out" / "claims.json").read_text())
    got = {c["claim"]: c["regenerated"] for c in report_["claims"]}

    params = pipeline.load(root / "params.yaml")
    assert params.scale == "smoke" and params.cases.n == 40
    d = root / "out" / "datasets" / "forbidden_zone"
    stages = {"train": pipeline.train_case(params, "forbidden_zone", d, tmp_path / "m.pt",
                                           progress=False),
              "mine": mining.mine_case(params, d)}
    rows = report.table1({"forbidden_zone": stages["train"]}, {"forbidden_zone": stages["mine"]})
    report.write_table(root / "figures" / "table1", rows, report.TABLE1_COLUMNS)

    data = trajlog.read_dataset(d)
    traces = observation_traces(data.trajectories, load_env(data.meta["environment"]),
                                data.meta["semantics"], data.meta["team_start"])
    tc = params.train
    s = train.split(data.trajectories, data.y, tc.seed, tc.val_fraction, tc.test_fraction)
    y_test = [data.y[i] for i in s.test]
    normal, formula = data.meta["missions"]["normal"], rows[0]["mined_formula"]
    monitor = _f1(y_test, [not ltl.holds(normal, traces[i]) for i in s.test])
    mined = _f1(y_test, [not ltl.holds(formula, traces[i]) for i in s.test])
    assert (rows[0]["monitor_f1"], rows[0]["mined_f1"]) == pytest.approx((monitor, mined), abs=5e-5)
    assert all(ltl.holds(formula, traces[i]) == (data.y[i] == 0) for i in s.train)
    assert got["mined_formula.forbidden_zone"] == formula

    assert _main(root, "--claims", names) == 0
    out = capsys.readouterr().out
    assert out.count(" pass\n") == 3 and "3 passed, 0 failed" in out


def test_nwn_reproduce_check_is_the_claims_check(capsys):
    from nwnlib.experiments import reproduce

    assert reproduce.cli(["--check", "--list", "--root", str(ROOT), "--claims",
                          "mined_f1.recurrency,team_f1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("mined_f1.recurrency ") and "dvc repro mine@recurrency" in lines[0]
    assert lines[-1].startswith("8 claims, 8 jobs")   # and team_f1 of the seven cases
    with pytest.raises(ValueError, match="--check comes first"):
        reproduce.cli(["--list", "--check"])
