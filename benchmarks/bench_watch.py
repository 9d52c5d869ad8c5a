"""Benchmark: ``nwn watch`` (online detection, :mod:`nwnlib.detect.online`) — throughput and
latency.

1. The exact monitors end to end from a file: a forbidden_zone log of at least ``--steps`` steps
   through ``stream.events`` into ``watch.Watch(Monitors({"monitor": mission, "mined": G part}))``,
   observations/s (an observation: one step of one run, judged by every monitor given), beside
   the offline route in the same process (``trajlog.read`` + ``mine.observation_traces`` +
   ``ltl.monitor_batch``) and the split of the online time (lines, parse, monitor step, alarms).
   Both routes must flag the same runs. Goal: >= 1,000,000 observations/s.
2. The team detector (GRU) over a finished file: batch mode (``stepwise=False``: one GRU pass per
   batch of finished runs) and stepwise (``stepwise=True``: the GRU state carried step by step),
   steps/s on ``--threads`` CPU threads (CUDA where torch sees one and ``online.Learned`` can use
   it). Both modes must raise the same alarms. Goal: >= 10,000 steps/s on 2 cores.
3. The latency of ``--follow``: a writer thread appends runs that violate the mission a line at a
   time (flushed, 2 ms apart); a consumer follows the file (``stream.events(follow=True)`` into
   ``Watch``) in the same process; latency = the alarm's dict out minus its step's line flushed.
   Monitors, then monitors with the team detector stepwise (a line every ``--team-interval`` ms:
   the writer must not outrun its stepwise throughput, or the latency is the backlog), then once
   through the real command
   (``python -m nwnlib.cli watch FILE --follow``, alarms read from its stdout as they come).
   Goal: median <= 50 ms.

    python benchmarks/bench_watch.py [--n 400] [--steps 1000000] [--team-steps 20000]
        [--repeat 3] [--latency-runs 200] [--team-interval 20] [--epochs 3] [--threads 2]
        [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

from _machine import cpu_model, print_totals

from nwnlib import ltl
from nwnlib.core.env import load as load_env
from nwnlib.data import mine, stream, trajlog
from nwnlib.data.cases import get as get_case
from nwnlib.data.generate import generate
from nwnlib.data.trajlog import StepParser
from nwnlib.detect import detectors, online
from nwnlib.detect.detector_params import TrainConfig
from nwnlib.detect.watch import Watch

ROOT = Path(__file__).resolve().parents[1]
ENV = "shopping_mall"
CASE = "forbidden_zone"
MINED = "G(!y10 & !y9 & !y6)"   # the kind of formula nwn mine learns on this case (its G part)
INTERVAL = 0.002                # seconds between two lines the latency writer appends

GOAL_OBS, GOAL_TEAM, GOAL_LATENCY_MS = 1_000_000, 10_000, 50.0


def best(fn, repeat: int):
    """The fastest of ``repeat`` calls: (seconds, the last call's result)."""
    t_best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, out


def repeated_log(trajectories, steps: int, path: Path) -> tuple[int, int]:
    """Write the runs' log text again and again until it has ``steps`` steps: (runs, steps)."""
    text = trajlog.dumps(trajectories)
    per = sum(len(t) for t in trajectories)
    k = max(1, -(-steps // per))
    path.write_text(text * k, encoding="utf-8")
    return k * len(trajectories), k * per


def n_steps_rate(n: int, seconds: float) -> str:
    return f"{n / seconds:,.0f}"


def gate(ok: bool) -> str:
    return "met" if ok else "NOT met"


# -- 1. monitors ---------------------------------------------------------------------------------
def watch_file(monitors, learned, path: Path, stepwise: bool = True) -> tuple[list[dict], dict]:
    w = Watch(monitors, learned, str(path), stepwise=stepwise)
    out = []
    for e in stream.events(path):
        out.extend(w.feed(e))
    out.extend(w.close())
    return out, w.counts


def stream_only(path: Path) -> int:
    n = 0
    for e in stream.events(path):
        n += e[0] == stream.STEP
    return n


def stream_parse(path: Path) -> int:
    parse, n = StepParser(str(path)), 0
    for kind, _, text, line in stream.events(path):
        if kind == stream.STEP:
            parse(text, line)
            n += 1
    return n


def stream_parse_step(monitors: online.Monitors, path: Path) -> set[tuple[int, int]]:
    """Lines, parse and the monitors' step, no Watch and no alarm: the runs x formulas trapped
    or ending unsatisfied."""
    parse, m = StepParser(str(path)), monitors
    states: dict[int, tuple[int, list[int]]] = {}
    flagged = set()
    for kind, run, text, line in stream.events(path):
        if kind == stream.STEP:
            st = states.get(run)
            if st is None:
                st = states[run] = (m.initial, list(m.where0))
            states[run] = (m.advance(st[0], st[1], parse(text, line)), st[1])
        elif kind == stream.END:
            s = states.pop(run)[0]
            bad = m.trapped[s] | m.rejecting[s]
            flagged.update((run, j) for j in range(len(m.names)) if bad >> j & 1)
    return flagged


def offline(path: Path, env, formulas: dict[str, str]) -> set[tuple[int, int]]:
    trajs = trajlog.read(path)
    traces = mine.observation_traces(trajs, env, "post")
    flagged = set()
    for j, f in enumerate(formulas.values()):
        v = ltl.monitor_batch(f, traces)
        flagged.update((i, j) for i, ok in enumerate(v.satisfied.tolist()) if not ok)
    return flagged


def section_monitors(args, env, data, tmp: Path) -> None:
    print("\n## 1. Monitors, end to end from a file\n")
    mission = str(get_case(CASE).normal_formula)
    formulas = {"monitor": mission, "mined": MINED}
    monitors = online.Monitors(formulas, env)
    path = tmp / "monitors.txt"
    runs, steps = repeated_log(data.trajectories, args.steps, path)
    size = path.stat().st_size
    print(f"log: {runs:,} runs, {steps:,} steps, {size / 1e6:.1f} MB ({len(data.trajectories)} "
          f"generated {CASE} runs repeated)")
    print(f"formulas: monitor `{mission}`, mined `{MINED}`")
    t_watch, (alarms, counts) = best(lambda: watch_file(monitors, [], path), args.repeat)
    t_off, flagged_off = best(lambda: offline(path, env, formulas), args.repeat)
    names = list(formulas)
    flagged_on = {(a["run"], names.index(a["detector"])) for a in alarms}
    assert counts["steps"] == steps, (counts, steps)
    print(f"online (Watch over stream.events): {t_watch:.3f} s, {steps / t_watch:,.0f} observations/s, "
          f"{len(alarms):,} alarms")
    print(f"offline (trajlog.read + observation_traces + monitor_batch): {t_off:.3f} s, "
          f"{steps / t_off:,.0f} observations/s")
    print(f"ratio online/offline: {t_off / t_watch:.2f}x the offline route's throughput")
    print(f"agree: {'yes' if flagged_on == flagged_off else 'no'} (runs x formulas flagged: "
          f"online {len(flagged_on):,}, offline {len(flagged_off):,})")
    t_stream, _ = best(lambda: stream_only(path), args.repeat)
    t_parse, _ = best(lambda: stream_parse(path), args.repeat)
    t_step, flagged_step = best(lambda: stream_parse_step(monitors, path), args.repeat)
    print(f"agree: {'yes' if flagged_step == flagged_off else 'no'} (stream + parse + monitor "
          "step, without Watch, against the offline route)")
    print("split of the online time (each row: best of the cumulative pipeline, the share its "
          "stage adds):")
    rows = [("stream.events alone (lines)", t_stream, t_stream),
            ("+ StepParser (cached actions)", t_parse, t_parse - t_stream),
            ("+ Monitors.advance (DFA step)", t_step, t_step - t_parse),
            ("+ Watch (runs, alarms and witnesses)", t_watch, t_watch - t_step)]
    for label, cum, own in rows:
        print(f"  {label}: {cum:.3f} s cumulative, {own:.3f} s its own ({100 * own / t_watch:.0f}%), "
              f"{steps / cum:,.0f} observations/s up to here")
    stage = max(rows, key=lambda r: r[2])[0]
    print(f"bottleneck: {stage.lstrip('+ ')}")
    print(f"goal >= {GOAL_OBS:,} observations/s: {gate(steps / t_watch >= GOAL_OBS)} "
          f"({steps / t_watch / GOAL_OBS:.2f} of it)")


# -- 2. team detector ----------------------------------------------------------------------------
def fit_team(args, data, tmp: Path):
    import torch

    y = [int(r["label"]) for r in data.labels]
    cfg = dataclasses.replace(detectors.config_of("team"), epochs=args.epochs)
    tc = TrainConfig(threads=args.threads, seed=args.seed, device="cpu")
    t0 = time.perf_counter()
    result = detectors.fit(data.trajectories, y, cfg, tc)
    t_fit = time.perf_counter() - t0
    torch.use_deterministic_algorithms(False)   # fit switches it on, process-wide
    ckpt = tmp / "team.pt"
    detectors.save(ckpt, result, tc)
    det = detectors.load(ckpt)
    env = load_env(ENV)
    start = {r.id: env.place_id(r.start) for r in env.robots}
    normal = [t for t, v in zip(data.trajectories, y, strict=True) if v == 0]
    threshold = online.prefix_threshold(online.Learned(det, 0.0, start).prefix_scores(normal), 0.05)
    print(f"team detector: d_model {cfg.d_model}, {cfg.epochs} epochs at most, fit on "
          f"{len(y)} runs in {t_fit:.1f} s; threshold {threshold:.4f} (5% false alarms on the "
          "training set's normal runs)")
    return det, threshold, start


def team_alarms(alarms: list[dict]) -> set[tuple[int, int]]:
    return {(a["run"], a["step"]) for a in alarms if a["detector"] == "team"}


def section_team(args, data, tmp: Path) -> online.Learned:
    import torch

    print("\n## 2. Team detector\n")
    det, threshold, start = fit_team(args, data, tmp)
    torch.set_num_threads(args.threads)
    learned = online.Learned(det, threshold, start)
    path = tmp / "team.txt"
    runs, steps = repeated_log(data.trajectories, args.team_steps, path)
    print(f"log: {runs:,} runs, {steps:,} steps; torch threads {torch.get_num_threads()}, "
          f"device cpu")
    t_batch, (a_batch, _) = best(lambda: watch_file(None, [learned], path, stepwise=False),
                                 args.repeat)
    trajs = trajlog.read(path)
    t_scores, _ = best(lambda: learned.prefix_scores(trajs), args.repeat)
    t_step, (a_step, _) = best(lambda: watch_file(None, [learned], path, stepwise=True), 1)
    got_b, got_s = team_alarms(a_batch), team_alarms(a_step)
    print(f"batch (stepwise=False, Watch end to end): {t_batch:.3f} s, {steps / t_batch:,.0f} "
          f"steps/s, {len(got_b):,} alarms")
    print(f"  of which prefix_scores alone (GRU passes, no file, no alarm): {t_scores:.3f} s, "
          f"{steps / t_scores:,.0f} steps/s; the alarms' attributions (explain) and the rest: "
          f"{max(t_batch - t_scores, 0):.3f} s")
    print(f"stepwise (stepwise=True, Watch end to end): {t_step:.3f} s, {steps / t_step:,.0f} "
          f"steps/s, {len(got_s):,} alarms")
    n_alarmed = max(len(got_b), 1)
    t_explain, _ = best(lambda: det.explain([trajs[r][:k] for r, k in sorted(got_b)[:50]]), 1)
    per_alarm = t_explain / min(len(got_b), 50) if got_b else 0.0
    print(f"attribution per alarm (explain, batch of up to 50): {1000 * per_alarm:.2f} ms "
          f"({per_alarm * n_alarmed:.3f} s for this log's alarms)")
    print(f"agree: {'yes' if got_b == got_s else 'no'} (batch and stepwise raise the same alarms: "
          f"{len(got_b & got_s):,} common, {len(got_b ^ got_s):,} differ)")
    if args.threads != 1:   # small ops: more threads can cost more than they give
        torch.set_num_threads(1)
        t1_scores, _ = best(lambda: learned.prefix_scores(trajs), args.repeat)
        t1_batch, _ = best(lambda: watch_file(None, [learned], path, stepwise=False), 1)
        part = tmp / "team_part.txt"
        _, n_part = repeated_log(data.trajectories[:max(1, len(data.trajectories) // 4)],
                                 max(1, steps // 4), part)
        t1_step, _ = best(lambda: watch_file(None, [learned], part, stepwise=True), 1)
        torch.set_num_threads(args.threads)
        print(f"on 1 thread instead: batch (Watch end to end) {n_steps_rate(steps, t1_batch)} "
              f"steps/s, prefix_scores {n_steps_rate(steps, t1_scores)} steps/s, stepwise (Watch, "
              f"{n_part:,} steps) {n_steps_rate(n_part, t1_step)} steps/s")
    if torch.cuda.is_available():
        try:
            det.model.to("cuda")
            t_cuda, _ = best(lambda: watch_file(None, [learned], path, stepwise=False), 1)
            print(f"cuda batch: {t_cuda:.3f} s, {steps / t_cuda:,.0f} steps/s")
        except Exception as exc:   # noqa: BLE001 - the report names what stops it
            print(f"cuda: not measured: online.Learned has no device (its tensors are made on "
                  f"the CPU; {type(exc).__name__}: {str(exc).splitlines()[0][:100]})")
        finally:
            det.model.to("cpu")
    else:
        print("cuda: not available on this machine (torch.cuda.is_available() is False); "
              "online.Learned has no device option either: CPU only")
    print(f"goal >= {GOAL_TEAM:,} steps/s on {args.threads} threads: batch "
          f"{gate(steps / t_batch >= GOAL_TEAM)} ({steps / t_batch / GOAL_TEAM:.2f} of it), "
          f"stepwise {gate(steps / t_step >= GOAL_TEAM)} ({steps / t_step / GOAL_TEAM:.2f} of it)")
    return learned


# -- 3. latency ----------------------------------------------------------------------------------
def violating_runs(args) -> list:
    """Spurious forbidden_zone runs whose mission is condemned before their end (trap alarms)."""
    out, seed = [], args.seed + 1000
    while len(out) < args.latency_runs:
        d = generate(CASE, max(2 * args.latency_runs, 10), seed)
        out += [t for t, r in zip(d.trajectories, d.labels, strict=True)
                if r["label"] == 1 and 0 <= r["violation_step"] < len(t) - 1]
        seed += 1
    return out[:args.latency_runs]


def writer(path: Path, runs, written: dict, done: threading.Event, first: int = 0,
           interval: float = INTERVAL, mode: str = "a") -> None:
    """Append ``runs`` a line at a time, flushed, ``interval`` apart; ``written[(run, step)]``
    the ``perf_counter`` after each line's flush (``run`` numbered from ``first``)."""
    clock = time.perf_counter
    with open(path, mode, encoding="utf-8") as fh:
        for i, t in enumerate(runs, first):
            for k, step in enumerate(t, 1):
                fh.write("-".join(trajlog.format_action(a) for a in step) + "\n")
                fh.flush()
                written[(i, k)] = clock()
                time.sleep(interval)
            fh.write("\n")
            fh.flush()
    done.set()


def quantiles(ms: list[float]) -> str:
    if not ms:
        return "no alarm measured"
    s = sorted(ms)
    p90 = s[min(len(s) - 1, int(0.9 * len(s)))]
    return f"median {statistics.median(s):.2f} ms, p90 {p90:.2f} ms, max {s[-1]:.2f} ms"


def follow_in_process(path: Path, runs, monitors, learned, interval: float = INTERVAL
                      ) -> dict[str, list[float]]:
    path.write_text("", encoding="utf-8")
    written: dict = {}
    done = threading.Event()
    w = Watch(monitors, learned, str(path), stepwise=True)
    th = threading.Thread(target=writer, args=(path, runs, written, done, 0, interval),
                          daemon=True)
    lat: dict[str, list[float]] = {}
    events = stream.events(path, follow=True, idle_exit=0.5)
    th.start()
    clock = time.perf_counter
    for e in events:
        for a in w.feed(e):
            t = clock()
            if a.get("witness", {}).get("reason", "trap") == "trap":
                lat.setdefault(a["detector"], []).append(1000 * (t - written[(a["run"], a["step"])]))
    list(w.close())
    th.join()
    return lat


def follow_cli(path: Path, runs, mission: str) -> tuple[list[float], float]:
    """The real command following ``path``: a warm-up run first (its alarm says the process is
    up and reading), then the timed runs; stdout read line by line as it comes."""
    import json

    warm, timed = runs[0], runs[1:]
    written: dict = {}
    path.write_text("", encoding="utf-8")
    done = threading.Event()
    writer(path, [warm], written, done, interval=0.0)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "nwnlib.cli", "watch", str(path), "--env", ENV,
                             "--mission", mission, "--follow", "--idle-exit", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=ROOT, env=env)
    lat: list[float] = []
    first = proc.stdout.readline()
    t_up = time.perf_counter() - t0
    assert json.loads(first)["run"] == 0, first
    th = threading.Thread(target=writer, args=(path, timed, written, threading.Event(), 1),
                          daemon=True)
    th.start()
    for line in proc.stdout:
        t = time.perf_counter()
        a = json.loads(line)
        if a["witness"].get("reason") == "trap":
            lat.append(1000 * (t - written[(a["run"], a["step"])]))
    proc.wait(timeout=60)
    th.join()
    return lat, t_up


def section_latency(args, env, learned, tmp: Path) -> None:
    print("\n## 3. Latency of --follow\n")
    mission = str(get_case(CASE).normal_formula)
    runs = violating_runs(args)
    steps = sum(len(t) for t in runs)
    print(f"writer: {len(runs)} violating {CASE} runs ({steps} lines), one line every "
          f"{1000 * INTERVAL:.0f} ms, flushed; consumer: stream.events(follow=True, poll 5 ms)")
    monitors = online.Monitors({"monitor": mission}, env)
    medians = {}
    lat = follow_in_process(tmp / "follow.txt", runs, monitors, [])
    ms = lat.get("monitor", [])
    medians["monitors"] = statistics.median(ms) if ms else float("inf")
    print(f"latency monitors (in process): {quantiles(ms)} over {len(ms)} alarms")
    lat = follow_in_process(tmp / "follow_team.txt", runs, monitors, [learned],
                            args.team_interval / 1000)
    for name in ("monitor", "team"):
        ms = lat.get(name, [])
        if ms:
            medians[f"{name} with team"] = statistics.median(ms)
        print(f"latency {name}, monitors + team stepwise (in process, a line every "
              f"{args.team_interval:g} ms): {quantiles(ms)} over {len(ms)} alarms")
    ms, t_up = follow_cli(tmp / "follow_cli.txt", runs, mission)
    medians["command"] = statistics.median(ms) if ms else float("inf")
    print(f"latency nwn watch --follow (subprocess, stdout pipe): {quantiles(ms)} over {len(ms)} "
          f"alarms (its start to the first alarm: {t_up:.2f} s)")
    worst = max(medians.values())
    print(f"goal median <= {GOAL_LATENCY_MS:.0f} ms: {gate(worst <= GOAL_LATENCY_MS)} (worst "
          f"median {worst:.2f} ms: {max(medians, key=medians.get)})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="runs to generate per case (%(default)s)")
    ap.add_argument("--steps", type=int, default=1_000_000,
                    help="steps of section 1's log, the runs repeated (%(default)s)")
    ap.add_argument("--team-steps", type=int, default=20_000,
                    help="steps of section 2's log (%(default)s)")
    ap.add_argument("--repeat", type=int, default=3, help="best of (%(default)s)")
    ap.add_argument("--latency-runs", type=int, default=200,
                    help="violating runs (alarms) for section 3 (%(default)s)")
    ap.add_argument("--team-interval", type=float, default=20.0,
                    help="ms between the lines the writer appends for the team detector's "
                         "latency: it must keep up, at stepwise steps/s (%(default)s)")
    ap.add_argument("--epochs", type=int, default=3, help="team detector's fit (%(default)s)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (%(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t_all, c_all = time.perf_counter(), time.process_time()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    env = load_env(ENV)
    data = generate(CASE, args.n, args.seed)
    with tempfile.TemporaryDirectory(prefix="nwn-watch-") as d, warnings.catch_warnings():
        # moves the team detector's training runs lack (their timing residual is 0): not the point
        warnings.filterwarnings("ignore", message="moves unseen in the training runs")
        tmp = Path(d)
        section_monitors(args, env, data, tmp)
        learned = section_team(args, data, tmp)
        section_latency(args, env, learned, tmp)
    print()
    print_totals(t_all, c_all, args.threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
