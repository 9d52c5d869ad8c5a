"""The runtime record of every metrics JSON (``nwnlib.experiments.runtime``, issue 20)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from pathlib import Path

import pytest
import torch

from nwnlib.detect.detector_params import TrainConfig
from nwnlib.experiments import runtime
from nwnlib.experiments.config import ParallelParams, Params, scaled

ROOT = Path(__file__).resolve().parents[1]


def test_record_names_the_device_threads_machine_and_versions():
    p = Params(scale="full", train=TrainConfig(threads=2),
               parallel=ParallelParams(workers=2, threads=1))
    r = runtime.record(p, side_by_side=True)
    cuda = torch.cuda.is_available()
    assert r["device"] == ("cuda" if cuda else "cpu")
    assert r["gpu"] == (torch.cuda.get_device_name(0) if cuda else None)
    assert r["threads"] == 2 and r["side_by_side"] == {"workers": 2, "threads": 1}
    assert r["torch"] == torch.__version__ and r["python"] == platform.python_version()
    assert r["cores"] == os.cpu_count()
    only_side = runtime.record(p, single=False, side_by_side=True)
    assert "threads" not in only_side and only_side["side_by_side"] == r["side_by_side"]
    assert "side_by_side" not in runtime.record(p)
    cpu_only = Params(scale="full", train=TrainConfig(device="cpu"))
    assert runtime.record(cpu_only)["device"] == "cpu" and runtime.record(cpu_only)["gpu"] is None


def test_record_without_params_gives_torch_threads():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert runtime.record()["threads"] == 1 and runtime.record()["device"] == "cpu"
    finally:
        torch.set_num_threads(before)


def test_cpu_model_is_what_lscpu_says():
    out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    names = [line.split(":", 1)[1].strip() for line in out.splitlines()
             if line.startswith("Model name:")]
    assert names and runtime.cpu_model() == names[0]


def test_smoke_scale_runs_side_by_side_fits_on_its_threads():
    p = Params(scale="smoke", parallel=ParallelParams(workers=2, threads=4))
    assert scaled(p).parallel == ParallelParams(workers=2, threads=p.smoke.threads)
    full = Params(scale="full", parallel=ParallelParams(workers=2, threads=4))
    assert scaled(full).parallel.threads == 4
    assert ParallelParams(threads=3).side_by_side(TrainConfig(threads=2, seed=5)) == TrainConfig(
        threads=3, seed=5)


def test_write_metrics_adds_the_record_atomically(tmp_path):
    path = tmp_path / "m.json"
    out = runtime.write_metrics(path, {"f1": 0.5, "n": 3}, {"device": "cpu"}, indent=2)
    assert json.loads(path.read_text()) == out == {"f1": 0.5, "n": 3, "runtime": {"device": "cpu"}}
    assert path.read_text() == json.dumps(out, indent=2) + "\n"
    before = path.read_text()
    with pytest.raises(TypeError):   # not JSON: the old file stays whole, no temporary is left
        runtime.write_metrics(path, {"f1": object()}, {"device": "cpu"})
    assert path.read_text() == before and sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
    with pytest.raises(ValueError, match="m.json: the summary already holds a 'runtime' key"):
        runtime.write_metrics(path, {"runtime": 1}, {"device": "cpu"})


@pytest.mark.parametrize("workers", [[], ["-n", "2"]])
def test_a_test_run_leaves_no_figures_folder_behind(tmp_path, workers):
    """conftest.py gives the notebooks a figures folder outside the repository for the run and
    removes it at the end (with xdist, one folder that the workers share)."""
    import sys

    probe = tmp_path / "test_probe.py"
    probe.write_text("import os\n\ndef test_folder():\n"
                     "    assert os.path.isdir(os.environ['NWN_FIGURES'])\n"
                     "    open(os.path.join(os.environ['NWN_FIGURES'], 'f.png'), 'w').close()\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("NWN_FIGURES", "PYTEST_XDIST_WORKER")}
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-o", "addopts=", "-p", "conftest", *workers, str(probe)],
                         cwd=ROOT, env={**env, "TMPDIR": str(tmp)}, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert [p.name for p in tmp.iterdir() if p.name.startswith("nwn-figures-")] == []
