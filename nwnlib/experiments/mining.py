"""The mission learner in the pipeline (notebooks 09-11): Table I's mission cases and the
authors' published files, learned from their labelled runs (issue "Learn the mission").

Per mission case (:func:`mine_case`): the formula learned from Table I's training split (the
same stratified, seeded split as the detector's), chosen on its validation split, tested on its
test split; compared with the case's normal mission exactly (the languages) and on
``mine.fresh_runs`` fresh generated runs of both missions; a sample-efficiency curve (nested
label-balanced subsets of the training split, ``mine.seeds`` seeds per size, the same test
split); and a noise check (``mine.noise`` of the training and validation labels flipped).
On the published files (:func:`mine_published`): each file's normal and spurious segments under
``renew`` semantics, with its README labels and (where NOTES.md recovered the mission) the
replay labels, tested on its Testset file. Like ``pipeline``, this module sits above the formal
core and the learner.
"""

from __future__ import annotations

import random
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import ltl
from ..core.env import load as load_env
from ..data import authors, trajlog
from ..data.cases import Case
from ..data.generate import generate
from ..data.mine import observation_traces
from ..ltl.compare import equivalent
from ..ltl.learn import confusion, learn
from .config import Params

__all__ = ["EFFICIENCY_COLUMNS", "MINED_COLUMNS", "PUBLISHED_COLUMNS", "CaseLearning",
           "efficiency_rows", "efficiency_table", "efficiency_wide", "fresh_traces", "learn_case",
           "mine_case", "mine_published", "mined_rows", "recovered"]

MINED_COLUMNS = ("case", "formula", "size", "choice", "f1", "n", "same_language", "disagreements",
                 "fresh_runs", "seconds", "noise_recovered", "smallest", "specific")
EFFICIENCY_COLUMNS = ("case", "runs", "seeds", "f1_mean", "f1_min", "recovered", "seconds_mean")
PUBLISHED_COLUMNS = ("dataset", "labels", "n", "formula", "test_f1", "test_n", "mission",
                     "same_language", "seconds")


def _case(data: trajlog.Dataset) -> Case:
    m = data.meta["missions"]
    return Case(data.meta["case"], m["normal"], m["spurious"], "")


def _split(params: Params, data: trajlog.Dataset):
    """Table I's split of the dataset (``train.split`` with the train section's seed and
    fractions: the detector's very split)."""
    from ..detect import train

    tc = params.train
    return train.split(data.trajectories, data.y, tc.seed, tc.val_fraction, tc.test_fraction)


def fresh_traces(params: Params, case: Case, n: int, seed: int, env: str, semantics: str
                 ) -> tuple[list, np.ndarray]:
    """Observation traces of ``n`` fresh generated runs of both missions of ``case`` (dataset
    seed ``seed``, the pipeline's generator) and whether each satisfies the normal mission."""
    d = generate(case, n, seed, env=env, params=params.generator)
    traces = observation_traces(d.trajectories, load_env(env), semantics, d.meta["team_start"])
    return traces, ltl.monitor_batch(case.normal_formula, traces).satisfied


def recovered(formula: ltl.Formula, truth: ltl.Formula | str, fresh: Sequence,
              fresh_ok: np.ndarray) -> tuple[bool, bool, int]:
    """(same language, recovered, disagreements on the fresh runs): recovered when the
    languages are equal or no fresh run tells the two formulas apart."""
    same = equivalent(formula, truth).equal
    dis = int((ltl.monitor_batch(formula, fresh).satisfied != fresh_ok).sum()) if len(fresh) else 0
    return same, same or dis == 0, dis


