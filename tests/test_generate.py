"""The dataset generator (``nwnlib.data.generate``, docs/design.md §3-§5): balance, exact labels, replay.

Labels are checked against an observation trace recomputed here from the trajectory and the
environment alone (robots start at the team start; ``post``: Y = labels of every robot's place
after the step; ``renew``: labels of every robot's place before the step plus the movers'
destinations), evaluated with the reference oracle ``ltl.holds`` -- never with the generator's
own state. Every case of the registry is tested (parametrized over ``CASES`` itself).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import random
import signal
import statistics
import subprocess
import sys
from collections import Counter
from functools import cache

import pytest
import yaml

from nwnlib import durations, ltl, trajlog
from nwnlib import generate as gen
from nwnlib.cli import main
from nwnlib.core.env import EnvFileError, from_dict, load, shipped_path
from nwnlib.core.nwn import SystemNet
from nwnlib.data.cases import CASES, Case
from nwnlib.data.generate import LABEL_COLUMNS, GeneratorParams, LowLevelParams
from nwnlib.data.replay import replay

ENV = load("shopping_mall")
N, SEED = 40, 11
PAPER_CASES = {"forbidden_zone", "sequentiality", "mutual_exclusion", "conditional_access",
               "simultaneity", "recurrency", "low_level"}
# mutual_exclusion under renew: the start label y4 is observed in step 1 (sources count), which
# kills the branch G(!y3 & !y4); the other branch never reaches y5 in the mall (docs/design.md §4).
IMPOSSIBLE = {("mutual_exclusion", "renew")}
GRID = [(c, s) for s in ("post", "renew") for c in CASES if (c, s) not in IMPOSSIBLE]
MISSION_GRID = [(c, s) for c, s in GRID if CASES[c].kind == "mission"]
LOW_GRID = [(c, s) for c, s in GRID if CASES[c].kind == "low_level"]
ids = [f"{c}-{s}" for c, s in GRID]


@cache
def dataset(name: str, semantics: str) -> gen.Dataset:
    return gen.generate(name, N, SEED, params=GeneratorParams(semantics=semantics))


def observations(env, traj, semantics: str = "post") -> list[frozenset[str]]:
    """The observation trace of ``traj``, from the log and the environment only."""
    where = {r.id: r.start for r in env.robots}
    trace = []
    for step in traj:
        before = dict(where)
        for a in step:
            assert before[a.robot] == f"p{a.p_start}", f"r{a.robot} is not in p{a.p_start}"
            where[a.robot] = f"p{a.p_end}"
        seen = list(where.values()) if semantics == "post" else \
            [*before.values(), *(f"p{a.p_end}" for a in step)]
        trace.append(frozenset().union(*(env.labels(p) for p in seen)))
    return trace


def occupancies(env, traj):
    """Per step: (occupancy after the step, occupancy before + entering), as Counters."""
    where = {r.id: r.start for r in env.robots}
    out = []
    for step in traj:
        renew = Counter(where.values()) + Counter(f"p{a.p_end}" for a in step)
        for a in step:
            where[a.robot] = f"p{a.p_end}"
        out.append((Counter(where.values()), renew))
    return out


def nominal_capacity(ll: LowLevelParams) -> dict[str, int]:
    starts = {r.start for r in ENV.robots}
    return {p: ll.start_capacity if p in starts else ll.nominal_capacity for p in ENV.places}


@contextlib.contextmanager
def deadline(seconds: float):
    """Interrupt the block with TimeoutError after ``seconds`` (a hang fails instead of blocking)."""
    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_registry_holds_the_paper_cases():
    assert PAPER_CASES <= set(CASES)
    assert Counter(c.kind for c in CASES.values())["low_level"] == 1
    for name, c in CASES.items():
        assert c.name == name and c.kind in ("mission", "low_level")
        for formula in (c.normal_formula, c.spurious_formula):  # both parse and translate
            assert ltl.to_dfa(formula).n_states >= 2


# -- balance, columns, exact labels, replay --------------------------------------------------
@pytest.mark.parametrize(("name", "semantics"), GRID, ids=ids)
def test_balanced_with_label_columns(name, semantics):
    d = dataset(name, semantics)
    assert len(d.trajectories) == len(d.labels) == N
    assert Counter(r["label"] for r in d.labels) == {0: N // 2, 1: N // 2}
    for i, row in enumerate(d.labels):
        assert tuple(row) == LABEL_COLUMNS
        assert row["index"] == i and row["case"] == name and row["steps"] == len(d.trajectories[i])
    c = d.meta["counts"]
    assert (c["label_0"], c["label_1"], d.meta["semantics"]) == (N // 2, N // 2, semantics)


@pytest.mark.parametrize(("name", "semantics"), GRID, ids=ids)
def test_labels_agree_with_independent_trace(name, semantics):
    d, case = dataset(name, semantics), CASES[name]
    for traj, row in zip(d.trajectories, d.labels, strict=True):
        ok = ltl.holds(case.normal_formula, observations(ENV, traj, semantics))
        if case.kind == "low_level":  # every run follows the normal mission; anomalies are timing
            assert ok, row
        else:
            assert ok == (row["label"] == 0), row


@pytest.mark.parametrize(("name", "semantics"), GRID, ids=ids)
def test_every_run_replays_against_its_mission(name, semantics):
    d, case = dataset(name, semantics), CASES[name]
    by_mission: dict[str, list[int]] = {case.normal: [], case.spurious: []}
    for i, row in enumerate(d.labels):
        if row["source"] == "normal" or row["relabelled"]:
            by_mission[case.normal].append(i)
        if row["source"] == "spurious":  # relabelled runs: their own mission too
            by_mission[case.spurious].append(i)
    for mission, idx in by_mission.items():
        results = replay(ENV, mission, [d.trajectories[i] for i in idx], semantics=semantics)
        bad = [(idx[r.index], r.first_illegal_step, r.reason) for r in results if not r.accepted]
        assert not bad, (mission, bad[:3])


@pytest.mark.parametrize(("name", "semantics"), MISSION_GRID, ids=[f"{c}-{s}" for c, s in MISSION_GRID])
def test_relabelled_rows(name, semantics):
    d, case = dataset(name, semantics), CASES[name]
    relabelled = [(t, r) for t, r in zip(d.trajectories, d.labels, strict=True) if r["relabelled"]]
    for traj, row in relabelled:
        assert (row["label"], row["source"], row["variant"]) == (0, "spurious", "relabelled")
        assert ltl.holds(case.normal_formula, observations(ENV, traj, semantics))
    for row in d.labels:
        assert row["relabelled"] in (True, False)
        assert row["source"] == ("normal" if row["variant"] == "normal" else "spurious")
        if row["label"] == 1:
            assert (row["variant"], row["relabelled"]) == ("spurious", False)
    c = d.meta["counts"]
    assert c["relabelled_kept"] == len(relabelled) <= c["relabelled"]
    assert len(relabelled) <= int(N // 2 * GeneratorParams().relabelled_share)


def test_some_case_has_relabelled_rows():
    assert sum(dataset(c, s).meta["counts"]["relabelled_kept"] for c, s in MISSION_GRID) > 0


@pytest.mark.parametrize(("name", "semantics"), LOW_GRID, ids=[f"{c}-{s}" for c, s in LOW_GRID])
def test_low_level_anomalies(name, semantics):
    d, ll = dataset(name, semantics), LowLevelParams()
    nominal = nominal_capacity(ll)
    variants = Counter(r["variant"] for r in d.labels if r["label"] == 1)
    assert set(variants) == set(ll.variants) == {"slow", "fast", "slowdown", "crowding"}, variants
    ratios: dict[str, list[float]] = {"slow": [], "fast": [], "nominal": [], "slowdown": []}
    for traj, row in zip(d.trajectories, d.labels, strict=True):
        occ = occupancies(ENV, traj)
        over = [i for i, (post, _) in enumerate(occ) if any(n > nominal[p] for p, n in post.items())]
        if row["label"] == 0:
            assert (row["variant"], row["source"]) == ("normal", "normal")
        else:
            assert row["source"] == "normal" and row["variant"] in ll.variants
        if row["variant"] == "crowding":
            i, robot = row["violation_step"], row["anomalous_robot"]
            assert over and over[0] == i, (over, row)
            entered = [f"p{a.p_end}" for a in traj[i] if a.robot == robot]
            assert entered and occ[i][0][entered[0]] > nominal[entered[0]]
            continue
        assert not over, (row, over)  # nominal net: never over the nominal capacities
        if semantics == "renew":
            assert all(n <= nominal[p] for _, renew in occ for p, n in renew.items())
        for k, step in enumerate(traj):
            for a in step:
                r = float(a.duration) / ENV.duration(f"p{a.p_start}", f"p{a.p_end}")
                key = row["variant"] if a.robot == row["anomalous_robot"] else "nominal"
                if key == "slowdown" and k < row["violation_step"]:
                    key = "nominal"  # a mid-mission fault: nominal before the violation step
                ratios[key].append(r)
        moved = [i for i, st in enumerate(traj) if any(a.robot == row["anomalous_robot"] for a in st)]
        if row["variant"] in ("slow", "fast"):
            assert moved[0] == row["violation_step"]
        if row["variant"] == "slowdown":  # slowed after 1-3 nominal moves
            assert row["violation_step"] in moved[1:4], (moved, row)
    mean = {k: statistics.fmean(v) for k, v in ratios.items()}
    print(f"\n{semantics}: mean duration / nominal duration: {mean}")
    assert mean["slow"] > 1.2 and mean["fast"] < 0.8 and 0.9 < mean["nominal"] < 1.1
    assert mean["slowdown"] > 1.2


def test_mutual_exclusion_is_impossible_under_renew():
    with deadline(30), pytest.raises(ValueError, match="cannot be completed from the start"):
        gen.generate("mutual_exclusion", N, SEED, params=GeneratorParams(semantics="renew"))


# -- determinism ------------------------------------------------------------------------------
def digest(d: gen.Dataset) -> str:
    return hashlib.sha256((trajlog.dumps(d.trajectories) + repr(d.labels)).encode()).hexdigest()


def test_same_arguments_same_bytes_other_seed_other_bytes():
    a, b = (gen.generate("forbidden_zone", 20, 3) for _ in range(2))
    assert trajlog.dumps(a.trajectories) == trajlog.dumps(b.trajectories)
    assert a.labels == b.labels and a.meta == b.meta
    c = gen.generate("forbidden_zone", 20, 4)
    assert trajlog.dumps(c.trajectories) != trajlog.dumps(a.trajectories)
    assert [r["seed"] for r in c.labels] != [r["seed"] for r in a.labels]


def test_same_bytes_across_processes_and_hash_seeds():
    code = ("import hashlib; from nwnlib import generate as g, trajlog; d = g.generate("
            "'mutual_exclusion', 10, 5); print(hashlib.sha256((trajlog.dumps(d.trajectories) + "
            "repr(d.labels)).encode()).hexdigest())")
    here = digest(gen.generate("mutual_exclusion", 10, 5))
    for h in ("0", "1"):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                             env={**os.environ, "PYTHONHASHSEED": h}).stdout.strip()
        assert out == here


def test_write_read_round_trip(tmp_path):
    d = dataset("low_level", "post")
    d.write(tmp_path / "ds")
    back = trajlog.read_dataset(tmp_path / "ds")
    assert trajlog.dumps(back.trajectories) == trajlog.dumps(d.trajectories)
    assert (tmp_path / "ds" / "labels.csv").read_text().splitlines()[0] == ",".join(LABEL_COLUMNS)
    assert list(back.labels.columns) == list(LABEL_COLUMNS)
    assert back.labels.to_dict("records") == d.labels
    assert back.meta == json.loads(json.dumps(d.meta)) and back.y == [r["label"] for r in d.labels]


@pytest.mark.parametrize("name", ["forbidden_zone", "sequentiality", "low_level"])
def test_run_reproduced_from_its_seed(name):
    """``random.Random(seed)`` + ``simulate`` on the net of the row's mission gives the same run.

    Durations are compared too, so the generator's own duration function (``_Durations``, nominal
    x noise) is used: it draws from the same rng as the policy, so a different one would change
    the moves as well. Low-level: label-0 rows only, on the net with the nominal capacities."""
    p, case = GeneratorParams(), CASES[name]
    d = dataset(name, "post")
    duration = gen._Durations(ENV, None, p.noise_std).make()
    cap = nominal_capacity(p.low_level) if case.kind == "low_level" else None
    nets = {m: SystemNet(ENV, m, semantics="post", capacity=cap) for m in (case.normal, case.spurious)}
    rows = [r for r in d.labels if case.kind == "mission" or r["label"] == 0]
    assert {r["source"] for r in rows} == ({"normal"} if case.kind == "low_level" else
                                            {"normal", "spurious"})
    for row in rows:
        net = nets[case.normal if row["source"] == "normal" else case.spurious]
        run = gen.simulate(net, random.Random(row["seed"]), p.max_steps, duration)
        assert run.status == "accepted"
        again = gen._trajectory(ENV, run)
        assert trajlog.dumps([again]) == trajlog.dumps([d.trajectories[row["index"]]]), row


# -- bad input ---------------------------------------------------------------------------------
def mall(**changes) -> dict:
    data = yaml.safe_load(shipped_path("shopping_mall").read_text())
    data.update(changes)
    return data


def test_unknown_case_names_it():
    with pytest.raises(KeyError, match="no_such_case"):
        gen.generate("no_such_case", 4, 0)


@pytest.mark.parametrize("n", [0, 1, 3, 41, -2, True, 4.0])
def test_n_must_be_even_and_positive(n):
    with pytest.raises(ValueError, match="even integer"):
        gen.generate("forbidden_zone", n, 0)


def test_unsatisfiable_mission():
    with deadline(20), pytest.raises(ValueError, match="unsatisfiable"):
        gen.generate(Case("unsat", "F y1 & G !y1", "F y1", "never"), 4, 0)


def test_mission_impossible_in_the_environment_is_an_error_not_a_hang():
    # y5 (p1) is reachable only through y1 (p3) or y6 (p2)
    walled = Case("walled", "F y5 & G(!y1 & !y6)", "F y5", "cannot get in")
    with deadline(20), pytest.raises(ValueError, match="cannot be completed from the start"):
        gen.generate(walled, 4, 0)
    unguided = GeneratorParams(guided=False, max_steps=30, max_attempts_factor=2)
    with deadline(20), pytest.raises(RuntimeError, match="after 8 attempts"):
        gen.generate(walled, 4, 0, params=unguided)


def test_mission_over_unknown_proposition():
    with deadline(20), pytest.raises(ValueError, match="y11"):
        gen.generate(Case("ghost", "F y11", "F y1", "no such label"), 4, 0)


def test_start_over_capacity_in_the_environment():
    with pytest.raises(EnvFileError, match=r"team.*4 robots start in p9, over its capacity 2"):
        from_dict(mall(capacity={"default": 5, "p9": 2}), source="small_start.yaml")


def test_capacity_override_below_the_start_occupancy_is_rejected():
    # BUG: SystemNet validates capacity overrides (unknown place, < 1) but not against the initial
    # marking: with all 4 robots in p9, capacity {"p9": 2} gives a net whose initial state already
    # breaks its own GEF. The low_level case hits it with a team of 5 (start_capacity 4).
    with pytest.raises(ValueError, match="p9"):
        SystemNet(ENV, "F y5", capacity={"p9": 2})


def test_dataset_complete_on_the_last_allowed_attempt():
    # BUG (off by one): attempts() raises once its attempts are used up even when the last one
    # completed the half. Here, with n=2 and max_attempts_factor=1 (2 attempts per stream), the
    # normal stream's attempt 0 hits max_steps and attempt 1 is accepted: the dataset is complete.
    p = GeneratorParams(max_attempts_factor=1, max_steps=8)
    net = SystemNet(ENV, CASES["forbidden_zone"].normal, semantics=p.semantics)
    duration = gen._Durations(ENV, None, p.noise_std).make()
    status = [gen.simulate(net, random.Random(gen.run_seed(2, "forbidden_zone", "normal", a)),
                           p.max_steps, duration).status for a in (0, 1)]
    assert status == ["max_steps", "accepted"]
    d = gen.generate("forbidden_zone", 2, 2, params=p)
    assert [r["label"] for r in d.labels] == [0, 1]


def test_large_integer_durations_stay_readable():
    # BUG: with noise_std=0 an integer duration is written f"{x:g}", so 1000000 s becomes
    # "1e+06", which the log grammar (and so read_dataset) rejects.
    env = from_dict({"name": "corridor", "places": {"p1": ["a"], "p2": ["b"], "p3": ["c"]},
                     "moves": [["p1", "p2", 1000000], ["p1", "p3", 3]], "capacity": {"default": 1},
                     "team": {"robots": 1, "start": "p1"}})
    d = gen.generate(Case("far", "F b", "F c", "far away"), 2, 0, env=env,
                     params=GeneratorParams(noise_std=0))
    text = trajlog.dumps(d.trajectories)
    assert trajlog.dumps(trajlog.loads(text)) == text
    assert "r1(1000000):p1(a),p2(b)" in text


# -- duration tables ---------------------------------------------------------------------------
def table_moves(scale=(1.0,), skip=()):
    return [{"p_start": ENV.place_id(a), "p_end": ENV.place_id(b), "samples": [s * f for f in scale]}
            for a, b, s in ENV.directed_moves() if (a, b) not in skip]


@pytest.mark.parametrize(("content", "key"), [
    ("{\"moves\": [", "invalid JSON"),
    ("{}", "moves: missing required key"),
    (json.dumps({"moves": [{"p_start": 9, "p_end": 6}]}), "moves[0].samples: missing required key"),
    (json.dumps({"moves": [{"p_end": 6, "samples": [1]}]}), "moves[0].p_start: missing required key"),
    (json.dumps({"moves": [{"p_start": 9, "p_end": 6, "samples": [5, 5.5, -1]}]}),
     "moves[0].samples[2]: expected a finite duration >= 0"),
])
def test_duration_table_errors_name_file_and_key(tmp_path, content, key):
    f = tmp_path / "table.json"
    f.write_text(content)
    with pytest.raises(durations.DurationTableError) as info:
        durations.load(f)
    assert str(info.value).startswith(f"{f}: ") and key in str(info.value)


def test_duration_table_missing_a_move(tmp_path):
    f = tmp_path / "table.json"
    f.write_text(json.dumps({"environment": "shopping_mall", "moves": table_moves(skip={("p9", "p6")})}))
    with pytest.raises(ValueError, match=r"lacks the moves p9->p6 of environment 'shopping_mall'"):
        gen.generate("forbidden_zone", 4, 0, durations=durations.load(f))


def test_durations_drawn_from_the_table(tmp_path):
    f = tmp_path / "table.json"
    f.write_text(json.dumps({"environment": "shopping_mall", "profile": "x2x3",
                             "moves": table_moves(scale=(2.0, 3.0))}))
    table = durations.load(f)
    ll = LowLevelParams()
    for name in ("forbidden_zone", "low_level"):
        d = gen.generate(name, 20, 1, durations=table)
        assert d.meta["durations"]["profile"] == "x2x3"
        drawn = Counter()
        for traj, row in zip(d.trajectories, d.labels, strict=True):
            f = {"slow": ll.slow_factor, "fast": ll.fast_factor,
                 "slowdown": ll.slow_factor}.get(row["variant"], 1.0)
            for i, a in ((i, a) for i, step in enumerate(traj) for a in step):
                s = ENV.duration(f"p{a.p_start}", f"p{a.p_end}")
                late = row["variant"] != "slowdown" or i >= row["violation_step"]
                k = f if a.robot == row["anomalous_robot"] and late else 1.0
                allowed = {round(m * s * k, 2) for m in (2.0, 3.0)}
                assert float(a.duration) in allowed, (a, allowed)
                drawn[round(float(a.duration) / (s * k))] += 1
        assert set(drawn) == {2, 3}  # both samples are used


# -- CLI ---------------------------------------------------------------------------------------
def test_cli_generate_then_replay(tmp_path, capsys):
    out = tmp_path / "fz"
    assert main(["generate", "--case", "forbidden_zone", "--n", "20", "--seed", "1", "--quiet",
                 "--out", str(out)]) == 0
    d = trajlog.read_dataset(out)
    assert len(d.trajectories) == 20 and sorted(d.y) == [0] * 10 + [1] * 10
    assert d.meta["case"] == "forbidden_zone"
    capsys.readouterr()
    assert main(["replay", "--env", "shopping_mall", "--mission", CASES["forbidden_zone"].normal,
                 str(out / "trajectories.txt")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "index,accepted,first_illegal_step,reason" and len(lines) == 21
    rows = [line.split(",", 3) for line in lines[1:]]
    assert [int(r[0]) for r in rows] == list(range(20))
    assert [int(r[1]) for r in rows] == [1 - y for y in d.y]  # label-1 runs violate the normal mission
    assert all(r[2] == "-1" and r[3] == "" for r in rows if r[1] == "1")


def test_cli_cases_lists_every_case(capsys):
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for name, c in CASES.items():
        assert f"{name}  ({c.kind})" in out and c.normal in out
    assert PAPER_CASES <= set(CASES)


def test_cli_unknown_case(tmp_path, capsys):
    assert main(["generate", "--case", "nope", "--n", "4", "--seed", "0", "--quiet",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error:") and "'nope'" in err
    assert not (tmp_path / "x").exists()


# -- distribution beside the authors' data -------------------------------------------------------
AUTHORS = {  # NOTES.md: recovered normal missions; authors' mean normal lengths (steps)
    "Dataset1": ("F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)", 8.5),
    "Dataset2": ("F(y3 & F(y2 & F(y6 & F(y5 & F y1)))) & G(!y10 & !y9 & !y8 & !y7) & G(y1 -> y5)", 12.6),
    "Dataset3": ("F(y8 & y7 & y9 & y10)", 6.9),
}


def test_mean_lengths_under_renew_beside_the_authors():
    p = GeneratorParams(semantics="renew")
    duration = gen._Durations(ENV, None, p.noise_std).make()
    print()
    for name, (mission, theirs) in AUTHORS.items():
        net = SystemNet(ENV, mission, semantics="renew")
        runs = [gen.simulate(net, random.Random(s), p.max_steps, duration) for s in range(200)]
        lengths = [len(r.steps) for r in runs if r.status == "accepted"]
        ours = statistics.fmean(lengths)
        print(f"{name}: ours {ours:.2f} steps (median {statistics.median(lengths)}, "
              f"{len(lengths)}/200 accepted), authors {theirs}")
        assert len(lengths) >= 190
        assert 2 <= ours <= 60 and min(lengths) >= 1
