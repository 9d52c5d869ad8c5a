"""The mission learner (``nwn mine``'s :func:`nwnlib.ltl.learn.learn`) on eight missions of the
kinds a robotics user writes, on a map it was not built on (issue 26): the office floor
(``nwnlib/environments/office_floor.yaml``: a corridor p1-p4 labelled y4 y3 y6 y9 west to east,
rooms p5-p8 above it (y1 y2 y5 y10) and p9, p10 below (y7 y8), four robots starting in p1),
where the paper's cases are on the shopping mall.

The eight shapes, one mission each (:data:`MISSIONS`): a sequence ``F(a & F(b & F c))``, an
avoidance ``G(!a & !b)`` with a visit, a guard ``G(a -> b)`` with visits, a precedence ``!b U a``
(b not before a) with a visit of b, repeated visits ``F(a & F(!a & F a))``, alternative plans
``F(a & F b) | F(c & F d)``, a disjunctive atom ``F((a | b) & F c)`` and a response
``G(a -> F b)`` with a visit of a. Each mission's spurious mission is an "almost right" one (the
same places in another order or in any order, the visit without the constraint), so the
generator (:func:`nwnlib.data.generate.generate`: half normal-mission runs, half
spurious-mission runs that violate the normal mission, labelled by the exact monitor) gets both
labels.

Per mission: ``--train + --test`` generated runs (seed ``--seed``) split, seeded and stratified,
into ``--train`` runs to learn from and ``--test`` held-out ones (no run in both); observation
traces as ``nwn mine`` makes them (the dataset's semantics and team start); the learner with the
default :class:`~nwnlib.ltl.learn.LearnParams` (its own validation share; ``--budget`` its
search budget). Reported: the learned formula, its size, ``consistent``, the training errors,
the held-out F1 (label 1, spurious, the positive class) and its counts, the learner's own
``seconds`` and ``choice``, whether the formula's language is the normal mission's
(:func:`nwnlib.ltl.compare.equivalent`; "unknown" when the learned formula's DFA is too large to
build in the learner's time), and on ``--fresh`` fresh runs of both missions (dataset seed
``--seed + 1``, as :func:`nwnlib.data.mine.disagreements` draws them) the share where the
learned formula and the normal mission disagree (0: skipped). A mission whose generation or
learning raises is recorded as ``error: ...``.

    python benchmarks/bench_user_missions.py [--train 400] [--test 1000] [--seed 0]
                                             [--budget 10] [--fresh 10000] [--only NAME,...]

Prints one line per mission, then a Markdown table; the machine is named beside the seconds.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import cpu_model, print_totals, table  # noqa: E402

from nwnlib.core.env import Environment  # noqa: E402
from nwnlib.data.cases import Case  # noqa: E402
from nwnlib.data.generate import generate  # noqa: E402
from nwnlib.data.mine import environment_of, observation_traces  # noqa: E402
from nwnlib.ltl.compare import equivalent  # noqa: E402
from nwnlib.ltl.evaluate import satisfied  # noqa: E402
from nwnlib.ltl.learn import Confusion, Learned, LearnParams, confusion, learn  # noqa: E402

ENV = "office_floor"

#: The eight missions on the office floor (places: p1 y4 start, p2 y3, p3 y6, p4 y9 corridor;
#: p5 y1, p6 y2, p7 y5, p8 y10 north rooms; p9 y7, p10 y8 south rooms), with their shapes.
#: y1 (p5) is next to the start: the spurious missions are chosen so that most of their runs
#: do violate the normal one (a spurious mission that the random policy mostly completes in the
#: normal way makes the generator draw many runs to fill the label-1 half).
MISSIONS: dict[str, tuple[str, Case]] = {c.name: (shape, c) for shape, c in (
    ("sequence F(a & F(b & F c))",
     Case("sequence", "F(y10 & F(y1 & F y8))", "F y10 & F y1 & F y8",
          "visit the north-east room y10, then y1, then the south room y8 (spurious: any order)")),
    ("avoidance G(!a & !b) with a visit",
     Case("avoidance", "G(!y7 & !y8) & F y10", "F y10",
          "reach y10 never entering the south rooms y7, y8 (spurious: just reach y10)")),
    ("guard G(a -> b) with visits",
     Case("guard", "G(y10 -> y9) & F y10 & F y1", "F y10 & F y1",
          "visit y10 and y1; y10 only while another robot holds the corridor end y9 "
          "(spurious: the visits without the guard)")),
    ("precedence !b U a with a visit of b",
     Case("precedence", "(!y1 U y8) & F y1", "F y8 & F y1",
          "visit y1, but not before y8 (spurious: both, in any order)")),
    ("repeated visits F(a & F(!a & F a))",
     Case("repeated_visits", "F(y10 & F(!y10 & F y10))", "F(y10 & F y9)",
          "visit y10, leave it, visit it again (spurious: visit y10, come back to y9)")),
    ("alternative plans F(a & F b) | F(c & F d)",
     Case("alternatives", "F(y10 & F y1) | F(y8 & F y2)", "F(y1 & F y10) | F(y2 & F y8)",
          "y10 then y1, or y8 then y2 (spurious: either plan reversed)")),
    ("disjunctive atom F((a | b) & F c)",
     Case("disjunctive_atom", "F((y10 | y8) & F y1)", "F(y1 & F(y10 | y8))",
          "visit y10 or y8, then y1 (spurious: y1, then y10 or y8)")),
    ("response G(a -> F b) with a visit of a",
     Case("response", "G(y8 -> F y1) & F y8", "F y8 & F y1",
          "visit y8; every visit of y8 is followed by one of y1 (spurious: both, any order)")),
)}


@dataclass
class Result:
    """One mission's outcome; ``error`` set (and the rest None) when it raised."""

    mission: str
    shape: str
    normal: str
    learned: Learned | None = None
    test: Confusion | None = None
    same: str = ""              # "yes", "no" or "unknown"
    counterexample: str = ""
    fresh: tuple[int, int, int, int] | None = None   # runs, disagreements, normal rejected,
    #                                                   spurious accepted
    gen_seconds: float = 0.0
    error: str = ""