def _balanced(idx: Sequence[int], y: Sequence[int], k: int, rng: random.Random) -> list[int]:
    """``k`` indices of ``idx``, half of each label (as many as there are)."""
    by = {0: [i for i in idx if y[i] == 0], 1: [i for i in idx if y[i] == 1]}
    for v in by.values():
        rng.shuffle(v)
    return sorted(by[0][: k // 2] + by[1][: k - k // 2])


@dataclass(frozen=True)
class CaseLearning:
    """The learner on one case's dataset: its runs' observation traces and labels, Table I's
    split, the learned result (on the training split, chosen on the validation split), the
    search's seconds and the formula's confusion on the test split."""

    traces: list
    y: np.ndarray
    split: Any
    result: Any
    seconds: float
    test: Any


def learn_case(params: Params, data: trajlog.Dataset, data_dir: str | Path) -> CaseLearning:
    """The mission learned from one case's dataset (read from ``data_dir``), as Table I's
    ``mined_f1`` has it: :func:`mine_case`'s first step, and the claims check's."""
    traces = observation_traces(data.trajectories, load_env(data.meta["environment"]),
                                data.meta["semantics"], data.meta["team_start"], str(data_dir))
    y = np.asarray(data.y, dtype=np.int64)
    s = _split(params, data)

    def sub(idx):
        return [traces[i] for i in idx], y[list(idx)]

    t0 = time.perf_counter()
    r = learn(*sub(s.train), params.mine.learner, validation=sub(s.val))
    seconds = time.perf_counter() - t0
    return CaseLearning(traces, y, s, r, seconds, confusion(r.formula, *sub(s.test)))


def mine_case(params: Params, data_dir: str | Path) -> dict[str, Any]:
    """The learner on one mission case's dataset (see the module docstring)."""
    data = trajlog.read_dataset(data_dir)
    case = _case(data)
    env, sem = data.meta["environment"], data.meta["semantics"]
    learned = learn_case(params, data, data_dir)
    traces, y, s, r, seconds, test = (learned.traces, learned.y, learned.split, learned.result,
                                      learned.seconds, learned.test)
    tr, va, te = list(s.train), list(s.val), list(s.test)
    lp = params.mine.learner

    def sub(idx):
        return [traces[i] for i in idx], y[idx]

    fresh, fresh_ok = fresh_traces(params, case, params.mine.fresh_runs, params.mine.fresh_seed,
                                   env, sem)
    kinds = {}
    for name, c in (("chosen", r), ("smallest", r.smallest), ("specific", r.specific)):
        same, rec, dis = recovered(c.formula, case.normal_formula, fresh, fresh_ok)
        kinds[name] = {"formula": str(c.formula), "size": c.size, "same_language": same,
                       "recovered": rec, "disagreements": dis}
    # noise: flip a share of the training and validation labels, learn with an error budget
    rng = np.random.default_rng(params.seed)
    noisy = y.copy()
    for idx in (tr, va):
        flip = rng.choice(idx, int(round(params.mine.noise * len(idx))), replace=False)
        noisy[flip] = 1 - noisy[flip]
    rn = learn([traces[i] for i in tr], noisy[tr], replace(lp, max_error=params.mine.noise_max_error),
               validation=([traces[i] for i in va], noisy[va]))
    n_same, n_rec, n_dis = recovered(rn.formula, case.normal_formula, fresh, fresh_ok)
    return {
        "case": case.name, "mission": case.normal, "environment": env, "semantics": sem,
        "split": {"train": len(tr), "val": len(va), "test": len(te)},
        "formula": str(r.formula), "size": r.size, "choice": r.choice, "seconds": round(seconds, 2),
        "complete": r.complete, "dfa_states": r.dfa_states, "patterns": r.n_patterns,
        "notes": list(r.notes), "train": r.train.as_dict(), "test": test.as_dict(),
        "fresh_runs": len(fresh), "fresh_seed": params.mine.fresh_seed, "kinds": kinds,
        "noise": {"flipped": params.mine.noise, "max_error": params.mine.noise_max_error,
                  "formula": str(rn.formula), "same_language": n_same, "recovered": n_rec,
                  "disagreements": n_dis, "test": confusion(rn.formula, *sub(te)).as_dict(),
                  "seconds": round(rn.seconds, 2)},
        "efficiency": efficiency_rows(params, case, traces, y, tr, te, fresh, fresh_ok),
    }


def efficiency_rows(params: Params, case: Case, traces: Sequence, y: np.ndarray,
                    train_idx: Sequence[int], test_idx: Sequence[int], fresh: Sequence,
                    fresh_ok: np.ndarray) -> list[dict[str, Any]]:
    """Test F1 and recovery of the mission from ``mine.sizes`` training runs (label-balanced
    subsets of the training split, one per seed; the learner holds out its own validation
    share), the same test split for every size."""
    rows = []
    test_t, test_y = [traces[i] for i in test_idx], y[list(test_idx)]
    for k in params.mine.sizes:
        if k > len(train_idx):
            continue
        for seed in range(params.mine.seeds):
            idx = _balanced(train_idx, y, k, random.Random(f"{params.seed}/{case.name}/{k}/{seed}"))
            ys = y[idx]
            if ys.min() == ys.max():
                continue
            r = learn([traces[i] for i in idx], ys, params.mine.learner, seed=seed)
            same, rec, dis = recovered(r.formula, case.normal_formula, fresh, fresh_ok)
            rows.append({"runs": k, "seed": seed, "formula": str(r.formula),
                         "f1": round(confusion(r.formula, test_t, test_y).f1, 4),
                         "same_language": same, "recovered": rec, "disagreements": dis,
                         "seconds": round(r.seconds, 2)})
    return rows


def efficiency_table(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per case and training size: mean and worst test F1 over the seeds, how many
    seeds recovered the mission.

    >>> res = {"c": {"efficiency": [{"runs": 10, "f1": 0.9, "recovered": True, "seconds": 1.0},
    ...                              {"runs": 10, "f1": 0.7, "recovered": False, "seconds": 3.0}]}}
    >>> efficiency_table(res)[0]["f1_mean"], efficiency_table(res)[0]["recovered"]
    (0.8, '1/2')
    """
    rows = []
    for case, r in results.items():
        sizes = sorted({e["runs"] for e in r["efficiency"]})
        for k in sizes:
            es = [e for e in r["efficiency"] if e["runs"] == k]
            rows.append({"case": case, "runs": k, "seeds": len(es),
                         "f1_mean": round(statistics.fmean(e["f1"] for e in es), 4),
                         "f1_min": round(min(e["f1"] for e in es), 4),
                         "recovered": f"{sum(e['recovered'] for e in es)}/{len(es)}",
                         "seconds_mean": round(statistics.fmean(e["seconds"] for e in es), 2)})
    return rows


def efficiency_wide(rows: Sequence[Mapping[str, Any]]) -> tuple[list[dict[str, Any]], list[str]]:
    """:func:`efficiency_table`'s rows as one row per case, a column per training size holding
    ``mean F1 (recovered)``; returns the rows and the columns.

    >>> rows = [{"case": "c", "runs": 10, "f1_mean": 0.9, "recovered": "1/2"}]
    >>> efficiency_wide(rows)
    ([{'case': 'c', '10 runs': '0.900 (1/2)'}], ['case', '10 runs'])
    """
    sizes = sorted({r["runs"] for r in rows})
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        out.setdefault(r["case"], {"case": r["case"]})[f"{r['runs']} runs"] = (
            f"{r['f1_mean']:.3f} ({r['recovered']})")
    return list(out.values()), ["case", *(f"{k} runs" for k in sizes)]


def mined_rows(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``figures/mined``: per case, the learned formula and how it compares with the mission."""
    out = []
    for case, r in results.items():
        k = r["kinds"]["chosen"]
        out.append({"case": case, "formula": r["formula"], "size": r["size"], "choice": r["choice"],
                    "f1": r["test"]["f1"], "n": r["test"]["n"], "same_language": k["same_language"],
                    "disagreements": k["disagreements"], "fresh_runs": r["fresh_runs"],
                    "seconds": r["seconds"], "noise_recovered": r["noise"]["recovered"],
                    "smallest": r["kinds"]["smallest"]["formula"],
                    "specific": r["kinds"]["specific"]["formula"]})
    return out


def mine_published(params: Params, files: Mapping[str, tuple[list, list]] | None
                   ) -> dict[str, Any]:
    """The learner on each published ``DatasetK_noisy`` (its normal and spurious segments:
    the slow/fast ones differ in timing only, which no mission sees), README labels with the
    ``published_max_error`` budget and, for the files whose mission NOTES.md recovered, the
    replay labels; tested on ``TestsetK_noisy``; ``renew`` semantics (the rule the authors'
    files replay under)."""
    from .pipeline import published_labelings

    if files is None:
        return {"available": False, "data": str(params.published.data), "rows": []}
    env = load_env("shopping_mall")
    lp = replace(params.mine.learner, max_conj=params.mine.published_max_conj)
    rows = []
    traces: dict[str, tuple] = {}   # k -> the mission runs' indices and traces (both labellings)
    for k, labels, y, y_t in published_labelings(params, files):
        if k not in traces:
            (trajs, segs), (tests, test_segs) = files[f"Dataset{k}_noisy"], files[f"Testset{k}_noisy"]
            keep, keep_t = _mission_runs(segs), _mission_runs(test_segs)
            traces[k] = (keep, keep_t,
                         observation_traces([trajs[i] for i in keep], env, "renew", None,
                                            f"Dataset{k}_noisy"),
                         observation_traces([tests[i] for i in keep_t], env, "renew", None,
                                            f"Testset{k}_noisy"))
        keep, keep_t, tr, te = traces[k]
        relabel = labels == "replay"
        yy, yt = [y[i] for i in keep], [y_t[i] for i in keep_t]
        budget = 0.0 if relabel else params.mine.published_max_error
        t0 = time.perf_counter()
        r = learn(tr, yy, replace(lp, max_error=budget))
        seconds = time.perf_counter() - t0
        mission = authors.MISSIONS.get(k)
        rows.append({"dataset": f"Dataset{k}_noisy", "labels": labels, "n": len(yy),
                     "formula": str(r.formula), "size": r.size, "choice": r.choice,
                     "train_errors": r.train.errors,
                     "test_f1": round(confusion(r.formula, te, yt).f1, 4), "test_n": len(yt),
                     "mission": mission or "",
                     "same_language": equivalent(r.formula, mission).equal if mission else None,
                     "max_error": budget, "seconds": round(seconds, 2), "notes": list(r.notes)})
    return {"available": True, "data": str(params.published.data), "rows": rows,
            "limit": params.published_limit}


def _mission_runs(segments) -> list[int]:
    """The runs of the normal and spurious segments (not the slow/fast ones)."""
    return [i for a, b, _, name in segments if "slow" not in name and "fast" not in name
            for i in range(a, b)]
