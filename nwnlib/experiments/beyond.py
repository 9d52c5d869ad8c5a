"""Experiments beyond the paper (its §V limitations), run by notebook 07: localising the anomaly
(which step, which robot) with the exact monitor and with the learned detector's attributions,
against the generator's ground truth; one detector for all cases conditioned on the mission,
tested on the cases and on missions held out of training (:data:`HELD_OUT`); the per-case
detectors across environments (the mall and ``office_floor``); and, for the low-level case, how
much of its timing signal a per-robot statistic and the likelihood ratio of the generator's own
tables (:mod:`nwnlib.detect.oracle`) recover (:func:`robot_timing`) beside the model.

Ground truth (``labels.csv`` of a generated dataset): ``violation_step``, the step at which a
spurious run first left the normal mission's language (the monitor's trap step; -1 when only the
end of the run decides), and for low-level runs ``anomalous_robot`` and the first anomalous step.
Like ``pipeline``, this module sits above the formal core and the learner.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .. import ltl
from ..core.env import load as load_env
from ..data import trajlog
from ..data.cases import Case
from ..data.mine import start_labels
from ..detect.localise import monitor_blame
from ..detect.oracle import log_duration
from .config import Params
from .parallel import FitTask, fit_many
from .pipeline import rounded

__all__ = ["HELD_OUT", "conditioned", "cross_environment", "localisation", "pooled", "robot_timing",
           "timing_statistic"]

# Missions never seen in training, on the mall, with the operators of the seven cases.
HELD_OUT: tuple[Case, ...] = (
    Case("order_reversed", "F(y6 & F(y7 & F y8))", "F(y8 & F(y7 & F y6))",
         "visit y6, y7, y8 in this order (spurious: reversed)"),
    Case("forbidden_east", "F(y1 & F y3) & G(!y9 & !y10)", "F(y1 & F y3)",
         "visit y1 then y3, never entering y9 or y10"),
    Case("together", "F(y1 & y2) & F y8", "F y1 & F y2 & F y8",
         "be at y1 and y2 at once, and reach y8 (spurious: not necessarily at once)"),
    Case("either_or", "((F y5 & G !y6) | (F y6 & G !y5)) & F y3", "F y5 & F y6 & F y3",
         "visit y5 or y6, not both, and y3 (spurious: both)"),
)


def pooled(cases, tc) -> tuple[list, list[int], list[str], Any, dict[str, list[int]]]:
    r"""The conditioned model's data: every case's runs in one list, each with its mission, and
    the union of the per-case splits (``train.split`` with ``tc``'s seed and fractions, so each
    case's test runs are its per-case model's). ``cases`` maps a case to ``(trajectories, y,
    normal mission)``; returns ``(trajectories, y, missions, split, test indices per case)``.

    >>> from nwnlib.detect.train import TrainConfig
    >>> from nwnlib.data.trajlog import loads
    >>> runs = loads("\n".join(f"r1({d}):p9(y4),p6(y3)\n" for d in range(1, 21)))
    >>> t, y, m, s, tests = pooled({"a": (runs, [i % 2 for i in range(20)], "F y3"),
    ...                             "b": (runs, [i % 2 for i in range(20)], "F y4")}, TrainConfig())
    >>> len(t), m[0], m[20], len(s.train) + len(s.val) + len(s.test), [len(v) for v in tests.values()]
    (40, 'F y3', 'F y4', 40, [2, 2])
    """
    from ..detect import train

    trajs, y, missions, parts, tests = [], [], [], ([], [], []), {}
    for case, (runs, labels, mission) in cases.items():
        s = train.split(runs, labels, tc.seed, tc.val_fraction, tc.test_fraction)
        at = len(trajs)
        for part, idx in zip(parts, (s.train, s.val, s.test), strict=True):
            part.extend(at + i for i in idx)
        tests[case] = [at + i for i in s.test]
        trajs += runs
        y += labels
        missions += [mission] * len(runs)
    return trajs, y, missions, train.Split(*(tuple(p) for p in parts)), tests


def conditioned(params: Params, datasets_dir: str | Path, progress: bool = True) -> dict[str, Any]:
    """One mission-conditioned detector trained on every case's training split (at most
    ``beyond.conditioned_epochs`` epochs); its test metrics per case (the per-case models'
    splits) and on the :data:`HELD_OUT` missions (``beyond.held_out_n`` runs each), generated
    with the pipeline's seed."""
    import dataclasses

    from ..data.generate import generate
    from ..detect import conditioned as cond
    from ..detect import train

    datasets = {c: trajlog.read_dataset(Path(datasets_dir) / c) for c in params.cases.names}
    trajs, y, missions, split, tests = pooled(
        {c: (d.trajectories, d.y, d.meta["missions"]["normal"]) for c, d in datasets.items()},
        params.train)
    tc = dataclasses.replace(params.train, epochs=params.beyond.conditioned_epochs)
    result = cond.fit(trajs, y, missions, split, params.model, tc, progress and "conditioned")
    per_case = {}
    for case, idx in tests.items():
        p = cond.predict(result.model, [trajs[i] for i in idx], [missions[i] for i in idx],
                         result.vocab)
        per_case[case] = rounded(train.metrics([y[i] for i in idx], p, result.threshold))
    held = {}
    for c in HELD_OUT:
        d = generate(c, params.beyond.held_out_n, params.seed, params.environment.name, params.generator)
        p = cond.predict(result.model, d.trajectories, [c.normal] * len(d.trajectories),
                         result.vocab)
        held[c.name] = {"mission": c.normal, **rounded(train.metrics(
            [r["label"] for r in d.labels], p, result.threshold))}
    return {"train": len(split.train), "val": len(split.val), "epochs": len(result.history),
            "best_epoch": result.best_epoch, "train_seconds": round(result.seconds, 1),
            "threshold": round(float(result.threshold), 4), "cases": per_case, "held_out": held}


