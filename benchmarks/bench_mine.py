"""The mission learner beside two published learners on the same traces (issue "Learn the
mission"): our ``nwnlib.ltl.learn``, Scarlet (``scarlet-ltl`` 0.0.4: directed LTL + Boolean set
cover, Raha et al. TACAS 2022) and AALpy's RPNI (passive DFA learning, label sets as letters).

Samples: the paper's six mission cases on the mall (observation traces under ``post``,
``--fit`` runs to learn from, half of each label, and a disjoint test set), and three standard
LTLf-learning benchmark families on random traces (``--props`` propositions, each true with
probability 0.3 at each position, lengths 6-14): *subset* ``F a & F b & F c``, *subword*
``F(a & X F(b & X F c))`` and *ordered sequence* ``a U (b U c)`` (the families of the
SynthesisLab LTLf learning benchmarks, generated here by rejection sampling and labelled by our
monitor). Each learner gets ``--limit`` seconds per sample (ours as its budget, Scarlet as its
timeout, after which its best formula so far counts); F1 on the test traces, label 1 (the
formula violated, or the DFA rejecting) the positive class. Ours runs with every pattern family
switched on (``strict`` ``X F`` links and ``until`` phases, off by default in ``params.yaml``),
the same options on every sample.

    python benchmarks/bench_mine.py [--fit 400] [--test 400] [--limit 60] [--only NAME,...]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import random
import re
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_model, print_totals, table

from nwnlib import ltl
from nwnlib.core.env import load as load_env
from nwnlib.data.cases import CASES
from nwnlib.data.generate import generate
from nwnlib.data.mine import observation_traces
from nwnlib.ltl.learn import Confusion, confusion, learn

FAMILIES = {"subset": "F a & F b & F c", "subword": "F(a & X F(b & X F c))",
            "ordered_sequence": "a U (b U c)"}


def mall_sample(case: str, n_fit: int, n_test: int, seed: int):
    d = generate(case, n_fit + n_test, seed=seed)
    traces = observation_traces(d.trajectories, load_env("shopping_mall"), "post",
                                d.meta["team_start"])
    y = [r["label"] for r in d.labels]
    idx = list(range(len(y)))
    random.Random(seed).shuffle(idx)
    fit = sorted(idx[:n_fit])
    test = sorted(idx[n_fit:])
    return ([traces[i] for i in fit], [y[i] for i in fit], [traces[i] for i in test],
            [y[i] for i in test], CASES[case].normal)


def family_sample(name: str, n_fit: int, n_test: int, n_props: int, seed: int):
    rng = random.Random(f"{name}/{seed}")
    props = ("a", "b", "c", *(f"p{i}" for i in range(n_props - 3)))
    mission = FAMILIES[name]
    pos, neg = [], []
    half = (n_fit + n_test) // 2
    while len(pos) < half or len(neg) < half:
        t = [frozenset(p for p in props if rng.random() < 0.3) for _ in range(rng.randint(6, 14))]
        (pos if ltl.monitor(mission, t).satisfied else neg).append(t)
    pos, neg = pos[:half], neg[:half]
    k = n_fit // 2
    return (pos[:k] + neg[:k], [0] * k + [1] * k, pos[k:] + neg[k:],
            [0] * (half - k) + [1] * (half - k), mission)


# -- the learners ----------------------------------------------------------------------------
def run_ours(fit, y, limit: float):
    """Our learner with every pattern family (strict ``X F`` links and ``U`` phases too), the
    same options on every sample."""
    t0 = time.perf_counter()
    r = learn(fit, y, budget=limit, strict=True, until=True)
    return r.formula, time.perf_counter() - t0, "" if r.complete else "budget"


def run_scarlet(fit, y, limit: float):
    """Scarlet on a trace file of its format (positives: the normal runs); its anytime CSV."""
    from Scarlet.ltllearner import LTLlearner

    props = sorted(set().union(*(set().union(*t) for t in fit)))
    letters = [chr(ord("p") + i) for i in range(len(props))]
    if len(props) > 10:
        return None, 0.0, f"{len(props)} propositions: Scarlet names at most 10 (p..y)"
    lines = []
    for label in (0, 1):
        for t, v in zip(fit, y, strict=True):
            if v == label:
                lines.append(";".join(",".join("1" if p in w else "0" for p in props) for w in t))
        lines.append("---")
    lines.append("F,G,X,&,|,!")
    with tempfile.TemporaryDirectory() as d:
        trace_file, out = Path(d, "sample.trace"), Path(d, "result.csv")
        trace_file.write_text("\n".join(lines) + "\n")
        t0 = time.perf_counter()
        LTLlearner(input_file=str(trace_file), timeout=int(limit), verbosity=0,
                   csvname=str(out)).learn()
        seconds = time.perf_counter() - t0
        rows = list(csv.reader(out.open())) if out.exists() else []
    found = [r for r in rows[1:] if len(r) >= 3]
    if not found:
        return None, seconds, "no formula"
    text = found[-1][2]
    done = len(found[-1]) > 3 and found[-1][3] == "1"
    for letter, p in zip(letters, props, strict=True):
        text = re.sub(rf"\b{letter}\b", f"__{p}", text)
    return ltl.parse(text.replace("__", "")), seconds, "" if done else "timeout: best so far"


def run_rpni(fit, y, limit: float):
    """AALpy RPNI (generalised state merging) over letters = label sets; a DFA accepting the
    normal runs. Unseen letters lead to rejection."""
    from aalpy.learning_algs import run_RPNI

    def word(t):
        return tuple(",".join(sorted(w)) for w in t)

    data = [(word(t), v == 0) for t, v in zip(fit, y, strict=True)]
    t0 = time.perf_counter()
    model = run_RPNI(data, automaton_type="dfa", input_completeness="sink_state", print_info=False)
    seconds = time.perf_counter() - t0
    if model is None:
        return None, seconds, "contradictory data"

    def accepts(t) -> bool:
        model.reset_to_initial()
        out = False
        try:
            for letter in word(t):
                out = model.step(letter)
        except (KeyError, AttributeError):
            return False
        return bool(out)

    return accepts, seconds, ""


def score(model, test, y) -> Confusion | None:
    if model is None:
        return None
    if callable(model):
        flagged = [not model(t) for t in test]
    else:
        return confusion(model, test, y)
    tp = sum(f and v == 1 for f, v in zip(flagged, y, strict=True))
    fp = sum(f and v == 0 for f, v in zip(flagged, y, strict=True))
    fn = sum((not f) and v == 1 for f, v in zip(flagged, y, strict=True))
    return Confusion(tp, fp, fn, len(y) - tp - fp - fn)


def _fmt(row: dict, key: str) -> str:
    v = row[key]
    if v is None:
        return "— (" + row["note"] + ")"
    return f"{v:.3f}" if key == "f1" else f"{v:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fit", type=int, default=400, help="runs to learn from (half each label)")
    ap.add_argument("--test", type=int, default=400)
    ap.add_argument("--limit", type=float, default=60.0, help="seconds per learner and sample")
    ap.add_argument("--props", type=int, default=5, help="propositions of the family samples")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", help="comma-separated sample names")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    names = [c for c in CASES if CASES[c].kind == "mission"] + list(FAMILIES)
    if a.only:
        names = [n for n in names if n in a.only.split(",")]
    t_all, c_all = time.perf_counter(), time.process_time()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; Python {sys.version.split()[0]}")
    print(f"fit {a.fit} runs, test {a.test}, limit {a.limit:g} s per learner and sample")
    print(f"{'sample':20s} {'learner':8s} {'F1':>6s} {'s':>8s}  note / formula")
    rows = []
    for name in names:
        if name in FAMILIES:
            fit, y, test, yt, truth = family_sample(name, a.fit, a.test, a.props, a.seed)
        else:
            fit, y, test, yt, truth = mall_sample(name, a.fit, a.test, a.seed)
        for learner, run in (("ours", run_ours), ("scarlet", run_scarlet), ("rpni", run_rpni)):
            model, seconds, note = run(fit, y, a.limit)
            c = score(model, test, yt)
            shown = str(model) if isinstance(model, ltl.Formula) else "(a DFA)" if model else ""
            rows.append({"sample": name, "learner": learner,
                         "f1": None if c is None else round(c.f1, 4),
                         "accuracy": None if c is None else round(c.accuracy, 4),
                         "seconds": round(seconds, 2),
                         "note": note, "formula": shown if learner != "rpni" else "",
                         "truth": truth, "limit_s": a.limit, "fit": len(fit), "test": len(test)})
            f1 = "—" if c is None else f"{c.f1:.3f}"
            print(f"{name:20s} {learner:8s} {f1:>6s} {seconds:8.2f}  {note or shown[:70]}",
                  flush=True)
    print()
    table(["sample", "ours F1", "ours s", "Scarlet F1", "Scarlet s", "RPNI F1", "RPNI s"],
          [[n] + [_fmt(r, k) for lr in ("ours", "scarlet", "rpni")
                  for r in rows if r["sample"] == n and r["learner"] == lr for k in ("f1", "seconds")]
           for n in names])
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")
    print_totals(t_all, c_all)
    return 0


if __name__ == "__main__":
    sys.exit(main())
