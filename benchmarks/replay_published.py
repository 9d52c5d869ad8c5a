"""Replay the authors' full ShoppingMall datasets against the missions recovered from their nets.

For Dataset1, 2, 3, 4, 6 and their ``_noisy`` versions, each labelled segment of
``data/authors/NOTES.md`` is replayed under the ``renew`` observation rule
(docs/design.md §4) against the mission that produced it: normal segments (including the slow/fast
ones) against the normal mission, spurious segments against the spurious mission (Dataset4:
variant A ``(y9 & y7)``, variant B ``y7`` in place of ``(y9 | y7)``). Printed per segment:
accepted/total, how many go on after the mission is first satisfied (accepted with
``strict_end=False`` but not with ``strict_end=True``), the mean length, and trajectories/s of
the replay. Per file: the spurious-segment trajectories whose observation trace (from the replay)
satisfies the NORMAL mission (``ltl.monitor``), beside the label noise NOTES.md reports.

    python benchmarks/replay_published.py [--data DIR] [--files Dataset1 Dataset3_noisy ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from nwnlib import ltl, trajlog
from nwnlib.core.env import load
from nwnlib.data.authors import MISSIONS as KNOWN
from nwnlib.data.authors import log_path
from nwnlib.data.replay import replay

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT / "data" / "authors" / "ShoppingMall"   # vendored (data/authors/README.md)

PHI = "G(!y7 & !y8 & !y9 & !y10)"
D4 = "F((y9 | y7) & F(y5 & y6)) & G !y3"
NORMAL = {f"Dataset{k}": f for k, f in KNOWN.items()}  # nwnlib.data.authors, NOTES.md
MISSIONS = {  # file: {mission name: formula}, NOTES.md "Missions behind the files"
    "Dataset1": {"normal": NORMAL["Dataset1"], "spurious": "F(y8 & F(y7 & F y5))"},
    "Dataset2": {"normal": NORMAL["Dataset2"],
                 "spurious": "F(y3 & F(y1 & F(y5 & F(y6 & F y2)))) & G(!y10 & !y9 & !y8 & !y7) "
                             "& G(y2 -> y6)"},
    "Dataset3": {"normal": NORMAL["Dataset3"], "spurious": "F y8 & F y7 & F y9 & F y10"},
    "Dataset4": {"normal": D4, "spurious A": D4.replace("(y9 | y7)", "(y9 & y7)"),
                 "spurious B": D4.replace("(y9 | y7)", "y7")},
    "Dataset6": {"normal": NORMAL["Dataset6"], "spurious": f"F(y4 & y5) & {PHI}"},
}
_SEG123 = [("normal", 0, 1000, "normal"), ("spurious", 1000, 1600, "spurious"),
           ("normal slow", 1600, 1750, "normal"), ("normal fast", 1750, 1900, "normal"),
           ("spurious fast", 1900, 1950, "spurious"), ("spurious slow", 1950, 2000, "spurious")]
SEGMENTS = {  # file: [(segment, start, end (exclusive), mission name)], NOTES.md index ranges
    "Dataset1": _SEG123, "Dataset2": _SEG123, "Dataset3": _SEG123,
    "Dataset4": [("normal", 0, 1000, "normal"), ("spurious A", 1000, 1500, "spurious A"),
                 ("spurious B", 1500, 2000, "spurious B")],
    "Dataset6": [("normal", 0, 1000, "normal"), ("spurious", 1000, 2000, "spurious")],
}
NOISE = {"Dataset1": (28, 700), "Dataset2": (0, 700), "Dataset3": (292, 700),  # NOTES.md
         "Dataset4": (1000, 1000), "Dataset6": (576, 1000)}


def replay_file(env, data: Path, stem: str) -> dict[str, int]:
    base = stem.removesuffix("_noisy")
    t0 = time.perf_counter()
    trajectories = trajlog.read(log_path(data, stem))
    t_read = time.perf_counter() - t0
    print(f"\n{stem}.txt: {len(trajectories)} trajectories (read in {t_read:.2f} s)")
    print(f"  {'segment':<14} {'range':>10} {'mission':<11} {'accepted':>10} {'go on':>6} "
          f"{'mean len':>8} {'traj/s':>8}")
    normal_dfa = ltl.to_dfa(MISSIONS[base]["normal"])
    totals = {"accepted": 0, "total": 0, "go_on": 0, "noise": 0, "spurious": 0}
    for segment, a, b, mission in SEGMENTS[base]:
        part = trajectories[a:b]
        t0 = time.perf_counter()
        lax = replay(env, MISSIONS[base][mission], part, semantics="renew")
        dt = time.perf_counter() - t0
        strict = replay(env, MISSIONS[base][mission], part, semantics="renew", strict_end=True)
        ok = sum(r.accepted for r in lax)
        go_on = sum(r.accepted and not s.accepted for r, s in zip(lax, strict, strict=True))
        mean = statistics.fmean(len(t) for t in part)
        print(f"  {segment:<14} {f'{a}-{b}':>10} {mission:<11} {f'{ok}/{len(part)}':>10} "
              f"{go_on:>6} {mean:>8.2f} {len(part) / dt:>8.0f}")
        totals["accepted"] += ok
        totals["total"] += len(part)
        totals["go_on"] += go_on
        if mission != "normal":
            totals["spurious"] += len(part)
            totals["noise"] += sum(ltl.monitor(normal_dfa, r.observations).satisfied
                                   for r in lax if r.observations)
            for r in lax:
                if not r.accepted:
                    print(f"    rejected {a + r.index}: step {r.first_illegal_step}: {r.reason}")
    n, m = NOISE[base]
    print(f"  spurious segments satisfying the normal mission: {totals['noise']}/"
          f"{totals['spurious']}   (NOTES.md: {n}/{m})")
    return totals


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA,
                        help=f"folder of the authors' ShoppingMall files (default {DEFAULT_DATA})")
    parser.add_argument("--files", nargs="*",
                        default=[f"{s}{n}" for s in SEGMENTS for n in ("", "_noisy")],
                        help="file stems to replay (default: Dataset1-4, 6 and the noisy versions)")
    args = parser.parse_args(argv)
    unknown = [s for s in args.files if s.removesuffix("_noisy") not in SEGMENTS]
    if unknown:
        parser.error(f"no missions known for {', '.join(unknown)} (known: {', '.join(SEGMENTS)})")
    missing = [s for s in args.files if not ((args.data / f"{s}.txt").is_file()
                                               or (args.data / f"{s}.txt.gz").is_file())]
    if missing:
        parser.error(f"not found in {args.data}: {', '.join(s + '.txt(.gz)' for s in missing)}")
    env = load("shopping_mall")
    print(f"replay under renew semantics, data: {args.data}, python {sys.version.split()[0]}")
    t0 = time.perf_counter()
    grand = {"accepted": 0, "total": 0, "go_on": 0}
    for stem in args.files:
        totals = replay_file(env, args.data, stem)
        for k in grand:
            grand[k] += totals[k]
    dt = time.perf_counter() - t0
    print(f"\nall: {grand['accepted']}/{grand['total']} accepted, {grand['go_on']} go on after the "
          f"first satisfaction ({grand['go_on'] / grand['total']:.1%}); {dt:.1f} s in all "
          f"(reading, replaying twice, monitoring)")
    return 0 if grand["accepted"] == grand["total"] else 1


if __name__ == "__main__":
    sys.exit(main())
