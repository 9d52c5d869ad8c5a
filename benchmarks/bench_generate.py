"""Benchmark: the dataset generator and its random policy (docs/design.md §4).

1. ``generate(case, n, seed)`` for the 7 cases on the ShoppingMall (4 robots), one process:
   trajectories/s, runs simulated per kept trajectory, mean steps per trajectory, steps/s. The
   setup (DFA construction, the configuration graph of the dead-end guidance, cached per
   environment object / semantics / capacities) is timed apart: a tiny ``generate(case, 2)``
   first, on the same ``Environment`` object, then the full one. Goal: >= 1,000 trajectories/s.
   A policy-diagnostics table follows (an instrumented pass, not timed): per net that generate
   builds, how many draws (k, subset, DFS) a step needs, the mean movers k, the redraw-exhausted
   enumerations, and how runs end.
2. The policy (``generate.simulate`` driven by ``SystemNet.sample``) against a naive policy on
   the same net, same GEF, same durations: per step list every enabled macro-transition
   (``SystemNet.enabled_steps``, full enumeration) and pick one uniformly. Steps/s and
   trajectories/s on ``--naive-runs`` runs per case (the naive side is slow) and ``--policy-runs``
   runs for the policy. Goal: >= 10x.
3. Scale: the forbidden_zone normal mission with N = 4, 8, 16 robots (the mall's YAML with
   ``team.robots = N`` and ``capacity.default = 16``): the net's setup and ``guidance``, and the
   time per step of ``sample`` + ``fire``, default net and unguided net, with the growth factor
   per doubling of N (goal: close to linear, i.e. ~2x per doubling at most, not exponential).
   The naive enumeration is timed once at the start state for N = 4 and 8; for N = 16 only the
   number of combinations it would enumerate, (1+d)^N - 1 with d the start's out-degree, is
   printed.

    python benchmarks/bench_generate.py [--n 2000] [--naive-runs 60] [--policy-runs 500]
                                        [--gen-repeat 1] [--repeat 3] [--scale-steps 4000]
                                        [--cases a,b]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager

import yaml
from _machine import cpu_model, print_totals, table

from nwnlib.core.env import Environment, from_dict, load, shipped_path
from nwnlib.core.nwn import SystemNet
from nwnlib.data.cases import CASES, Case
from nwnlib.data.generate import GeneratorParams, Run, generate, simulate

STATUSES = ("accepted", "deadlock", "max_steps")
MAX_STEPS = GeneratorParams().max_steps


def nominal(env: Environment):
    """The same duration function for both policies: the move's nominal seconds."""
    def duration(robot: int, a: str, b: str, rng: random.Random) -> float:
        return env.duration(a, b)
    return duration


def case_nets(env: Environment, case: Case) -> dict[str, SystemNet]:
    """The nets ``generate`` builds for ``case`` (default GeneratorParams)."""
    if case.kind == "low_level":
        ll = GeneratorParams().low_level
        starts = {r.start for r in env.robots}
        cap = {q: (ll.start_capacity if q in starts else ll.nominal_capacity) for q in env.places}
        crowd = {q: max(ll.crowding_capacity, cap[q]) for q in env.places}
        return {"normal": SystemNet(env, case.normal_formula, capacity=cap),
                "crowding": SystemNet(env, case.normal_formula, capacity=crowd)}
    return {"normal": SystemNet(env, case.normal_formula),
            "spurious": SystemNet(env, case.spurious_formula)}


@contextmanager
def counting(net: SystemNet) -> Iterator[Counter]:
    """Count the policy's draws (one ``_dfs`` per k / subset draw) and its fallback enumerations
    (``enabled_steps`` after ``max_redraws`` failed draws) on ``net``, by shadowing the two bound
    methods on the instance. Diagnostics only: never used in a timed pass."""
    c: Counter = Counter()
    dfs, enum = net._dfs, net.enabled_steps

    def _dfs(q, cur, movers, rng):
        c["draws"] += 1
        return dfs(q, cur, movers, rng)

    def _enum(*a, **k):
        c["fallbacks"] += 1
        return enum(*a, **k)

    net._dfs, net.enabled_steps = _dfs, _enum
    try:
        yield c
    finally:
        del net._dfs, net.enabled_steps


