"""Benchmark: LTLf missions -> minimal DFA, and the exact monitor's throughput (docs/design.md §3).

1. DFA construction for the 12 formulas of the paper's seven cases (docs/design.md §3): total seconds
   of ``nwnlib.ltl.to_dfa`` over all 12, its cache cleared first, best of ``--repeat``; a Markdown
   table of the state counts.
2. Monitor throughput on ``--traces`` random traces of length ``--length`` over y1..y10 (each
   proposition true with probability ``--p``, seeded): observations/s of ``monitor_batch`` (letter
   encoding included; its two parts also timed apart), against ``holds`` per trace (timed on
   ``--holds-sample`` traces and scaled) and against ``monitor`` per trace, all in the same run.
   Goals: >= 1e6 observations/s and >= 100x ``holds``. The verdicts are checked to agree.

    python benchmarks/bench_ltl.py [--repeat 5] [--traces 10000] [--length 30] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from _machine import cpu_model

from nwnlib import ltl
from nwnlib.ltl import automaton

CASES = [  # (case, kind, formula): docs/design.md §3
    ("forbidden_zone", "normal", "F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)"),
    ("forbidden_zone", "spurious", "F(y8 & F(y7 & F y5))"),
    ("sequentiality", "normal", "F(y1 & F(y2 & F(y3 & F(y4 & F y5))))"),
    ("sequentiality", "spurious", "F(y1 & F(y4 & F(y3 & F(y2 & F y5))))"),
    ("mutual_exclusion", "normal", "((F y1 & F y2 & G(!y3 & !y4)) | (F y3 & F y4 & G(!y1 & !y2))) & F y5"),
    ("mutual_exclusion", "spurious", "(F y1 | F y3) & (F y2 | F y4) & F y5"),
    ("conditional_access", "normal", "F(y1 & F(y2 & F(y6 & F(y7 & F y8)))) & G((y6 | y7) -> (y1 & y2))"),
    ("conditional_access", "spurious", "F y1 & F y2 & F y6 & F y7 & F y8"),
    ("simultaneity", "normal", "F(y3 & y4 & y5) & F y6"),
    ("simultaneity", "spurious", "F y3 & F y4 & F y5 & F y6"),
    ("recurrency", "normal", "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F y3))))))))"),
    ("recurrency", "spurious", "F(y1 & F(y2 & F(y3 & F(y1 & F(y2 & F(y3 & F(y3 & F(y2 & F y1))))))))"),
]
MONITORED = [("running mission", "F(y1 & F(y2 & F y3))"), ("forbidden_zone normal", CASES[0][2])]
PROPS = tuple(f"y{i}" for i in range(1, 11))


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def build_all(formulas: list[ltl.Formula]) -> list[ltl.DFA]:
    automaton._to_dfa.cache_clear()
    return [ltl.to_dfa(f) for f in formulas]


def random_traces(n: int, length: int, p: float, seed: int) -> list[list[frozenset[str]]]:
    bits = np.random.default_rng(seed).random((n, length, len(PROPS))) < p  # (n, L, 10)
    return [[frozenset(PROPS[i] for i in np.flatnonzero(step)) for step in trace] for trace in bits]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--traces", type=int, default=10_000)
    ap.add_argument("--length", type=int, default=30)
    ap.add_argument("--p", type=float, default=0.2, help="probability of each proposition per step")
    ap.add_argument("--holds-sample", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"machine: {cpu_model()}, {cores} cores, python {platform.python_version()}, "
          f"numpy {np.__version__}")

    # 1. DFA construction
    formulas = [ltl.parse(text) for _, _, text in CASES]
    t_build, dfas = best_of(lambda: build_all(formulas), args.repeat)
    print(f"\n## 1. DFA construction: {len(formulas)} formulas of docs/design.md §3")
    print(f"total {t_build:.4f} s (cache cleared, best of {args.repeat}), "
          f"{1e3 * t_build / len(formulas):.2f} ms per formula\n")
    print("| case | kind | formula | states | props |")
    print("|---|---|---|---|---|")
    for (case, kind, text), d in zip(CASES, dfas, strict=True):
        print(f"| {case} | {kind} | `{text.replace('|', chr(92) + '|')}` | {d.n_states} | {len(d.props)} |")

    # 2. Monitor throughput
    traces = random_traces(args.traces, args.length, args.p, args.seed)
    n_obs = args.traces * args.length
    sample = traces[:args.holds_sample]
    print(f"\n## 2. Monitor: {args.traces} random traces x {args.length} steps over y1..y10 "
          f"(p = {args.p}, seed {args.seed}), {n_obs:,} observations")
    ok = True
    for name, text in MONITORED:
        f, dfa = ltl.parse(text), ltl.to_dfa(text)
        t_batch, batch = best_of(lambda dfa=dfa: ltl.monitor_batch(dfa, traces), args.repeat)
        t_enc, (codes, lengths) = best_of(lambda dfa=dfa: ltl.encode_traces(dfa, traces), args.repeat)
        t_walk, coded = best_of(lambda dfa=dfa, c=codes, n=lengths: ltl.monitor_codes(dfa, c, n),
                                args.repeat)
        accepting = coded.satisfied
        t_mon, singles = best_of(lambda dfa=dfa: [ltl.monitor(dfa, t) for t in traces], args.repeat)
        t_holds, oracle = best_of(lambda f=f: [ltl.holds(f, t) for t in sample], args.repeat)
        t_holds_all = t_holds * len(traces) / len(sample)  # scaled to all traces
        assert [v.satisfied for v in singles] == batch.satisfied.tolist(), "monitor != monitor_batch"
        assert [batch[i] for i in range(len(traces))] == singles, "decided_at differs"
        assert accepting.tolist() == batch.satisfied.tolist(), "monitor_codes != monitor_batch"
        assert oracle == batch.satisfied[:len(sample)].tolist(), "holds != monitor_batch"
        rate = n_obs / t_batch
        vs_holds, vs_mon = t_holds_all / t_batch, t_mon / t_batch
        decided = batch.decided_at >= 0
        ok &= rate >= 1e6 and vs_holds >= 100
        print(f"\n### {name}: `{text}` ({dfa.n_states} states, {len(dfa.props)} props)")
        print(f"satisfied {int(batch.satisfied.sum())}/{len(traces)}, decided before the end "
              f"{int(decided.sum())} (mean index {batch.decided_at[decided].mean():.1f})")
        print(f"monitor_batch:     {t_batch:.4f} s, {rate:,.0f} observations/s "
              f"[goal >= 1e6: {'met' if rate >= 1e6 else 'NOT met'}]")
        print(f"  its parts: encode_traces (sets -> letter codes) {t_enc:.4f} s; monitor_codes "
              f"(the table walk on coded traces) {t_walk:.4f} s = {n_obs / t_walk:,.0f} "
              f"observations/s, {t_holds_all / t_walk:,.0f}x holds")
        print(f"monitor per trace: {t_mon:.4f} s, {n_obs / t_mon:,.0f} observations/s "
              f"-> batch {vs_mon:.1f}x")
        print(f"holds per trace:   {t_holds:.4f} s on {len(sample)} traces, scaled {t_holds_all:.2f} s, "
              f"{n_obs / t_holds_all:,.0f} observations/s -> batch {vs_holds:,.0f}x "
              f"[goal >= 100x: {'met' if vs_holds >= 100 else 'NOT met'}]")
    print(f"\nall goals {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
