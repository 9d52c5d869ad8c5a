"""Online detection of Table I's test splits, stage ``online@<case>`` (notebook 12; beyond the
paper, whose detectors judge finished runs).

Per case (:func:`online_case`): the test split of the train stage (the same seeded split, checked
against both checkpoints' ``test_indices``) judged step by step by four detectors of
:mod:`nwnlib.detect.online`:

* ``monitor`` — the exact monitor of the dataset's normal mission (the ground truth's own
  definition, :mod:`nwnlib.detect.delays`: on a mission case it alarms at the earliest
  detectable step of every spurious run and never on a normal one; it sees no timing, so on
  ``low_level`` it never alarms);
* ``mined`` — the exact monitor of the formula the mine stage learned (for ``low_level``, the
  one of the case whose mission it follows);
* ``team`` and ``paper`` — the team detector's and the paper's checkpoints on every prefix, with
  the threshold at which at most ``online.false_alarms`` of the *validation* split's normal runs
  would ever alarm (:func:`nwnlib.detect.online.prefix_threshold`).

Each detector's alarms are scored against the earliest detectable steps
(:func:`nwnlib.detect.delays.delay_metrics`: catches, false alarms, delays in steps and in
robot-seconds), with its threshold, the wall time to judge the test runs (the alarms with their
witnesses, as ``nwn watch`` gives them) and its steps per second (the machine in ``runtime``);
the team detector also says how far its last prefix score is from its score of the whole run
(``prefix_equals_whole``: its GRU carries its state).
:func:`online_rows` makes the table notebook 11 writes (``figures/online.md|csv``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..data import trajlog
from .config import Params
from .pipeline import rounded

__all__ = ["COLUMNS", "WIDE", "online_case", "online_rows", "online_wide"]

#: the columns of ``figures/online.md|csv`` (one row per case and detector)
COLUMNS = ("case", "detector", "spurious", "caught_share", "early", "median_delay_steps",
           "p90_delay_steps", "median_delay_s", "exact_share", "false_alarms_per_run", "normal",
           "threshold")
#: the columns of the headline ``figures/online_wide.md|csv`` (one row per case)
WIDE = ("case", "spurious", "monitor_caught", "mined_caught", "mined_median_delay",
        "team_caught", "team_median_delay", "team_false_alarms", "paper_caught",
        "paper_median_delay", "paper_false_alarms")


def _split(params: Params, data: trajlog.Dataset):
    from ..detect import train

    tc = params.train
    return train.split(data.trajectories, data.y, tc.seed, tc.val_fraction, tc.test_fraction)


def _checked(path: str | Path, test: list[int], digest: str):
    """The detector of checkpoint ``path``, which must come from the train stage on this
    dataset's split (its hash and ``test_indices``): an error naming the file otherwise."""
    from ..detect import detectors

    det = detectors.load(path)
    extra = det.checkpoint.get("extra", {})
    if "test_indices" not in extra:
        raise ValueError(f"{path}: not a train stage checkpoint (no test_indices)")
    if extra.get("dataset_hash") not in (None, digest):
        raise ValueError(f"{path}: trained on another dataset (hash {extra['dataset_hash']!r}, "
                         f"the directory's {digest!r})")
    got = [int(i) for i in extra["test_indices"]]
    if got != test:
        raise ValueError(f"{path}: its test_indices ({len(got)} runs) are not the test split of "
                         f"params.yaml's train section ({len(test)} runs): trained with another "
                         "split")
    return det


def _steps(alarms) -> np.ndarray:
    return np.array([0 if a is None else a.step for a in alarms], dtype=np.int64)