def naive_simulate(net: SystemNet, rng: random.Random, max_steps: int, duration) -> Run:
    """``generate.simulate`` with the policy replaced by: enumerate every enabled macro-transition
    (``enabled_steps``), pick one uniformly at random, shuffle its moves."""
    state = net.initial_state()
    if not net.coreachable(state):
        return Run("deadlock", (), (), state)
    steps, durs = [], []
    while len(steps) < max_steps:
        options = list(net.enabled_steps(state))
        if not options:
            return Run("deadlock", tuple(steps), tuple(durs), state)
        moves = list(rng.choice(options))
        rng.shuffle(moves)
        state, step = net.fire(state, moves, check=False)
        steps.append(step)
        durs.append(tuple(duration(m.robot, m.source, m.target, rng) for m in moves))
        if net.is_final(state):
            return Run("accepted", tuple(steps), tuple(durs), state)
    return Run("max_steps", tuple(steps), tuple(durs), state)


def run_many(sim, net: SystemNet, runs: int, seed: int, duration) -> tuple[float, list[Run]]:
    t0 = time.perf_counter()
    out = [sim(net, random.Random(seed * 1_000_003 + i), MAX_STEPS, duration) for i in range(runs)]
    return time.perf_counter() - t0, out


def best_of(repeat: int, fn):
    best, result = math.inf, None
    for _ in range(repeat):
        t, result = fn()
        best = min(best, t)
    return best, result


def ends(runs: list[Run]) -> str:
    c = Counter(r.status for r in runs)
    return "/".join(str(c[s]) for s in STATUSES)


# -- 1. generate() per case -------------------------------------------------------------------
def bench_generate(env: Environment, cases: list[Case], n: int, seed: int, repeat: int) -> None:
    print(f"## 1. generate(case, n={n}, seed={seed}), ShoppingMall, {env.n_robots} robots, one process")
    print()
    t0 = time.perf_counter()
    generate(cases[0].name, 2, seed)
    t1 = time.perf_counter()
    generate(cases[0].name, 2, seed)
    t2 = time.perf_counter()
    print(f"note: generate({cases[0].name!r}, 2) with env='shopping_mall' (a string, the default) "
          f"took {t1 - t0:.3f} s, then {t2 - t1:.3f} s again (the configuration graph of the "
          "dead-end guidance is cached by the environment's content). Below, one Environment "
          "object is passed to every call.")
    print()
    rows, total_traj, total_time = [], 0, 0.0
    for c in cases:
        t0 = time.perf_counter()
        generate(c, 2, seed, env=env)
        setup = time.perf_counter() - t0

        def full(c=c):
            t0 = time.perf_counter()
            d = generate(c, n, seed, env=env)
            return time.perf_counter() - t0, d

        t, d = best_of(repeat, full)
        counts = d.meta["counts"]
        simulated = sum(v for k, v in counts.items() if k.endswith(tuple(f"_{s}" for s in STATUSES)))
        wasted = sum(v for k, v in counts.items() if k.endswith(("_deadlock", "_max_steps")))
        steps = sum(len(tr) for tr in d.trajectories)
        total_traj += n
        total_time += t
        rows.append([c.name, f"{setup:.3f}", f"{t:.3f}", f"{n / t:,.0f}", f"{simulated / n:.2f}",
                     str(wasted), f"{steps / n:.1f}", f"{steps / t:,.0f}",
                     f"{'on' if d.meta['guidance']['normal'].startswith('on') else 'off'}"])
    table(["case", "setup s", "full s", "traj/s", "runs/traj", "deadlock+max_steps",
           "mean steps", "steps/s (kept)", "guidance"], rows)
    print(f"all {len(cases)} cases: {total_traj} trajectories in {total_time:.2f} s, "
          f"{total_traj / total_time:,.0f} trajectories/s (goal >= 1,000 per case)")
    print()


def bench_diagnostics(env: Environment, cases: list[Case], runs: int, seed: int) -> None:
    print(f"### policy diagnostics: {runs} runs of each net generate() builds (instrumented, untimed)")
    print()
    rows = []
    for c in cases:
        for role, net in case_nets(env, c).items():
            with counting(net) as cnt:
                _, out = run_many(simulate, net, runs, seed, nominal(env))
            steps = sum(len(r.steps) for r in out)
            movers = sum(len(s.moves) for r in out for s in r.steps)
            rows.append([c.name, role, ends(out), f"{steps / runs:.1f}", f"{cnt['draws'] / steps:.2f}",
                         f"{movers / steps:.2f}", str(cnt["fallbacks"])])
    table(["case", "net", "accepted/deadlock/max_steps", "steps/run", "draws/step", "movers k/step",
           "fallback enumerations"], rows)


