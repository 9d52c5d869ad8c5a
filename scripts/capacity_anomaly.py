"""Capacity anomalies on an unseen map, tried as a new user would: a log whose two halves differ
only in the places' capacities, both detectors trained through the command line.

Generates ``--n`` normal runs of ``--case``'s normal mission on ``--env`` (default the office
floor, a map the pipeline's detectors never saw) twice: once with every place's capacity 1
(start places: the robots starting there), once with capacity ``--crowded`` (4). The first half
is labelled normal, the second spurious; nothing else differs. Then ``nwn train --config paper``
and ``nwn train --config team`` on that dataset directory, and their held-out test metrics. The
ceiling: a crowded run in which no place ever holds more robots than a capacity-1 run allows
(outside the start) cannot be told apart; its share is printed.

    python scripts/capacity_anomaly.py [--env office_floor] [--case sequentiality] [--n 1000]
        [--crowded 4] [--seed 0] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections import Counter
from dataclasses import replace
from pathlib import Path

from nwnlib.core.env import load
from nwnlib.data.cases import get
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import write_dataset


def with_capacity(env, capacity: int):
    """``env`` with every place's capacity ``capacity`` (start places at least their robots)."""
    at_start = Counter(r.start for r in env.robots)
    caps = {p: max(capacity, at_start.get(p, 0)) for p in env.places}
    return replace(env, name=f"{env.name}_capacity_{capacity}", capacities=caps)


def normal_runs(case, env, n: int, seed: int) -> list:
    """``n`` runs of the case's normal mission on ``env`` (the normal rows of generated data)."""
    d = generate(case, 4 * n, seed, env=env)   # half of them runs of the normal mission
    out = [t for t, r in zip(d.trajectories, d.labels, strict=True) if r["variant"] == "normal"]
    if len(out) < n:
        raise RuntimeError(f"{env.name}: only {len(out)} normal runs of {case.name} in {4 * n}")
    return out[:n]


def crowded(traj, env) -> bool:
    """Whether some place holds more than one robot after some step (outside the start)."""
    places = {r.id: r.start for r in env.robots}
    starts = set(places.values())
    for step in traj:
        for a in step:
            places[a.robot] = f"p{a.p_end}"
        occ = Counter(places.values())
        if any(k > 1 and p not in starts for p, k in occ.items()):
            return True
    return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="office_floor")
    ap.add_argument("--case", default="sequentiality", help="whose normal mission the robots run")
    ap.add_argument("--n", type=int, default=1000, help="runs per half")
    ap.add_argument("--crowded", type=int, default=4, help="the second half's capacity")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="working directory (default: a temporary one)")
    a = ap.parse_args(argv)
    base, case = load(a.env), get(a.case)
    work = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="nwn-capacity-"))
    tight, loose = with_capacity(base, 1), with_capacity(base, a.crowded)
    first = normal_runs(case, tight, a.n, a.seed)
    second = normal_runs(case, loose, a.n, a.seed + 1)
    runs = first + second
    rows = [{"index": i, "label": int(i >= a.n), "capacity": 1 if i < a.n else a.crowded}
            for i in range(len(runs))]
    data = work / "data"
    write_dataset(data, runs, rows, {"environment": base.name, "case": case.name,
                                     "note": f"halves: capacity 1 / {a.crowded}, same mission"})
    share = sum(crowded(t, base) for t in second) / len(second)
    result = {"env": base.name, "mission": case.normal, "runs_per_half": a.n,
              "crowded_runs_with_a_shared_place": round(share, 4)}
    for config in ("paper", "team"):
        model = work / f"{config}.pt"
        out = subprocess.run([sys.executable, "-m", "nwnlib.cli", "train", "--data", str(data),
                              "--config", config, "--seed", str(a.seed), "--quiet", "--out",
                              str(model)], capture_output=True, text=True, check=True)
        test = json.loads(out.stdout)["test"]
        result[config] = {k: round(test[k], 4) for k in ("f1", "accuracy", "roc_auc")} | {
            "n": test["n"], "seconds": json.loads(out.stdout)["seconds"]}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
