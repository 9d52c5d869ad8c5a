"""The stages of the reproduction pipeline as functions (docs/design.md §9; paper §IV).

Each numbered notebook runs one of these and shows its result; ``dvc.yaml`` runs the notebooks.
The functions take the checked ``params.yaml`` (:func:`load`, with the ``smoke`` sizes applied
when ``scale: smoke``) and plain paths, and return JSON-ready dictionaries:

* :func:`lowlevel_tables` — VMAS duration tables (nominal, slow, fast profiles; paper §III-C),
* :func:`generate_case` — one case's dataset, timed by the nominal table (paper §III-B, §IV-A),
* :func:`train_case` — the detector of one case, evaluated on its test split beside the exact
  monitor of the normal mission and the bag-of-transitions baseline (paper §IV-B, Table I),
* :func:`ablation_run` — one of the paper's ablations, or one number of layers (Table II),
* :func:`published` — the detector on the authors' ShoppingMall files, with README labels and
  with labels recomputed by replay (issue "Detection", tables (a) and (b)).

Like the CLI, this module sits above everything: it joins the formal core, the simulator and the
learner, and nothing of the package imports it.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..base.files import write_text_atomic
from ..core.env import load as load_env
from ..data import authors, trajlog
from .config import Params, load_params, scaled
from .parallel import FitTask, fit_many

__all__ = ["PROFILES", "ablation_run", "case_stem", "family_config", "generate_case", "load",
           "load_tables", "lowlevel_tables", "monitor_scores", "published", "published_stem",
           "rounded", "test_predictions", "train_case"]

PROFILES = ("nominal", "slow", "fast")  # the duration tables of the lowlevel stage

def load(path: str | Path = "params.yaml", scale: str | None = None) -> Params:
    """``params.yaml`` checked (``scale``, when given, overrides its ``scale``), with the smoke
    sizes applied when the scale is ``smoke``.

    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "params.yaml"
    >>> _ = f.write_text("scale: smoke\\n")
    >>> load(f).cases.n
    40
    """
    params = load_params(path)
    if scale is not None:
        if scale not in ("full", "smoke"):
            raise ValueError(f"scale: expected 'full' or 'smoke', got {scale!r}")
        params = dataclasses.replace(params, scale=scale)
    return scaled(params)


def rounded(m: dict[str, Any]) -> dict[str, Any]:
    """``m`` with its floats rounded to 4 digits (the metrics' precision in every table).

    >>> rounded({"f1": 0.987654, "n": 12})
    {'f1': 0.9877, 'n': 12}
    """
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in m.items()}


# -- lowlevel ------------------------------------------------------------------------------------
def lowlevel_tables(params: Params, out_dir: str | Path, progress: bool = False) -> dict[str, Any]:
    """Measure the duration table of every profile with VMAS and write ``<profile>.json``."""
    from ..data import durations
    from ..lowlevel.simulate import duration_table

    env = load_env(params.environment.name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"environment": env.name, "moves": len(env.moves),
                               "repeats": params.lowlevel.repeats}
    for name in PROFILES:
        t0 = time.perf_counter()
        table = duration_table(env, params.lowlevel, params.seed, name, progress=progress)
        durations.save(table, out / f"{name}.json", replace=True)
        means = [m.mean for m in table.moves.values()]
        summary[name] = {"seconds": round(time.perf_counter() - t0, 1),
                         "failures": len(table.meta["failures"]),
                         "mean_duration": round(float(np.mean(means)), 3)}
    return summary


def load_tables(directory: str | Path) -> dict[str, Any]:
    """The duration tables written by :func:`lowlevel_tables`, by profile (missing: an error
    saying which notebook writes them)."""
    from ..data import durations

    missing = [n for n in PROFILES if not (Path(directory) / f"{n}.json").is_file()]
    if missing:
        raise FileNotFoundError(f"{directory}: no duration table {missing[0]}.json (notebook "
                                "03_simulate_lowlevel writes them: run it first, or `dvc repro "
                                "lowlevel`)")
    return {name: durations.load(Path(directory) / f"{name}.json") for name in PROFILES}


# -- generate ------------------------------------------------------------------------------------
def generate_case(params: Params, case: str, tables_dir: str | Path, out_dir: str | Path):
    """Generate ``case`` (``cases.n`` runs) timed by the measured tables; write and return it."""
    from ..data.generate import generate

    tables = load_tables(tables_dir)
    data = generate(case, params.cases.n, params.seed, params.environment.name, params.generator,
                    durations=tables["nominal"],
                    profile_tables={"slow": tables["slow"], "fast": tables["fast"]})
    data.write(out_dir, replace=True)
    return data


# -- train -------------------------------------------------------------------------------------
def monitor_scores(data: trajlog.Dataset, indices) -> tuple[np.ndarray, float]:
    """The exact monitor of the dataset's normal mission as a detector on ``indices``: 1.0 where
    the trajectory violates it; and its speed in trajectories per second."""
    from ..data.mine import start_labels
    from ..detect.baselines import monitor_predict

    env = load_env(data.meta["environment"])
    start = start_labels(env, data.meta["team_start"])
    trajs = [data.trajectories[i] for i in indices]
    t0 = time.perf_counter()
    p = monitor_predict(trajs, data.meta["missions"]["normal"], start, data.meta["semantics"])
    return p, len(trajs) / max(time.perf_counter() - t0, 1e-9)


def _inference_speed(result, trajectories) -> float:
    from ..detect import detectors

    det = detectors.trained(result)
    det.predict(trajectories[:64])  # warm-up
    t0 = time.perf_counter()
    det.predict(trajectories)
    return len(trajectories) / max(time.perf_counter() - t0, 1e-9)


def _fit(params: Params, trajectories, y, config, progress: bool | str):
    from ..detect import detectors

    return detectors.fit(trajectories, y, config, params.train, progress=progress)


def __getattr__(name: str):
    """``FAMILIES``: the detector families' names (:data:`nwnlib.detect.families.FAMILIES`),
    read on first use so that importing the pipeline loads no torch."""
    if name == "FAMILIES":
        from ..detect.families import FAMILIES

        return tuple(FAMILIES)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _family(family: str):
    from ..detect import families

    try:
        return families.get(family)
    except KeyError as exc:
        raise ValueError(exc.args[0]) from None


def family_config(params: Params, family: str):
    """The detector configuration of ``family``: its ``params.yaml`` section (``paper``:
    ``model``, ``team``: ``team``; a family without one: its default configuration).

    >>> family_config(load(scale="smoke"), "team").d_model
    128
    """
    fam = _family(family)
    return getattr(params, fam.params_key) if fam.params_key else fam.default()


def case_stem(family: str, case: str) -> str:
    """The file-name stem of ``family``'s outputs for ``case`` (models, figures, metrics).

    >>> case_stem("paper", "recurrency"), case_stem("team", "recurrency")
    ('recurrency', 'team_recurrency')
    """
    return _family(family).case_stem(case)


def published_stem(family: str) -> str:
    """The file-name stem of ``family``'s published-data outputs.

    >>> published_stem("paper"), published_stem("team")
    ('published', 'published_team')
    """
    return _family(family).published_stem


def _validation(result) -> dict[str, float]:
    best = result.history[result.best_epoch - 1]
    return {"val_loss": round(best["val_loss"], 4), "val_f1": round(best["val_f1"], 4),
            "val_accuracy": round(best["val_accuracy"], 4)}


def train_case(params: Params, case: str, data_dir: str | Path, model_path: str | Path,
               progress: bool = True, family: str = "paper") -> dict[str, Any]:
    """Train the detector of ``case`` (``family``: the paper's, or the team detector) on its
    dataset; evaluate it, the monitor and the baseline on the test split; save the checkpoint
    (with its curves as ``<model>.curves.csv``)."""
    from ..detect import detectors, train
    from ..detect.baselines import BagOfTransitions

    data = trajlog.read_dataset(data_dir)
    y = data.y
    config = family_config(params, family)
    result = _fit(params, data.trajectories, y, config, progress and f"{family} {case}")
    test_idx = list(result.split.test)
    test_trajs = [data.trajectories[i] for i in test_idx]
    y_test = [y[i] for i in test_idx]
    p_test = detectors.trained(result).predict(test_trajs)
    test = train.metrics(y_test, p_test, result.threshold)
    p_mon, mon_speed = monitor_scores(data, test_idx)
    bag = BagOfTransitions(params.seed).fit([data.trajectories[i] for i in result.split.train],
                                            [y[i] for i in result.split.train])
    p_bag = bag.predict_proba(test_trajs)
    split = {"train": len(result.split.train), "val": len(result.split.val), "test": len(test_idx),
             "duplicates": result.split.duplicates, "conflicts": result.split.conflicts}
    extra = {"data": str(data_dir), "dataset_hash": train.dataset_hash(data.trajectories),
             "test_indices": test_idx, "test_metrics": test, "split": split, "case": case}
    Path(model_path).parent.mkdir(parents=True, exist_ok=True)
    detectors.save(model_path, result, params.train, extra, replace=True)
    write_text_atomic(f"{model_path}.curves.csv", train.curves_csv(result.history))
    return {"case": case, "n": len(y), "split": split, "model": rounded(test),
            "monitor": rounded(train.metrics(y_test, p_mon, 0.5)),
            "bag_of_transitions": rounded(train.metrics(y_test, p_bag, 0.5)),
            "threshold": round(float(result.threshold), 4), "layers": config.layers,
            "epochs": len(result.history), "best_epoch": result.best_epoch,
            "validation": _validation(result), "train_seconds": round(result.seconds, 1),
            "model_traj_per_s": round(_inference_speed(result, test_trajs)),
            "monitor_traj_per_s": round(mon_speed),
            "history": result.history,
            "test_scores": {"y": [int(v) for v in y_test],
                            "p": [round(float(v), 6) for v in p_test]}}


def test_predictions(model_path: str | Path, data_dir: str | Path
                     ) -> tuple[trajlog.Dataset, list[int], np.ndarray, float]:
    """The test split of a :func:`train_case` checkpoint predicted again: the dataset, the test
    indices, the scores and the threshold. The checkpoint must come from this dataset (its hash)
    and the predictions must give the confusion counts it recorded."""
    from ..detect import families, train

    model, vocab, threshold, ck = families.get("paper").load(model_path)
    extra = ck["extra"]
    missing = [k for k in ("dataset_hash", "test_indices", "test_metrics") if k not in extra]
    if missing:
        raise ValueError(f"{model_path}: not a train stage checkpoint (no {', '.join(missing)})")
    data = trajlog.read_dataset(data_dir)
    digest = train.dataset_hash(data.trajectories)
    if extra["dataset_hash"] != digest:
        raise ValueError(f"{model_path}: trained on another dataset than {data_dir} (dataset hash "
                         f"{extra['dataset_hash']!r}, the directory's {digest!r})")
    idx = [int(i) for i in extra["test_indices"]]
    p = train.predict(model, [data.trajectories[i] for i in idx], vocab)
    got = train.metrics([data.y[i] for i in idx], p, threshold)
    counts = ("tp", "fp", "fn", "tn")
    if any(got[k] != extra["test_metrics"][k] for k in counts):
        raise ValueError(f"{model_path}: predicting its test split again gives "
                         f"{ {k: got[k] for k in counts} }, the checkpoint recorded "
                         f"{ {k: extra['test_metrics'][k] for k in counts} }")
    return data, idx, p, threshold


# -- ablation ----------------------------------------------------------------------------------
def ablation_run(params: Params, data_dir: str | Path, run: str, paper_row: dict[str, Any],
                 progress: bool = True) -> dict[str, Any]:
    """One row of Table II or of the choice of L, on the ablation case's dataset and the split of
    the train stage. ``run`` is an ablation of ``ablation.configs`` (``params.model`` with it
    applied, at most ``ablation.epochs`` epochs) or ``layers_N`` (``params.model`` with N layers,
    trained as ``train`` says, compared on validation loss). ``paper_row`` is the train stage's
    result for the case: ``layers_N`` of the configured N is that run, not trained again.

    >>> try:
    ...     ablation_run(load(scale="smoke"), ".", "mean", {})
    ... except ValueError as exc:
    ...     print(str(exc)[:55])
    unknown run 'mean': expected one of onehot, raw, mean_p
    """
    from ..detect import train
    from ..detect.detector_params import ablated

    a = params.ablation
    if run not in a.runs:
        raise ValueError(f"unknown run {run!r}: expected one of {', '.join(a.runs)}")
    if run.startswith("layers_"):
        n_layers = int(run.removeprefix("layers_"))
        row = {"run": run, "layers": n_layers}
        if n_layers == params.model.layers:
            return {**row, **paper_row["model"], "epochs": paper_row["epochs"],
                    "train_seconds": paper_row["train_seconds"], **paper_row["validation"],
                    "trained": "train stage"}
        config, tc = dataclasses.replace(params.model, layers=n_layers), params.train
    else:
        row = {"run": run, "ablation": run}
        config = ablated(params.model, run)
        tc = dataclasses.replace(params.train, epochs=min(a.epochs, params.train.epochs))
    data = trajlog.read_dataset(data_dir)
    if len(data.y) != paper_row["n"]:
        raise ValueError(f"{data_dir} has {len(data.y)} runs, the train stage's result "
                         f"{paper_row['n']}: not the dataset it was trained on")
    result = train.fit(data.trajectories, data.y, config, tc, progress=progress and f"ablation {run}")
    m = train.evaluate(result, data.trajectories, data.y)
    return {**row, **rounded(m), "epochs": len(result.history), "best_epoch": result.best_epoch,
            "train_seconds": round(result.seconds, 1), **_validation(result),
            "trained": "here", "history": result.history}


# -- published data ------------------------------------------------------------------------------
def published_labels(k: str, trajectories, segments, relabel: bool) -> list[int]:
    """Labels of a published file: its README segments, or (``relabel``) recomputed: spurious
    iff the run violates the normal mission under ``renew`` semantics (a step the normal net
    refuses, or a run that ends unsatisfied), or lies in a slow/fast segment."""
    y = [0] * len(trajectories)
    for a, b, label, _ in segments:
        for i in range(a, min(b, len(trajectories))):
            y[i] = label
    if not relabel:
        return y
    from .. import ltl
    from ..core.nwn import SystemNet
    from ..data.replay import replay_one

    net = SystemNet(load_env("shopping_mall"), authors.MISSIONS[k], semantics="renew",
                    guided=False)
    dfa = ltl.to_dfa(authors.MISSIONS[k])
    out = []
    for i, t in enumerate(trajectories):
        timing = any(a <= i < b and ("slow" in name or "fast" in name) for a, b, _, name in segments)
        r = replay_one(net, t, i)
        violated = r.first_illegal_step >= 0 or not ltl.monitor(dfa, list(r.observations)).satisfied
        out.append(int(timing or violated))
    return out


def published_labelings(params: Params, files: dict[str, tuple[list, list]]):
    """``(k, labels, y, y_test)`` for each labelling the published stages evaluate: every
    ``DatasetK_noisy`` and its ``TestsetK_noisy`` with the README labels (``readme``) and, where
    NOTES.md recovered the mission (``published.relabel``), the replay labels (``replay``)."""
    for k in params.published.datasets:
        trajs, segs = files[f"Dataset{k}_noisy"]
        tests, test_segs = files[f"Testset{k}_noisy"]
        for labels in ("readme", "replay"):
            if labels == "replay" and k not in params.published.relabel:
                continue
            relabel = labels == "replay"
            yield (k, labels, published_labels(k, trajs, segs, relabel),
                   published_labels(k, tests, test_segs, relabel))


def _limited(trajectories, segments, limit: int | None):
    """The first ``limit`` trajectories of each segment (all when ``limit`` is None), with the
    segments renumbered: a smoke run keeps every label."""
    if limit is None:
        return trajectories, list(segments)
    per = max(1, limit // len(segments))
    out, segs = [], []
    for a, b, label, name in segments:
        chunk = trajectories[a:min(b, a + per)]
        segs.append((len(out), len(out) + len(chunk), label, name))
        out.extend(chunk)
    return out, segs


def published_files(params: Params, root: str | Path = ".") -> dict[str, tuple[list, list]] | None:
    """Each configured published file (``Dataset{k}_noisy``, ``Testset{k}_noisy``) read once:
    ``{name: (trajectories, README segments)}``, cut to ``published_limit`` per segment at smoke
    scale; None when the data directory is absent."""
    data = Path(params.published.data)
    data = data if data.is_absolute() else Path(root) / data
    if not data.is_dir():
        return None
    return {name: _limited(trajlog.read(authors.log_path(data, name)),
                           authors.preset(f"ShoppingMall/{name}"), params.published_limit)
            for k in params.published.datasets for name in (f"Dataset{k}_noisy", f"Testset{k}_noisy")}


def published(params: Params, root: str | Path = ".", progress: bool = True,
              files: dict[str, tuple[list, list]] | None = None,
              family: str = "paper") -> dict[str, Any]:
    """The detector trained on each published DatasetK_noisy (held-out 10 %) and tested on
    TestsetK_noisy, with README labels (``readme``) and, where the mission is known, labels
    recomputed by replay (``replay``). ``{"available": False, ...}`` when the data is absent.
    ``files`` (from :func:`published_files`) saves reading them again. Where the replay gives a
    file and its test set the README's labels (Dataset2), the README's fit is reported for both
    (training is deterministic: a second fit would be the same); ``fit_of`` names the labels
    each row's model was trained on. ``family``: the paper's detector or the team detector. The
    fits run ``params.parallel.workers`` at a time on ``parallel.threads`` threads each
    (:func:`parallel.fit_many`: the same rows with any number of workers but for
    ``train_seconds``)."""
    from ..detect import detectors, train

    files = files if files is not None else published_files(params, root)
    if files is None:
        return {"available": False, "data": str(params.published.data), "rows": []}
    plan = []   # (k, labels, y, y_test, index of the plan row whose fit it reuses or None)
    first: dict[tuple, int] = {}   # (k, labels of the file and its test set) -> its plan row
    for k, labels, y, y_test in published_labelings(params, files):
        key = (k, tuple(y), tuple(y_test))
        plan.append((k, labels, y, y_test, first.get(key)))
        first.setdefault(key, len(plan) - 1)
    config = family_config(params, family)
    fit_train = params.parallel.side_by_side(params.train)   # parallel.threads per fit
    fitted = [i for i, (*_, same) in enumerate(plan) if same is None]
    results = dict(zip(fitted, fit_many(
        [FitTask(files[f"Dataset{plan[i][0]}_noisy"][0], plan[i][2], config, fit_train,
                 f"{family} Dataset{plan[i][0]} {plan[i][1]} ({n + 1}/{len(fitted)})")
         for n, i in enumerate(fitted)], params.parallel.workers, progress,
        backend=params.parallel.backend, scheduler=params.parallel.scheduler), strict=True))
    rows = []
    for i, (k, labels, y, y_test, same) in enumerate(plan):
        if same is not None:  # the replay agrees with the README: the fit would be the same
            rows.append({**rows[same], "labels": labels, "fit_of": rows[same]["labels"]})
            continue
        trajs, tests = files[f"Dataset{k}_noisy"][0], files[f"Testset{k}_noisy"][0]
        result = results[i]
        det = detectors.trained(result)
        held_idx = list(result.split.test)
        held = train.metrics([y[j] for j in held_idx], det.predict([trajs[j] for j in held_idx]),
                             result.threshold)
        p = det.predict(tests)
        rows.append({"dataset": f"Dataset{k}_noisy", "labels": labels, "n": len(y),
                     "spurious": int(sum(y)), "test_n": len(y_test),
                     "test_spurious": int(sum(y_test)),
                     "heldout": rounded(held),
                     "testset": rounded(train.metrics(y_test, p, result.threshold)),
                     "epochs": len(result.history), "train_seconds": round(result.seconds, 1),
                     "duplicates": result.split.duplicates,
                     "conflicts": result.split.conflicts, "fit_of": labels})
    return {"available": True, "data": str(params.published.data), "rows": rows,
            "limit": params.published_limit}


def replay_published(params: Params, root: str | Path = ".",
                     files: dict[str, tuple[list, list]] | None = None) -> list[dict[str, Any]]:
    """Replay each published file with a known mission under ``renew``: how many runs of each
    README segment the normal net accepts (NOTES.md's label-noise counts). ``files`` as for
    :func:`published`."""
    from ..data.replay import replay

    files = files if files is not None else published_files(params, root)
    if files is None:
        raise FileNotFoundError(f"published.data: no directory {params.published.data} "
                                f"(relative to {root})")
    env = load_env("shopping_mall")
    out = []
    for k in params.published.datasets:
        if k not in authors.MISSIONS:
            continue
        for kind in ("Dataset", "Testset"):
            name = f"{kind}{k}_noisy"
            trajs, segs = files[name]
            results = replay(env, authors.MISSIONS[k], trajs, semantics="renew")
            for a, b, label, seg in segs:
                out.append({"file": name, "segment": seg, "label": label, "runs": b - a,
                            "accepted": sum(r.accepted for r in results[a:b])})
    return out
