"""The Dask backend of the independent fits (issue 29, ``nwnlib.experiments.parallel``): a
LocalCluster of two worker processes, and a cluster reached by its scheduler's address, give
the models (bit for bit) and metrics of the same fits one after the other in this process; an
unreachable scheduler is an error naming it; ``parallel.backend`` and ``parallel.scheduler``
are checked when ``params.yaml`` is read."""

from __future__ import annotations

import logging
import socket
import time

import pytest

from nwnlib import train as tr
from nwnlib.data.generate import generate
from nwnlib.detect.detector_params import ModelConfig, TrainConfig
from nwnlib.experiments import parallel
from nwnlib.experiments.config import ConfigError, ParallelParams, load_params
from nwnlib.experiments.parallel import FitTask, fit_many

TINY = ModelConfig(d_model=16, heads=2, layers=1, ff=32, head_hidden=8, dropout=0.0)

pytestmark = pytest.mark.usefixtures("torch_state")   # conftest.py

#: the LocalCluster options of ``fit_many``'s own (quiet, no dashboard, no port 8787)
QUIET = {"memory_limit": 0, "silence_logs": logging.ERROR, "dashboard_address": None,
         "scheduler_kwargs": {"dashboard_address": "127.0.0.1:0"}}


@pytest.fixture(scope="module")
def data():
    out = {}
    for case in ("simultaneity", "forbidden_zone"):
        d = generate(case, 40, seed=0)
        out[case] = (d.trajectories, [int(r["label"]) for r in d.labels])
    return out


@pytest.fixture(scope="module")
def tasks(data):
    """Three different fits of one epoch on one thread: two seeds on one case, one on another
    case with a split of its own."""
    train = [TrainConfig(epochs=1, seed=s, threads=1, device="cpu") for s in (0, 1)]
    t, y = data["forbidden_zone"]
    split = tr.split(t, y, 7, 0.2, 0.2)
    return [FitTask(*data["simultaneity"], TINY, train[0], "a"),
            FitTask(*data["simultaneity"], TINY, train[1], "b"),
            FitTask(t, y, TINY, train[0], "c", split)]


def _bytes(result) -> list[tuple[str, bytes]]:
    return [(k, v.detach().numpy().tobytes()) for k, v in result.model.state_dict().items()]


def _facts(result, task: FitTask) -> dict:
    """Everything a table is made of: the model's bytes, threshold, history, split, metrics."""
    return {"state": _bytes(result), "threshold": result.threshold, "history": result.history,
            "best_epoch": result.best_epoch, "split": result.split,
            "metrics": tr.evaluate(result, task.trajectories, task.y)}


@pytest.fixture(scope="module")
def alone(tasks):
    """The fits one after the other in this process (``workers=1``)."""
    out = [_facts(r, t) for r, t in zip(fit_many(tasks, 1), tasks, strict=True)]
    assert len({repr(f["state"]) for f in out}) == len(out)   # order matters: all differ
    return out


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, **QUIET) as c:
        yield c


def test_a_local_cluster_of_two_gives_the_bytes_of_one_worker(tasks, alone, monkeypatch):
    """``backend="dask"`` without a scheduler: a LocalCluster of ``workers`` one-thread
    processes (spawned without dask's ``MALLOC_TRIM_THRESHOLD_``), started and closed by
    ``fit_many``; the same models, bit for bit, in task order."""
    import dask
    import dask.distributed

    started = []
    real = dask.distributed.LocalCluster

    def spy(*args, **kwargs):
        trim = dask.config.get("distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_")
        started.append((kwargs["n_workers"], kwargs["threads_per_worker"], kwargs["processes"],
                        trim))
        return real(*args, **kwargs)

    monkeypatch.setattr(dask.distributed, "LocalCluster", spy)
    got = fit_many(tasks, 2, backend="dask")
    assert started == [(2, 1, True, None)]
    assert [_facts(r, t) for r, t in zip(got, tasks, strict=True)] == alone


def test_a_cluster_at_a_scheduler_address_gives_the_same_bytes(tasks, alone, cluster):
    """``scheduler`` set: the fits go to that cluster (its task stream shows them), whatever
    ``workers`` says; the same models; a fit's exception is raised here."""
    from dask.distributed import Client, get_task_stream

    with Client(cluster, set_as_default=False) as client, get_task_stream(client) as stream:
        got = fit_many(tasks, 1, backend="dask", scheduler=cluster.scheduler_address)
    assert [_facts(r, t) for r, t in zip(got, tasks, strict=True)] == alone
    assert len([s for s in stream.data if s["key"].startswith("_fit")]) == len(tasks)
    t, y = tasks[0].trajectories, [0] * len(tasks[0].y)   # one label: detectors.fit refuses
    with pytest.raises(ValueError, match="the training runs have only label 0"):
        fit_many([tasks[1], FitTask(t, y, TINY, tasks[0].train)], 2, backend="dask",
                 scheduler=cluster.scheduler_address)


def test_a_worker_of_several_threads_is_refused(tasks):
    """Two fits in the threads of one worker process would share torch's seed and threads."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, **QUIET) as c:
        with pytest.raises(ValueError, match=r"the Dask workers .* run several threads: the fits "
                                             r"need one thread per worker process"):
            fit_many(tasks, 2, backend="dask", scheduler=c.scheduler_address)


def test_an_unreachable_scheduler_is_an_error_naming_it(tasks, monkeypatch):
    with socket.socket() as s:   # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 0.5)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=rf"cannot reach the Dask scheduler at '{address}' "
                                         r"\(parallel.scheduler\) within 0.5 s"):
        fit_many(tasks, 2, backend="dask", scheduler=address)
    assert time.perf_counter() - t0 < 10
    with pytest.raises(ValueError, match="'nowhere' is not a Dask scheduler address"):
        fit_many(tasks, 2, backend="dask", scheduler="nowhere")


def test_fit_many_names_a_bad_backend_or_a_scheduler_without_dask(tasks):
    with pytest.raises(ValueError, match="backend must be one of loky, dask, got 'ray'"):
        fit_many(tasks, 2, backend="ray")
    with pytest.raises(ValueError, match=r"a scheduler \('tcp://h:8786'\) needs backend 'dask'"):
        fit_many(tasks, 2, scheduler="tcp://h:8786")


@pytest.mark.parametrize("section, message", [
    ("parallel:\n  backend: ray\n",
     r"params\.yaml: parallel\.backend: expected one of \['loky', 'dask'\], got 'ray'"),
    ("parallel:\n  scheduler: tcp://10.0.0.5:8786\n",
     r"params\.yaml: parallel: parallel\.scheduler 'tcp://10\.0\.0\.5:8786' needs "
     r"parallel\.backend: dask, got 'loky'"),
    ("parallel:\n  backend: dask\n  scheduler: 8786\n",
     r"params\.yaml: parallel\.scheduler: expected str, got 8786"),
])
def test_params_name_a_bad_backend_or_scheduler(tmp_path, section, message):
    p = tmp_path / "params.yaml"
    p.write_text("scale: smoke\n" + section)
    with pytest.raises(ConfigError, match=message):
        load_params(p)


def test_params_take_a_dask_backend_and_a_scheduler(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("parallel:\n  workers: 3\n  backend: dask\n  scheduler: tcp://10.0.0.5:8786\n")
    assert load_params(p).parallel == ParallelParams(workers=3, backend="dask",
                                                     scheduler="tcp://10.0.0.5:8786")
    with pytest.raises(ValueError, match="parallel.backend must be one of loky, dask, got 'ray'"):
        ParallelParams(backend="ray")