def cross_environment(params: Params, models_dir: str | Path,
                      progress: bool = True) -> dict[str, Any]:
    """Each case generated on ``beyond.other_environment`` (``beyond.cross_n`` runs; nominal
    durations with noise: no VMAS table there); the mall's per-case model tested on its test
    split, and a model trained there (same split). The seven fits run
    ``params.parallel.workers`` at a time on ``parallel.threads`` threads each
    (:func:`parallel.fit_many`: the same rows with any number of workers but for
    ``train_seconds_here``)."""
    from ..data.generate import generate
    from ..detect import families, train

    env_name = params.beyond.other_environment
    fit_train = params.parallel.side_by_side(params.train)   # parallel.threads per fit
    mall, tasks = {}, []   # per case: the mall model's row; the fit on the other map
    for case in params.cases.names:
        d = generate(case, params.beyond.cross_n, params.seed, env_name, params.generator)
        y = [int(r["label"]) for r in d.labels]
        model, vocab, threshold, _ = families.get("paper").load(Path(models_dir) / f"{case}.pt")
        s = train.split(d.trajectories, y, params.train.seed, params.train.val_fraction,
                        params.train.test_fraction)
        test = [d.trajectories[i] for i in s.test]
        with warnings.catch_warnings(record=True) as caught:  # ids the mall never showed it
            warnings.simplefilter("always")
            p = train.predict(model, test, vocab)
        mall[case] = {"mall_model": rounded(train.metrics([y[i] for i in s.test], p, threshold)),
                      "mall_model_warnings": [str(w.message) for w in caught]}
        tasks.append(FitTask(d.trajectories, y, params.model, fit_train, f"{env_name} {case}", s))
    fitted = fit_many(tasks, params.parallel.workers, progress,
                      backend=params.parallel.backend, scheduler=params.parallel.scheduler)
    rows = {}
    for (case, row), task, there in zip(mall.items(), tasks, fitted, strict=True):
        rows[case] = {**row, "trained_here": rounded(train.evaluate(there, task.trajectories,
                                                                     task.y)),
                      "epochs_here": len(there.history),
                      "train_seconds_here": round(there.seconds, 1)}
    return {"environment": env_name, "cases": rows}


def localisation(data_dir: str | Path, model_path: str | Path) -> dict[str, Any]:
    """Step and robot localisation on the spurious runs of a trained case's test split: the
    model's top-1/top-3 step and top-1 robot by gradient x input, the monitor's exact blame."""
    from ..detect import families, train
    from ..detect.attribution import explain

    data = trajlog.read_dataset(data_dir)
    model, vocab, _, ck = families.get("paper").load(model_path)
    if ck["extra"].get("dataset_hash") != train.dataset_hash(data.trajectories):
        raise ValueError(f"{model_path} was not trained on {data_dir} (dataset hashes differ)")
    env = load_env(data.meta["environment"])
    start = start_labels(env, data.meta["team_start"])
    dfa = ltl.to_dfa(data.meta["missions"]["normal"])
    labels = data.labels.set_index("index")
    idx = [i for i in ck["extra"]["test_indices"] if data.y[i] == 1]
    trajs = [data.trajectories[i] for i in idx]
    explanations = explain(model, trajs, vocab)
    step_rows, robot_rows, blame_rows = [], [], []
    for i, t, e in zip(idx, trajs, explanations, strict=True):
        truth_step = int(labels.at[i, "violation_step"])
        truth_robot = int(labels.at[i, "anomalous_robot"])
        blame = monitor_blame(dfa, t, start, data.meta["semantics"])
        if truth_step >= 0:
            step_rows.append((e.step == truth_step, truth_step in e.top_steps(3),
                              blame.step == truth_step, 1 / len(t)))
        if truth_robot >= 0:
            robot_rows.append((e.robot == truth_robot, 1 / len({a.robot for s in t for a in s})))
        if blame.kind == "trap" and blame.robots:
            blame_rows.append(e.robot in blame.robots)

    def mean(rows, k):
        return round(float(np.mean([r[k] for r in rows])), 4) if rows else None

    return {"case": data.meta["case"], "spurious_test": len(idx),
            "step": {"n": len(step_rows), "model_top1": mean(step_rows, 0),
                     "model_top3": mean(step_rows, 1), "monitor": mean(step_rows, 2),
                     "chance_top1": mean(step_rows, 3)},
            "robot": {"n": len(robot_rows), "model": mean(robot_rows, 0),
                      "chance": mean(robot_rows, 1)},
            "robot_vs_monitor_blame": {"n": len(blame_rows),
                                       "model": round(float(np.mean(blame_rows)), 4)
                                       if blame_rows else None}}