# -- 2. policy vs naive enumeration ----------------------------------------------------------
def bench_naive(env: Environment, cases: list[Case], naive_runs: int, policy_runs: int, seed: int,
                repeat: int) -> None:
    print(f"## 2. policy (simulate + SystemNet.sample) vs naive (enabled_steps, uniform pick), "
          f"normal-mission net of each case, max_steps {MAX_STEPS}")
    print()
    rows, ratios = [], []
    for c in cases:
        net = case_nets(env, c)["normal"]
        dur = nominal(env)
        t_pol, pol = best_of(repeat, lambda net=net, dur=dur: run_many(simulate, net, policy_runs, seed, dur))
        t_nai, nai = run_many(naive_simulate, net, naive_runs, seed, dur)
        s_pol = sum(len(r.steps) for r in pol)
        s_nai = sum(len(r.steps) for r in nai)
        sps_pol, sps_nai = s_pol / t_pol, s_nai / t_nai
        tps_pol, tps_nai = policy_runs / t_pol, naive_runs / t_nai
        ratios.append(sps_pol / sps_nai)
        rows.append([c.name, f"{sps_pol:,.0f}", f"{sps_nai:,.0f}", f"{sps_pol / sps_nai:.0f}x",
                     f"{tps_pol:,.0f}", f"{tps_nai:,.1f}", f"{tps_pol / tps_nai:.0f}x",
                     f"{s_pol / policy_runs:.1f} / {s_nai / naive_runs:.1f}",
                     f"{ends(pol)} / {ends(nai)}"])
    table(["case", "policy steps/s", "naive steps/s", "ratio", "policy runs/s", "naive runs/s",
           "ratio", "steps/run pol / naive", "accepted/deadlock/max_steps pol / naive"], rows)
    print(f"{policy_runs} policy runs, {naive_runs} naive runs per case (same seeds for the first "
          f"{min(policy_runs, naive_runs)}). Steps/s ratio: min {min(ratios):.0f}x, geometric mean "
          f"{math.exp(sum(map(math.log, ratios)) / len(ratios)):.0f}x (goal >= 10x)")
    print()


# -- 3. scale in N ---------------------------------------------------------------------------
def mall_with(n_robots: int, capacity: int) -> Environment:
    data = yaml.safe_load(shipped_path("shopping_mall").read_text(encoding="utf-8"))
    data["team"]["robots"] = n_robots
    data["capacity"] = {"default": capacity}
    return from_dict(data, source=f"shopping_mall, {n_robots} robots, capacity {capacity}")


def time_steps(net: SystemNet, n_steps: int, seed: int) -> tuple[float, Counter]:
    """Seconds for ``n_steps`` steps of ``sample`` + ``fire`` (runs restarted at p_end, deadlock or
    max_steps), and counts: movers, runs, deadlocks."""
    rng = random.Random(seed)
    c: Counter = Counter()
    state, run_len = net.initial_state(), 0
    t0 = time.perf_counter()
    for _ in range(n_steps):
        moves = net.sample(state, rng)
        if moves is None:
            c["deadlocks"] += 1
            state, run_len = net.initial_state(), 0
            continue
        state, _ = net.fire(state, moves, check=False)
        c["movers"] += len(moves)
        run_len += 1
        if net.is_final(state) or run_len >= MAX_STEPS:
            c["accepted" if net.is_final(state) else "max_steps"] += 1
            state, run_len = net.initial_state(), 0
    return time.perf_counter() - t0, c