def online_case(params: Params, case: str, data_dir: str | Path, paper_model: str | Path,
                team_model: str | Path, mined: str | Path | None = None) -> dict[str, Any]:
    """Online detection of ``case``'s test split (module docstring): a JSON-ready dict
    ``{"case", "n_test", "false_alarms", "detectors": {name: metrics}, "runtime"}``."""
    from ..core.env import Environment
    from ..data.mine import environment_of, start_labels
    from ..detect import online, train
    from ..detect.delays import earliest_of_dataset
    from . import runtime

    data = trajlog.read_dataset(data_dir)
    meta = data.meta
    y = np.asarray(data.y, dtype=np.int64)
    sp = _split(params, data)
    test, val = [int(i) for i in sp.test], [int(i) for i in sp.val]
    digest = train.dataset_hash(data.trajectories)
    learned = {"team": _checked(team_model, test, digest),
               "paper": _checked(paper_model, test, digest)}
    env = environment_of(None, meta)
    start = start_labels(env, meta.get("team_start"))
    places = ({int(str(r).lstrip("r")): Environment.place_id(p)
               for r, p in meta["team_start"].items()} if meta.get("team_start")
              else {r.id: env.place_id(r.start) for r in env.robots})
    runs = [data.trajectories[i] for i in test]
    y_test = y[test]
    earliest = earliest_of_dataset(data)[test]
    n_steps = sum(len(r) for r in runs)
    false_alarms = params.online.false_alarms

    formulas: dict[str, Any] = {"monitor": meta["missions"]["normal"]}
    if mined:
        formulas["mined"] = online.mined_formula(mined)
    out: dict[str, Any] = {}
    for name, formula in formulas.items():   # one pass each: each monitor's own time
        monitor = online.Monitors({name: formula}, env, meta.get("semantics") or "post", start)
        t0 = time.perf_counter()
        first = [alarms[0] if alarms else None for alarms in monitor.judge(runs)]
        seconds = time.perf_counter() - t0
        out[name] = {"formula": str(monitor.formulas[0]), "threshold": None,
                     **_scored(first, earliest, y_test, runs, seconds, n_steps)}

    normal_val = [data.trajectories[i] for i in val if y[i] == 0]
    for name, det in learned.items():
        scores = online.Learned(det, 1.0, places).prefix_scores(normal_val)
        threshold = online.prefix_threshold(scores, false_alarms)
        watch = online.Learned(det, threshold, places)
        t0 = time.perf_counter()
        first = watch.first_alarms(runs)
        seconds = time.perf_counter() - t0
        # the exact threshold, not rounded: an alarm is a prefix score at least this
        row = {"threshold": threshold, "val_normal": len(normal_val),
               "val_false_alarms": int(sum(float(np.max(s)) >= threshold for s in scores
                                           if len(s))),
               **_scored(first, earliest, y_test, runs, seconds, n_steps)}
        if name == "team":
            last = np.array([s[-1] for s in watch.prefix_scores(runs)])
            whole = det.predict(runs)
            row["prefix_equals_whole"] = float(np.max(np.abs(last - whole))) if len(runs) else 0.0
        out[name] = row
    return {"case": case, "n_test": len(test), "test_steps": n_steps,
            "false_alarms": false_alarms, "mined_from": str(mined) if mined else None,
            "earliest": [int(e) for e in earliest], "y": [int(v) for v in y_test],
            "detectors": out,
            "runtime": runtime.record(params)}


def _scored(first, earliest, y_test, runs, seconds: float, n_steps: int) -> dict[str, Any]:
    """One detector's delay metrics (rounded), speed and alarm step per test run (0: none)."""
    from ..detect.delays import delay_metrics

    steps = _steps(first)
    m = delay_metrics(steps, earliest, y_test, runs)
    return {**rounded(m), "seconds": round(seconds, 4),
            "steps_per_s": round(n_steps / max(seconds, 1e-9)),
            "alarms": [int(s) for s in steps]}


def online_rows(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``figures/online.md|csv``: one per case (in the order given) and detector,
    with :data:`COLUMNS` (undefined values, a monitor's threshold: empty).

    >>> d = {"spurious": 3, "caught_share": 1.0, "median_delay_steps": 0.0,
    ...      "p90_delay_steps": 0.0, "median_delay_s": 0.0, "exact_share": 1.0,
    ...      "false_alarms_per_run": 0.0, "normal": 3, "threshold": None}
    >>> rows = online_rows({"forbidden_zone": {"detectors": {"monitor": d}}})
    >>> [rows[0][c] for c in ("case", "detector", "spurious", "threshold")]
    ['forbidden_zone', 'monitor', 3, '']
    """
    rows = []
    for case, r in results.items():
        for name, m in r["detectors"].items():
            rows.append({"case": case, "detector": name,
                         **{c: "" if m.get(c) is None else m[c] for c in COLUMNS[2:]}})
    return rows


def online_wide(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The headline table (``figures/online_wide.md|csv``, the README's): per case the share of
    spurious runs each detector catches, the median delay in steps of the mined monitor and the
    learned detectors, and the learned detectors' false alarms per normal test run.

    >>> m = {"spurious": 4, "caught_share": 0.5, "median_delay_steps": 1.0,
    ...      "false_alarms_per_run": 0.25}
    >>> row = online_wide({"c": {"detectors": {"monitor": m, "team": m}}})[0]
    >>> row["team_caught"], row["team_median_delay"], row["paper_caught"]
    (0.5, 1.0, '')
    """
    rows = []
    for case, r in results.items():
        d = r["detectors"]

        def get(name, key, d=d):
            v = d.get(name, {}).get(key)
            return "" if v is None else v

        spurious = next((m["spurious"] for m in d.values() if "spurious" in m), "")
        row = {"case": case, "spurious": spurious}
        for name in ("monitor", "mined", "team", "paper"):
            row[f"{name}_caught"] = get(name, "caught_share")
            if name != "monitor":
                row[f"{name}_median_delay"] = get(name, "median_delay_steps")
            if name in ("team", "paper"):
                row[f"{name}_false_alarms"] = get(name, "false_alarms_per_run")
        rows.append({c: row[c] for c in WIDE})
    return rows