def timing_statistic(trajectory: trajlog.Trajectory, log_mean: dict[tuple[int, int], float],
                     log_sd: float) -> float:
    """The largest |z| over robots of the mean log-duration excess of a robot's moves over each
    move's nominal log mean (``log_mean``, from the training split's normal runs), scaled by
    ``log_sd`` and sqrt(number of moves): one robot slow or fast throughout scores high.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(10):p9(y4),p6(y3)-r2(5):p9(y4),p8(y8)\\n")[0]
    >>> round(timing_statistic(t, {(9, 6): math.log(5), (9, 8): math.log(5)}, 0.2), 2)
    3.47
    """
    excess: dict[int, list[float]] = {}
    for step in trajectory:
        for a in step:
            mean = log_mean.get((a.p_start, a.p_end))
            if mean is not None:
                excess.setdefault(a.robot, []).append(log_duration(a) - mean)
    return max((abs(float(np.mean(v))) * math.sqrt(len(v)) / log_sd for v in excess.values()),
               default=0.0)


def robot_timing(params: Params, data_dir: str | Path, model_path: str | Path,
                 tables_dir: str | Path) -> dict[str, Any]:
    """On the low-level case: :func:`timing_statistic` (move means from the training split's
    normal runs, threshold on validation) and the likelihood-ratio reference of
    :mod:`nwnlib.detect.oracle` (the generator's duration tables in ``tables_dir`` and capacities; the
    Bayes decision, no threshold fitted) beside the train stage's model (``model_path``, its
    threshold), per anomaly variant, on that model's test split."""
    from ..detect import families, train
    from ..detect.oracle import LikelihoodRatio, capacities
    from .pipeline import load_tables

    ll = params.generator.low_level
    if ll.anomalous_robots != 1:
        raise ValueError(f"generator.low_level.anomalous_robots: the likelihood-ratio reference "
                         f"models one anomalous robot, got {ll.anomalous_robots}")
    data = trajlog.read_dataset(data_dir)
    y = data.y
    model, vocab, model_threshold, ck = families.get("paper").load(model_path)
    s = train.split(data.trajectories, y, params.train.seed, params.train.val_fraction,
                    params.train.test_fraction)
    if list(s.test) != list(ck["extra"]["test_indices"]):
        raise ValueError(f"{data_dir}: the split differs from the test split of {model_path}")
    logs: dict[tuple[int, int], list[float]] = {}
    for i in s.train:
        if y[i] == 0:
            for step in data.trajectories[i]:
                for a in step:
                    logs.setdefault((a.p_start, a.p_end), []).append(log_duration(a))
    log_mean = {m: float(np.mean(v)) for m, v in logs.items()}
    log_sd = float(np.sqrt(np.mean([np.var(v) for v in logs.values()])))
    score = {i: timing_statistic(data.trajectories[i], log_mean, log_sd) for i in (*s.val, *s.test)}
    top = max(score.values()) or 1.0
    p_val = np.array([score[i] / top for i in s.val])
    threshold = train.best_threshold(np.array([y[i] for i in s.val]), p_val)
    p_test = np.array([score[i] / top for i in s.test])
    y_test = [y[i] for i in s.test]
    model_p = train.predict(model, [data.trajectories[i] for i in s.test], vocab)
    env = load_env(data.meta["environment"])
    tables = load_tables(tables_dir)
    oracle = LikelihoodRatio(tables["nominal"], {k: tables[k] for k in ("slow", "fast")},
                             {int(r[1:]): env.place_id(q) for r, q in data.meta["team_start"].items()},
                             capacities(env, ll.nominal_capacity, ll.start_capacity), ll.variants)
    lr = oracle.scores([data.trajectories[i] for i in s.test])
    variant = data.labels.set_index("index")["variant"]
    rows = {}
    for v in sorted(set(variant[i] for i in s.test)):
        m = np.array([variant[i] == v for i in s.test])
        rows[v] = {"n": int(m.sum()),
                   "model_flagged": round(float((model_p[m] >= model_threshold).mean()), 4),
                   "timing_flagged": round(float((p_test[m] >= threshold).mean()), 4),
                   "likelihood_ratio_flagged": round(float((lr[m] >= 0).mean()), 4)}
    return {"case": data.meta["case"], "log_sd_per_move": round(log_sd, 4),
            "timing_statistic": rounded(train.metrics(y_test, p_test, threshold)),
            "likelihood_ratio": rounded(train.metrics(y_test, lr, 0.0)),
            "model": rounded(train.metrics(y_test, model_p, model_threshold)), "by_variant": rows}