def bench_scale(sizes: list[int], n_steps: int, seed: int, repeat: int, capacity: int) -> None:
    mission = CASES["forbidden_zone"].normal_formula
    print(f"## 3. scale: forbidden_zone normal, mall with N robots (capacity.default {capacity}), "
          f"{n_steps} steps of sample + fire per net")
    print()
    rows, per_step, per_step_ung, guidance = [], {}, {}, {}
    naive_rows = []
    per_combo = None
    for n in sizes:
        env = mall_with(n, capacity)
        t0 = time.perf_counter()
        net = SystemNet(env, mission)
        setup = time.perf_counter() - t0
        guidance[n] = net.guidance
        ung = SystemNet(env, mission, guided=False)
        t, cnt = best_of(repeat, lambda net=net: time_steps(net, n_steps, seed))
        t_u, cnt_u = best_of(repeat, lambda ung=ung: time_steps(ung, n_steps, seed))
        with counting(net) as dc:
            time_steps(net, min(n_steps, 1000), seed)
        per_step[n], per_step_ung[n] = t / n_steps, t_u / n_steps
        rows.append([str(n), f"{setup:.2f}", "on" if net.guided else "off (trap avoidance)",
                     f"{1e6 * t / n_steps:.1f}", f"{1e6 * t_u / n_steps:.1f}",
                     f"{cnt['movers'] / n_steps:.2f}", f"{dc['draws'] / min(n_steps, 1000):.2f}",
                     str(dc["fallbacks"]),
                     f"{cnt['accepted']}/{cnt['deadlocks']}/{cnt['max_steps']}"])
        # naive: the combinations at the start state
        s0 = net.initial_state()
        d = len(net.nbrs[0][net.pidx[s0.places[0]]])
        combos = (1 + d) ** n - 1
        out_q = sum(len(g.cubes) for s, g, t2 in net.dfa.edges()
                    if s == s0.q and t2 not in net.dfa.traps)
        if n <= 8:
            t0 = time.perf_counter()
            enabled = sum(1 for _ in net.enabled_steps(s0))
            t_enum = time.perf_counter() - t0
            per_combo = t_enum / combos
            naive_rows.append([str(n), str(d), f"{combos:,}", f"{out_q * combos:,}", f"{enabled:,}",
                               f"{t_enum:.3f} s", f"{t_enum / per_step[n]:,.0f}x"])
        else:
            est = f"~{per_combo * combos / 3600:,.1f} h (est.)" if per_combo else "n/a"
            naive_rows.append([str(n), str(d), f"{combos:,}", f"{out_q * combos:,}", "not run",
                               est, "-"])
    table(["N", "net setup s", "guidance", "us/step (default net)", "us/step (unguided)",
           "movers k/step", "draws/step", "fallback enumerations",
           "runs accepted/deadlock/max_steps"], rows)
    for n in sizes:
        print(f"N={n} guidance: {guidance[n]}")
    print()
    growth = []
    for a, b in zip(sizes, sizes[1:], strict=False):
        f = (per_step[b] / per_step[a]) ** (1 / math.log2(b / a))
        fu = (per_step_ung[b] / per_step_ung[a]) ** (1 / math.log2(b / a))
        growth.append(f"N {a} -> {b}: {f:.2f}x (default net), {fu:.2f}x (unguided)")
    print("growth of the time per step per doubling of N (linear = 2.00x): " + "; ".join(growth))
    print()
    print("naive enumeration at the start state (all robots in the start place):")
    print()
    table(["N", "start out-degree d", "(1+d)^N - 1 robot-move combinations",
           "x |out(q0)| (docs/design.md §4 count)", "enabled", "enumeration time", "vs one policy step"],
          naive_rows)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="trajectories per case in section 1 (even)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gen-repeat", type=int, default=1, help="best of GEN_REPEAT in section 1")
    ap.add_argument("--repeat", type=int, default=3,
                    help="best of REPEAT for the policy runs of sections 2 and 3 (not the naive ones)")
    ap.add_argument("--diag-runs", type=int, default=300, help="runs per net for the diagnostics")
    ap.add_argument("--naive-runs", type=int, default=60, help="naive runs per case in section 2")
    ap.add_argument("--policy-runs", type=int, default=500, help="policy runs per case in section 2")
    ap.add_argument("--scale-steps", type=int, default=4000, help="steps per net in section 3")
    ap.add_argument("--scale-sizes", default="4,8,16", help="team sizes of section 3")
    ap.add_argument("--scale-capacity", type=int, default=16, help="capacity.default in section 3")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = ap.parse_args(argv)
    cases = [CASES[name] for name in args.cases.split(",")]
    sizes = [int(s) for s in args.scale_sizes.split(",")]
    if max(sizes) > args.scale_capacity:
        raise SystemExit("--scale-capacity must hold the whole team in the start place")
    t_all, c_all = time.perf_counter(), time.process_time()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.2f} at start")
    print()
    env = load("shopping_mall")
    bench_generate(env, cases, args.n, args.seed, args.gen_repeat)
    bench_diagnostics(env, cases, args.diag_runs, args.seed)
    bench_naive(env, cases, args.naive_runs, args.policy_runs, args.seed, args.repeat)
    bench_scale(sizes, args.scale_steps, args.seed, args.repeat, args.scale_capacity)
    print_totals(t_all, c_all)


if __name__ == "__main__":
    main()
