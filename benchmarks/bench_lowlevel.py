"""Benchmark: the low-level simulator (VMAS + RRT* + potential fields, docs/design.md §8), ShoppingMall.

1. Env-steps/s of the mall with 4 agents (``MallScenario`` through ``vmas.make_env``) at
   num_envs = 1, 32, 256 (``--envs``): (a) raw VMAS stepping with constant actions, (b) VMAS plus
   the potential-field ``Controller.force`` (the per-step work of ``Simulator.run``: stack
   positions/velocities, force, step), (c) ``Simulator.run`` itself on duration-table batches
   (``make_env``, waypoint logic and the early stop included). Best of ``--repeat``. Reference on a
   2-core machine: ~350-570 steps/s at 1 env, ~40k-130k env-steps/s at 256.
2. Wall time of the full nominal duration table, 30 directed moves x 32 repeats
   (``duration_table(env, SimulationParams(), seed=0)``, traffic 3; goal < 2 min on 2 cores), its
   failures, and the RRT* planning time of the 30 paths (a fresh ``Planner``, timed apart).
3. Vectorised batch vs one env at a time: the same starts and routes as ``duration_table`` (its
   construction is replicated here, same rng) for ``--loop-moves`` moves x ``--loop-repeats``
   repeats, run as one ``Simulator.run`` batch and as a loop of num_envs=1 ``Simulator.run``
   calls; the speed-up, the per-env loop time extrapolated to the full table, and whether both
   give the same arrival times.
4. Measured nominal durations (mean ± std per directed move, table of 2.) beside the authors'
   hand-set ones (``env.duration``) and the RRT* path length; Pearson and Spearman correlations.
5. Slow and fast profile tables (``--profile-repeats`` 8) against the nominal one: per move and
   mean ratios, against the 32-repeat table of 2. and against a nominal table with the same
   repeats and seed (same starts, routes and traffic: a paired comparison).

    python benchmarks/bench_lowlevel.py [--envs 1,32,256] [--steps 300] [--repeat 3]
                                        [--loop-moves 30] [--loop-repeats 4] [--profile-repeats 8]
                                        [--skip 1,3,5] [--repeats 32] [--planner-iterations 1500]

``--repeats`` and ``--planner-iterations`` shrink the simulator's own parameters (a toy run, the
tests: 1 and 800); the defaults are ``SimulationParams``', the figures' sizes.

OMPL prints nanobind "leaked" warnings at exit: harmless.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import time
from contextlib import contextmanager

import numpy as np
import torch
from _machine import cpu_model, print_totals, table

from nwnlib.core.env import Environment, load
from nwnlib.lowlevel import SimulationParams, Simulator, duration_table, profile
from nwnlib.lowlevel.planner import Planner, path_length
from nwnlib.lowlevel.simulate import table_batch
from nwnlib.lowlevel.world import Controller, MallScenario

N_AGENTS = 4


class Clock:
    """Wall and process-CPU seconds of a ``with clock.measure():`` block."""

    wall = cpu = 0.0

    @contextmanager
    def measure(self):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            yield self
        finally:
            self.wall, self.cpu = time.perf_counter() - t0, time.process_time() - c0

    def ratio(self) -> str:
        return f"cpu/wall {self.cpu / self.wall:.2f}" if self.wall > 0 else "cpu/wall n/a"


def pearson(x, y) -> float:
    return float(np.corrcoef(np.asarray(x, float), np.asarray(y, float))[0, 1])


def ranks(x) -> np.ndarray:
    """Ranks with ties averaged (for Spearman's rho)."""
    x = np.asarray(x, float)
    order = np.argsort(x, kind="mergesort")
    r = np.empty(len(x))
    r[order] = np.arange(len(x), dtype=float)
    for v in np.unique(x):
        tie = x == v
        r[tie] = r[tie].mean()
    return r


def spearman(x, y) -> float:
    return pearson(ranks(x), ranks(y))


def make_mall(env: Environment, b: int, p: SimulationParams):
    from vmas import make_env

    scenario = MallScenario()
    venv = make_env(scenario, num_envs=b, device="cpu", continuous_actions=True, seed=0,
                    env=env, n_agents=N_AGENTS, params=p)
    return scenario, venv


def duration_batch(sim: Simulator, seed: int, reps: int, profile_name: str = "nominal"):
    """The batch ``duration_table(env, sim.p, seed, profile_name, reps)`` simulates."""
    return table_batch(sim, seed, reps, profile_name)


def round_robin(n_moves: int, reps: int) -> list[int]:
    """Env indices of a duration-table batch, repeat-major: every move's repeat 0, then 1, ..."""
    return [mi * reps + r for r in range(reps) for mi in range(n_moves)]


def run_steps(sim: Simulator, arrival: np.ndarray) -> int:
    """``env.step`` calls a ``Simulator.run`` made: to the last required arrival, or the limit."""
    p = sim.p
    if sim.failures:
        return int(math.ceil(p.time_limit / p.dt))
    return int(round(np.nanmax(arrival[:, 0]) / p.dt))


def step_raw(scenario, venv, start, const, steps: int) -> float:
    """Seconds for ``steps`` VMAS steps with constant actions ``const`` ``(N, 2)`` (5 warm-up)."""
    b = venv.num_envs
    scenario.place(start[None].expand(b, -1, -1))
    acts = [const[i][None].expand(b, -1).clone() for i in range(N_AGENTS)]
    for _ in range(5):
        venv.step(acts)
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(acts)
    return time.perf_counter() - t0


def step_controlled(scenario, venv, ctrl: Controller, start, tgt, steps: int) -> float:
    """Seconds for ``steps`` steps of Simulator.run's per-step work: stack positions and
    velocities, ``Controller.force`` towards fixed targets ``(B, N, 2)``, ``env.step`` (5 warm-up)."""
    b = venv.num_envs
    scenario.place(start[None].expand(b, -1, -1))
    t0 = 0.0
    for k in range(steps + 5):
        if k == 5:
            t0 = time.perf_counter()
        pos = torch.stack([a.state.pos for a in venv.agents], dim=1)   # (B, N, 2)
        vel = torch.stack([a.state.vel for a in venv.agents], dim=1)   # (B, N, 2)
        force = ctrl.force(pos, vel, tgt)                               # (B, N, 2)
        venv.step([force[:, i] for i in range(N_AGENTS)])
    return time.perf_counter() - t0


# -- 1. stepping rates -----------------------------------------------------------------------
def bench_stepping(env: Environment, p: SimulationParams, sim: Simulator, full, sizes: list[int],
                   steps: int, repeat: int) -> None:
    print(f"## 1. env-steps/s, mall with {N_AGENTS} agents, {steps} steps per timing, best of {repeat}")
    print()
    places = ["p9", "p6", "p8", "p10"]                 # starts: goal points of four places
    targets = ["p6", "p3", "p5", "p7"]                 # (b): each robot pulled to another one
    start = torch.tensor([env.goal(q) for q in places], dtype=torch.float32)    # (N, 2)
    goal = torch.tensor([env.goal(q) for q in targets], dtype=torch.float32)    # (N, 2)
    const = torch.tensor([[0.3, 0.2], [-0.2, 0.3], [0.25, -0.1], [-0.3, -0.2]])  # (N, 2)
    rows, clock = [], Clock()
    for b in sizes:
        t0 = time.perf_counter()
        scenario, venv = make_mall(env, b, p)
        setup = time.perf_counter() - t0
        ctrl = Controller(env, p)
        tgt = goal[None].expand(b, -1, -1)

        with clock.measure():
            t_raw = min(step_raw(scenario, venv, start, const, steps) for _ in range(repeat))
            t_ctl = min(step_controlled(scenario, venv, ctrl, start, tgt, steps) for _ in range(repeat))
        # (c) Simulator.run on b envs of the duration-table batch, spread over the moves
        pick = round_robin(len(env.directed_moves()), p.repeats)[:b]
        starts, routes, req = full[0][pick], [full[1][i] for i in pick], full[3][pick]
        rp = full[2]
        ratio_ab = clock.ratio()
        best_run, n_steps = math.inf, 0
        with clock.measure():
            for _ in range(repeat):
                t0 = time.perf_counter()
                arr = sim.run(starts, routes, rp, required=req, strict=False)
                best_run = min(best_run, time.perf_counter() - t0)
                n_steps = run_steps(sim, arr)
        rows.append([str(b), f"{setup:.2f}", f"{b * steps / t_raw:,.0f}", f"{b * steps / t_ctl:,.0f}",
                     f"{1e3 * (t_ctl - t_raw) / steps:.2f}", f"{n_steps}",
                     f"{b * n_steps / best_run:,.0f}", f"{best_run:.2f}",
                     f"{ratio_ab.split()[1]} / {clock.ratio().split()[1]}"])
    table(["num_envs", "make_env s", "(a) raw VMAS env-steps/s", "(b) VMAS + Controller.force",
           "force ms/step", "(c) Simulator.run steps", "(c) env-steps/s", "(c) run s",
           "cpu/wall (a)+(b) / (c)"], rows)
    print("(a) constant actions; (b) the stack/force/step loop of Simulator.run with fixed targets; "
          "(c) Simulator.run on num_envs envs of the nominal duration-table batch, repeat 0 of "
          "every move first, then repeat 1, ... "
          "(make_env, waypoint logic, clear() checks; it stops when every measured robot arrived). "
          "Reference: ~350-570 steps/s at 1 env, ~40k-130k env-steps/s at 256.")
    print()


# -- 2. the full nominal table ---------------------------------------------------------------
def bench_table(env: Environment, p: SimulationParams, seed: int, t_build: float):
    n_moves = len(env.directed_moves())
    print(f"## 2. full nominal duration table: {n_moves} moves x {p.repeats} repeats, traffic "
          f"{p.traffic}, seed {seed} (one run)")
    print()
    clock = Clock()
    with clock.measure():
        tab = duration_table(env, p, seed=seed)
    fails = tab.meta["failures"]
    t_table = clock.wall
    planner = Planner(env, p.robot_radius, p.clearance, p.planner_iterations, seed)
    plan = Clock()
    with plan.measure():
        planner.plan_all()
    fresh = t_table + plan.wall
    longest = max(max(m.samples) for m in tab.moves.values())
    n_steps = int(math.ceil(p.time_limit / p.dt)) if fails else int(round(longest / p.dt))
    print(f"duration_table: {clock.wall:.1f} s wall ({clock.cpu:.1f} s CPU, {clock.ratio()}), "
          f"{n_moves * p.repeats} envs, {n_steps} env.step calls (longest sample {longest:.1f} s), "
          f"{n_moves * p.repeats * n_steps / t_table:,.0f} env-steps/s, failures: {len(fails)}")
    if fails:
        print("failures: " + ", ".join(f"p{f['p_start']}->p{f['p_end']} #{f['sample']}" for f in fails))
    print(f"the RRT* paths were already planned in this process (the batch replica, same order); "
          f"planning the {n_moves} paths with a fresh Planner takes {plan.wall:.2f} s, so a fresh "
          f"process needs about {fresh:.1f} s (goal < 120 s on 2 cores: "
          f"{'met' if fresh < 120 else 'MISSED'}); building the same starts/routes here took "
          f"{t_build:.2f} s including that planning")
    print()
    return tab, t_table


# -- 3. batch vs one env at a time -----------------------------------------------------------
def bench_loop(env: Environment, p: SimulationParams, sim: Simulator, full, tab, n_moves: int,
               reps: int, t_table: float) -> None:
    moves = env.directed_moves()
    n_moves, reps = min(n_moves, len(moves)), min(reps, p.repeats)
    print(f"## 3. vectorised batch vs one env at a time: {n_moves} moves x {reps} repeats "
          f"(samples 0..{reps - 1} of the table of 2.: the same starts, routes and traffic)")
    print()
    pick = [mi * p.repeats + r for mi in range(n_moves) for r in range(reps)]
    starts, routes, req, rp = full[0][pick], [full[1][i] for i in pick], full[3][pick], full[2]
    b = len(pick)
    clock = Clock()
    with clock.measure():
        batch = sim.run(starts, routes, rp, required=req, strict=False)
    t_batch, r_batch = clock.wall, clock.ratio()
    fails_batch = len(sim.failures)
    batch_steps = run_steps(sim, batch)
    single = np.full_like(batch, np.nan)
    fails_single, single_steps = 0, 0
    with clock.measure():
        for i in range(b):
            single[i:i + 1] = sim.run(starts[i:i + 1], routes[i:i + 1], rp, required=req[i:i + 1],
                                      strict=False)
            fails_single += len(sim.failures)
            single_steps += run_steps(sim, single[i:i + 1])
    t_loop, r_loop = clock.wall, clock.ratio()
    table(["mode", "envs", "wall s", "per env ms", "env.step calls", "failures", "timing"],
          [["one batch", str(b), f"{t_batch:.2f}", f"{1e3 * t_batch / b:.1f}", str(batch_steps),
            str(fails_batch), r_batch],
           ["loop of num_envs=1", str(b), f"{t_loop:.2f}", f"{1e3 * t_loop / b:.1f}",
            f"{single_steps} ({single_steps / b:.0f}/env)", str(fails_single), r_loop]])
    print(f"speed-up of the batch on these {b} envs: {t_loop / t_batch:.1f}x")
    n_full = len(moves) * p.repeats
    est = t_loop / b * n_full
    print(f"full table ({n_full} envs) one env at a time, extrapolated: {est:.0f} s "
          f"({est / 60:.1f} min) vs the measured vectorised table {t_table:.1f} s: "
          f"{est / t_table:.1f}x")
    a0, s0 = batch[:, 0], single[:, 0]
    both = ~np.isnan(a0) & ~np.isnan(s0)
    diff = np.abs(a0[both] - s0[both])
    print(f"measured robot's arrival, batch vs single: {int(both.sum())} comparable, "
          f"{int((diff > 1e-6).sum())} differ (max |diff| {diff.max() if diff.size else 0:.2f} s), "
          f"NaN in batch only {int((np.isnan(a0) & ~np.isnan(s0)).sum())}, "
          f"in single only {int((~np.isnan(a0) & np.isnan(s0)).sum())}")
    # the replica against duration_table itself: sample r of a move without failures
    failed = {(f["p_start"], f["p_end"]) for f in tab.meta["failures"]}
    same = checked = 0
    for k, i in enumerate(pick):
        a, b_, _ = moves[i // p.repeats]
        key = (env.place_id(a), env.place_id(b_))
        if key in failed or math.isnan(a0[k]):
            continue
        checked += 1
        same += round(float(a0[k]), 2) == tab.get(*key).samples[i % p.repeats]
    print("batch replica vs duration_table's samples "
          f"({len(moves) * p.repeats}-env batch): {same}/{checked} equal")
    print()


# -- 4. measured vs authors' durations -------------------------------------------------------
def bench_compare(env: Environment, p: SimulationParams, seed: int, tab) -> None:
    print("## 4. measured nominal durations (table of 2.) vs the authors' hand-set ones (docs/design.md §2)")
    print()
    sim = Simulator(env, p, seed)
    rows, means, authors, lengths = [], [], [], []
    for a, b, s in env.directed_moves():
        m = tab.get(env.place_id(a), env.place_id(b))
        length = path_length(sim.planner.path(a, b))
        means.append(m.mean)
        authors.append(s)
        lengths.append(length)
        rows.append([f"{a}->{b}", f"{s:g}", f"{m.mean:.2f} ± {m.std:.2f}", str(len(m.samples)),
                     f"{min(m.samples):.1f}-{max(m.samples):.1f}", f"{m.mean / s:.2f}",
                     f"{length:.3f}", f"{length / m.mean:.3f}"])
    table(["move", "authors s", "measured mean ± std s", "n", "min-max s", "measured/authors",
           "path length m", "path / mean m/s"], rows)
    means_a, authors_a, lengths_a = np.array(means), np.array(authors), np.array(lengths)
    print(f"correlation measured means vs authors: Pearson {pearson(means_a, authors_a):.3f}, "
          f"Spearman {spearman(means_a, authors_a):.3f}")
    print(f"correlation measured means vs path lengths: Pearson {pearson(means_a, lengths_a):.3f}, "
          f"Spearman {spearman(means_a, lengths_a):.3f}")
    print(f"correlation authors vs path lengths: Pearson {pearson(authors_a, lengths_a):.3f}")
    asym = [abs(tab.mean(env.place_id(a), env.place_id(b)) - tab.mean(env.place_id(b), env.place_id(a)))
            for a, b, _ in env.directed_moves() if env.place_id(a) < env.place_id(b)]
    print(f"means: {means_a.min():.2f}-{means_a.max():.2f} s (authors {authors_a.min():g}-"
          f"{authors_a.max():g} s), mean measured/authors {np.mean(means_a / authors_a):.2f}; "
          f"|a->b minus b->a| mean {np.mean(asym):.2f} s, max {np.max(asym):.2f} s")
    print()


# -- 5. profiles -----------------------------------------------------------------------------
def bench_profiles(env: Environment, p: SimulationParams, seed: int, reps: int, nominal32) -> None:
    print(f"## 5. slow and fast profiles ({reps} repeats, seed {seed}) vs nominal")
    print()
    tabs, times = {}, {}
    clock = Clock()
    for name in ("nominal", "slow", "fast"):
        with clock.measure():
            tabs[name] = duration_table(env, p, seed=seed, profile_name=name, repeats=reps)
        times[name] = (clock.wall, clock.ratio())
    print("table times: " + ", ".join(f"{k} {w:.1f} s ({r}, {len(tabs[k].meta['failures'])} failures)"
                                      for k, (w, r) in times.items()))
    print()
    rows = []
    r_slow, r_fast, r_slow32, r_fast32 = [], [], [], []
    for a, b, _ in env.directed_moves():
        key = (env.place_id(a), env.place_id(b))
        n32, n8 = nominal32.mean(*key), tabs["nominal"].mean(*key)
        sl, fa = tabs["slow"].mean(*key), tabs["fast"].mean(*key)
        r_slow.append(sl / n8)
        r_fast.append(fa / n8)
        r_slow32.append(sl / n32)
        r_fast32.append(fa / n32)
        rows.append([f"{a}->{b}", f"{n32:.2f}", f"{n8:.2f}", f"{sl:.2f}", f"{fa:.2f}",
                     f"{sl / n8:.2f}", f"{fa / n8:.2f}"])
    table(["move", f"nominal ({p.repeats}) s", f"nominal ({reps}) s", f"slow ({reps}) s",
           f"fast ({reps}) s", "slow/nominal", "fast/nominal"], rows)
    print(f"speed factors: slow {profile('slow', p).max_speed / p.max_speed:g}x max_speed and "
          f"u_multiplier, fast {profile('fast', p).max_speed / p.max_speed:g}x")
    print(f"paired (same starts/routes/traffic, nominal {reps} repeats): mean slow/nominal "
          f"{np.mean(r_slow):.2f} (min {np.min(r_slow):.2f}, max {np.max(r_slow):.2f}), mean "
          f"fast/nominal {np.mean(r_fast):.2f} (min {np.min(r_fast):.2f}, max {np.max(r_fast):.2f})")
    print(f"vs the {p.repeats}-repeat nominal table: mean slow/nominal {np.mean(r_slow32):.2f}, "
          f"mean fast/nominal {np.mean(r_fast32):.2f}")
    print(f"slow > nominal on every move: paired {all(r > 1 for r in r_slow)} "
          f"({sum(r > 1 for r in r_slow)}/{len(r_slow)}), vs {p.repeats}-repeat "
          f"{all(r > 1 for r in r_slow32)}; fast < nominal on every move: paired "
          f"{all(r < 1 for r in r_fast)} ({sum(r < 1 for r in r_fast)}/{len(r_fast)}), vs "
          f"{p.repeats}-repeat {all(r < 1 for r in r_fast32)}")
    print()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", default="1,32,256", help="num_envs of section 1")
    ap.add_argument("--steps", type=int, default=300, help="steps per timing in section 1")
    ap.add_argument("--repeat", type=int, default=3, help="best of REPEAT in section 1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loop-moves", type=int, default=30, help="moves (in file order) of section 3")
    ap.add_argument("--loop-repeats", type=int, default=4, help="repeats per move of section 3")
    ap.add_argument("--profile-repeats", type=int, default=8, help="repeats of section 5's tables")
    ap.add_argument("--skip", default="", help="comma-separated sections to skip (1,3,5)")
    ap.add_argument("--repeats", type=int, default=SimulationParams().repeats,
                    help="duration-table samples per move of sections 2 and 4 (a toy run: fewer)")
    ap.add_argument("--planner-iterations", type=int, default=SimulationParams().planner_iterations,
                    help="RRT* iterations per path (a toy run: fewer)")
    args = ap.parse_args(argv)
    skip = set(args.skip.split(",")) - {""}
    if skip - {"1", "3", "5"}:
        ap.error(f"--skip: sections 1, 3 and 5 only (2 and 4 are what the others read), got {args.skip}")
    torch.set_num_threads(1)  # DEPENDENCIES.md: one thread is fastest for VMAS on 2 cores
    t_all, c_all = time.perf_counter(), time.process_time()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"torch {torch.__version__} ({torch.get_num_threads()} thread), load average "
          f"{os.getloadavg()[0]:.2f} at start")
    print()
    env = load("shopping_mall")
    p = dataclasses.replace(SimulationParams(), repeats=args.repeats,
                            planner_iterations=args.planner_iterations)
    # duration_table's starts/routes for the full table; building them first plans the RRT* paths
    # in duration_table's own order (OMPL is seeded once per process; paths depend on the order)
    sim = Simulator(env, p, args.seed)
    t0 = time.perf_counter()
    full = duration_batch(sim, args.seed, p.repeats)
    t_build = time.perf_counter() - t0
    if "1" not in skip:
        bench_stepping(env, p, sim, full, [int(s) for s in args.envs.split(",")], args.steps,
                       args.repeat)
    tab, t_table = bench_table(env, p, args.seed, t_build)
    if "3" not in skip:
        bench_loop(env, p, sim, full, tab, args.loop_moves, args.loop_repeats, t_table)
    bench_compare(env, p, args.seed, tab)
    if "5" not in skip:
        bench_profiles(env, p, args.seed, args.profile_repeats, tab)
    print_totals(t_all, c_all)


if __name__ == "__main__":
    main()
