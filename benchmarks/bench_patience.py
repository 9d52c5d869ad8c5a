"""Benchmark: the epochs early stopping spends after the best one, and what a shorter patience
would save and change (issue 20, "fewer wasted epochs"), from the committed training curves.

Training is deterministic and early stopping only reads the validation losses so far, so the
model of epoch k is the same whatever the patience: with patience p a fit stops at the first
epoch that is p epochs past its best so far, and keeps that best. From each committed curve
(``figures/curves_<case>.csv``, ``figures/curves_team_<case>.csv`` and the ablations'
``history`` in ``figures/metrics/ablation_*.json``) this script replays the rule of
``train._optimise`` (an improvement is a validation loss below the best by more than
``min_delta``) for patience 1..P and prints, per fit, the epochs it would run and whether the
kept epoch is the committed one (then every number of that fit stays as it is; otherwise the
fit's results would move and only a rerun tells how). The replay with the configured patience
must give the committed epochs and best epoch: the script checks it before anything else.
Seconds are the committed ``train_seconds`` spread evenly over the epochs run (the validation
pass and set-up included), on the machine that ran the stage.

    python benchmarks/bench_patience.py [--figures figures] [--max-patience 5]
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from _machine import table

from nwnlib.detect import families
from nwnlib.experiments import pipeline
from nwnlib.experiments.config import load_params

ROOT = Path(__file__).resolve().parents[1]


def replay(val_losses: list[float], patience: int, min_delta: float, cap: int) -> tuple[int, int]:
    """(epochs run, kept epoch) of ``train._optimise``'s early stopping on these losses."""
    best, since, kept = float("inf"), 0, 0
    for epoch, loss in enumerate(val_losses[:cap], 1):
        if kept == 0 or loss < best - min_delta:
            best, since, kept = loss, 0, epoch
        else:
            since += 1
            if since >= patience:
                return epoch, kept
    return min(len(val_losses), cap), kept


def fits(figures: Path, params) -> list[dict]:
    """Every committed fit with its curve: name, validation losses, configured patience and
    cap, committed epochs, best epoch and seconds."""
    out = []
    tc = params.train
    runs = []   # (family, its output stem per case, the fit's patience and epoch cap)
    for name, fam in families.FAMILIES.items():   # a family trains with its own settings
        fit_tc = fam.recipe.train_config(pipeline.family_config(params, name), tc)
        runs.append((name, fam.case_stem, fit_tc.patience, fit_tc.epochs))
    for case in params.cases.names:
        for family, case_stem, patience, cap in runs:
            stem = case_stem(case)
            with (figures / f"curves_{stem}.csv").open() as f:
                losses = [float(r["val_loss"]) for r in csv.DictReader(f)]
            m = json.loads((figures / "metrics" / f"train_{stem}.json").read_text())
            out.append({"fit": f"train {family} {case}", "losses": losses, "patience": patience,
                        "cap": cap, "epochs": m["epochs"], "best": m["best_epoch"],
                        "seconds": m["train_seconds"]})
    for path in sorted((figures / "metrics").glob("ablation_*.json")):
        m = json.loads(path.read_text())
        if "history" not in m:
            continue
        cap = params.ablation.epochs if m.get("ablation") else tc.epochs
        out.append({"fit": f"ablation {m['run']}", "losses": [h["val_loss"] for h in m["history"]],
                    "patience": tc.patience, "cap": min(cap, tc.epochs), "epochs": m["epochs"],
                    "best": m["best_epoch"], "seconds": m["train_seconds"]})
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figures", default=str(ROOT / "figures"))
    ap.add_argument("--max-patience", type=int, default=5)
    args = ap.parse_args(argv)
    params = load_params(ROOT / "params.yaml")
    min_delta = params.train.min_delta
    rows, totals = [], {p: [0.0, 0] for p in range(1, args.max_patience + 1)}
    all_seconds = 0.0
    for f in fits(Path(args.figures), params):
        got = replay(f["losses"], f["patience"], min_delta, f["cap"])
        if got != (f["epochs"], f["best"]):
            raise SystemExit(f"{f['fit']}: the replay of patience {f['patience']} gives {got}, the "
                             f"committed run ({f['epochs']}, {f['best']}): not the rule of train.py")
        per_epoch = f["seconds"] / f["epochs"]
        all_seconds += f["seconds"]
        row = [f["fit"], f"{f['epochs']} ({f['best']})", f"{f['seconds']:.0f}"]
        for p in totals:
            run, kept = replay(f["losses"], p, min_delta, f["cap"])
            run = max(run, f["epochs"]) if p >= f["patience"] else run   # longer: not in the curve
            same = kept == f["best"]
            totals[p][0] += run * per_epoch if p < f["patience"] else f["seconds"]
            totals[p][1] += 0 if same else 1
            row.append(f"{run}{'' if same else ' *'}" if p < f["patience"] else "-")
        rows.append(row)
    table(["fit", "epochs (best)", "seconds", *(f"patience {p}" for p in totals)], rows)
    print()
    print("* the kept epoch differs from the committed one: that fit's results would move.")
    print(f"{len(rows)} fits, {all_seconds / 60:.1f} min of training committed; with patience p "
          "(where shorter than the configured one):")
    for p, (sec, changed) in totals.items():
        print(f"  patience {p}: {sec / 60:.1f} min ({100 * (1 - sec / all_seconds):.0f} % saved), "
              f"{changed} of {len(rows)} fits keep another epoch")


if __name__ == "__main__":
    main()