def split(labels: list[int], n_train: int, n_test: int, seed: int) -> tuple[list[int], list[int]]:
    """Seeded, stratified: half of ``n_train`` and half of ``n_test`` of each label, disjoint."""
    rng = np.random.default_rng(seed)
    y = np.asarray(labels)
    train, test = [], []
    for label in (0, 1):
        idx = np.flatnonzero(y == label)
        idx = idx[rng.permutation(len(idx))]
        if len(idx) < (n_train + n_test) // 2:
            raise ValueError(f"{len(idx)} runs of label {label}, fewer than "
                             f"{(n_train + n_test) // 2}")
        train += idx[:n_train // 2].tolist()
        test += idx[n_train // 2:(n_train + n_test) // 2].tolist()
    return sorted(train), sorted(test)


def traces_of(case: Case, n: int, seed: int, env: Environment | str):
    """``n`` generated runs of ``case`` on ``env``: their observation traces (as ``nwn mine``
    makes them: the dataset's semantics and team start) and labels."""
    d = generate(case, n, seed, env=env)
    e = environment_of(env, d.meta)
    traces = observation_traces(d.trajectories, e, d.meta["semantics"], d.meta.get("team_start"))
    return traces, [int(r["label"]) for r in d.labels]


def same_language(r: Learned, case: Case) -> tuple[str, str]:
    """("yes" | "no" | "unknown", a counterexample when "no"): unknown when the learner could
    not build the learned formula's DFA in its time (``dfa_states`` None)."""
    if r.dfa_states is None:
        return "unknown", ""
    eq = equivalent(r.formula, case.normal_formula)
    if eq.equal:
        return "yes", ""
    who = "learned" if eq.accepted_by == 0 else "normal mission"
    word = " ".join("{" + ",".join(sorted(w)) + "}" for w in eq.counterexample)
    return "no", f"{word} (accepted by the {who})"


def fresh_disagreements(r: Learned, case: Case, n: int, seed: int, env: Environment
                        ) -> tuple[int, int, int, int]:
    """What :func:`nwnlib.data.mine.disagreements` counts (``n`` fresh runs of both missions,
    dataset seed ``seed``), with the exact evaluator, so no DFA is built."""
    traces, _ = traces_of(case, n, seed, env)
    mine = satisfied(r.formula, traces)
    truth = satisfied(case.normal_formula, traces)
    return n, int((mine != truth).sum()), int((~mine & truth).sum()), int((mine & ~truth).sum())


def run_mission(name: str, args, env: Environment) -> Result:
    shape, case = MISSIONS[name]
    res = Result(name, shape, case.normal)
    try:
        t0 = time.perf_counter()
        traces, y = traces_of(case, args.train + args.test, args.seed, env)
        res.gen_seconds = time.perf_counter() - t0
        tr, te = split(y, args.train, args.test, args.seed)
        params = LearnParams() if args.budget is None else LearnParams(budget=args.budget)
        r = res.learned = learn([traces[i] for i in tr], [y[i] for i in tr], params)
        res.test = confusion(r.formula, [traces[i] for i in te], [y[i] for i in te])
        res.same, res.counterexample = same_language(r, case)
        if args.fresh:
            res.fresh = fresh_disagreements(r, case, args.fresh, args.seed + 1, env)
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        res.error = f"error: {type(exc).__name__}: {first}"[:200]
    return res


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def _fresh_cell(res: Result) -> str:
    if res.fresh is None:
        return "—"
    n, bad, rej, acc = res.fresh
    return f"{100 * bad / n:.2f}% ({rej} normal rejected, {acc} spurious accepted)"


def line(res: Result, machine: str) -> str:
    if res.error:
        return f"{res.mission}: {res.error}"
    r, t = res.learned, res.test
    fresh = "" if res.fresh is None else f"; fresh runs disagree {_fresh_cell(res)} of {res.fresh[0]}"
    cex = f" {res.counterexample}" if res.counterexample else ""
    notes = "; ".join(r.notes)
    return (f"{res.mission} [{res.shape}]: normal {res.normal}; learned {r.formula} (size {r.size}, "
            f"consistent {r.consistent}, {r.train.errors} training errors, choice {r.choice}, "
            f"{'complete' if r.complete else 'budget ended'}, {r.seconds:.2f} s on {machine}); "
            f"held-out F1 {t.f1:.4f} (tp {t.tp} fp {t.fp} fn {t.fn} tn {t.tn}); same language "
            f"{res.same}{cex}{fresh}; generation {res.gen_seconds:.1f} s; notes: {notes}")


def row(res: Result) -> list[str]:
    if res.error:
        return [res.mission, _md(res.shape), _md(res.normal), res.error] + ["—"] * 9
    r, t = res.learned, res.test
    return [res.mission, _md(res.shape), f"`{_md(res.normal)}`", f"`{_md(str(r.formula))}`",
            str(r.size), str(r.consistent), str(r.train.errors), f"{t.f1:.4f}",
            f"{t.tp} / {t.fp} / {t.fn} / {t.tn}", f"{r.seconds:.2f}", r.choice, res.same,
            _fresh_cell(res)]


def header(machine: str) -> list[str]:
    return ["mission", "shape", "normal mission", "learned formula", "size", "consistent",
            "training errors", "held-out F1", "tp / fp / fn / tn", f"learner s ({machine})",
            "choice", "same language", "fresh runs disagreeing"]


def main(argv: list[str] | None = None) -> int:
    a = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    a.add_argument("--train", type=int, default=400, help="runs to learn from (default 400)")
    a.add_argument("--test", type=int, default=1000, help="held-out runs (default 1000)")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--budget", type=float, default=None,
                   help=f"the learner's budget, seconds (default LearnParams': {LearnParams().budget:g})")
    a.add_argument("--fresh", type=int, default=10_000,
                   help="fresh runs to count disagreements on (default 10000; 0: skip)")
    a.add_argument("--only", default="", help="comma-separated mission names (default: all): "
                   + ",".join(MISSIONS))
    args = a.parse_args(argv)
    names = [x.strip() for x in args.only.split(",") if x.strip()] or list(MISSIONS)
    bad = [x for x in names if x not in MISSIONS]
    if bad:
        a.error(f"--only: unknown missions {','.join(bad)} (missions: {','.join(MISSIONS)})")
    if args.train < 2 or args.test < 2 or args.train % 2 or args.test % 2:
        a.error("--train and --test must be even and >= 2 (half of each label)")
    if args.fresh and (args.fresh < 2 or args.fresh % 2):
        a.error("--fresh must be 0 or an even number >= 2")
    if args.budget is not None and args.budget <= 0:
        a.error("--budget must be > 0")
    budget = LearnParams().budget if args.budget is None else args.budget
    machine = f"{cpu_model()}, {os.cpu_count()} cores"
    t_all, c_all = time.perf_counter(), time.process_time()
    env = environment_of(ENV, None)
    print(f"machine: {machine}; environment {ENV}; {args.train} runs to learn from, {args.test} "
          f"held out, seed {args.seed}; learner budget {budget:g} s (LearnParams defaults "
          f"otherwise); fresh runs {args.fresh or 'skipped'}", flush=True)
    results = []
    for name in names:
        res = run_mission(name, args, env)
        results.append(res)
        print(line(res, machine), flush=True)
    print(f"\nmachine: {machine}. Learner s: the learner's own seconds (r.seconds) on this "
          f"machine, budget {budget:g} s. Held-out F1 on {args.test} runs, label 1 (spurious) "
          "positive; same language: the learned formula against the normal mission (unknown: "
          f"its DFA too large to build); fresh runs: {args.fresh or 'skipped'}, seed "
          f"{args.seed + 1}.\n")
    table(header(machine), [row(r) for r in results])
    print_totals(t_all, c_all)
    return 0


if __name__ == "__main__":
    sys.exit(main())
