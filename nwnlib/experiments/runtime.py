"""What ran a stage: the runtime record every metrics JSON carries (issue 20; paper §IV).

Each pipeline notebook writes its ``figures/metrics/*.json`` through :func:`write_metrics`,
which adds a ``runtime`` entry: the device the fits ran on (``train.device`` resolved), the
threads per fit, the workers and threads of fits run side by side, the CPU, its cores, the GPU
if any, torch's and Python's versions. The measured seconds beside it are only comparable
between runs whose records agree; the tables themselves are the same bytes on the same code,
parameters and machine class.

What a stage's code was (issue 27 §1) is not in this record: the metrics files are committed
and stay the same bytes when only the list of modules would differ. The stage runner
(:mod:`nwnlib.experiments.notebook`, every ``cmd`` of ``dvc.yaml``) lists the ``nwnlib``
modules a notebook's kernel loaded, after its last cell (so also a notebook that writes no
metrics, and imports made after :func:`write_metrics`), into a side file per stage under the
folder ``NWN_MODULES_DIR`` names, only when it is set; ``tests/test_pipeline.py`` checks them
against each stage's deps.
"""

from __future__ import annotations

import json
import os
import platform
from functools import cache
from pathlib import Path
from typing import Any

from ..base.files import write_text_atomic
from .config import Params

__all__ = ["cpu_model", "record", "write_metrics"]


@cache
def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere).

    >>> isinstance(cpu_model(), str) and cpu_model() != ""
    True
    """
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def record(params: Params | None = None, single: bool = True,
           side_by_side: bool = False) -> dict[str, Any]:
    """The runtime of a stage run with ``params``: ``device`` (``train.device`` resolved),
    ``threads`` of its single fits (``train.threads``; without ``params``, a stage that fits
    nothing: torch's present thread count), with ``side_by_side`` the ``workers`` and
    ``threads`` of the fits it runs side by side (``parallel``), and ``cpu``, ``cores``, ``gpu``
    (``None`` without CUDA), ``torch``, ``python``.

    >>> from nwnlib.experiments.config import Params
    >>> r = record(Params(), single=False, side_by_side=True)
    >>> r["side_by_side"] == {"workers": Params().parallel.workers,
    ...                       "threads": Params().parallel.threads}, "threads" in r
    (True, False)
    >>> sorted(record())
    ['cores', 'cpu', 'device', 'gpu', 'python', 'threads', 'torch']
    """
    import torch

    out: dict[str, Any] = {}
    if params is None:
        out.update(device="cpu", threads=torch.get_num_threads())
    else:   # imported here: a stage that fits nothing does not load (nor depend on) the fits
        from ..detect.train import resolve_device

        out["device"] = resolve_device(params.train.device).type
        if single:
            out["threads"] = params.train.threads
        if side_by_side:
            out["side_by_side"] = {"workers": params.parallel.workers,
                                   "threads": params.parallel.threads}
    gpu = torch.cuda.get_device_name(0) if out["device"] == "cuda" else None
    return {**out, "cpu": cpu_model(), "cores": os.cpu_count(), "gpu": gpu,
            "torch": torch.__version__, "python": platform.python_version()}


def write_metrics(path: str | Path, summary: dict[str, Any], runtime: dict[str, Any],
                  indent: int = 1) -> dict[str, Any]:
    """Write ``summary`` with ``"runtime": runtime`` (from :func:`record`) as JSON to ``path``,
    atomically; return what was written. ``summary`` may not hold a ``runtime`` key itself.

    >>> import json, tempfile
    >>> p = Path(tempfile.mkdtemp()) / "m.json"
    >>> out = write_metrics(p, {"f1": 0.9}, {"device": "cpu"})
    >>> json.loads(p.read_text())
    {'f1': 0.9, 'runtime': {'device': 'cpu'}}
    """
    if "runtime" in summary:
        raise ValueError(f"{path}: the summary already holds a 'runtime' key")
    out = {**summary, "runtime": runtime}
    write_text_atomic(Path(path), json.dumps(out, indent=indent) + "\n")
    return out
