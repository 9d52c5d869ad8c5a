"""The replay validator (``nwnlib.data.replay``) on the authors' published logs and on hand-made ones.

The samples in ``tests/data/authors/`` are unchanged whole-trajectory excerpts of the authors'
ShoppingMall files (provenance and sha256 in ``tests/data/README.md``). The missions are the ones
recovered from the authors' nets (``data/authors/NOTES.md``): under the ``renew``
observation rule every sample replays 100 % against the mission that produced it.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest

from nwnlib import ltl, trajlog
from nwnlib.core.env import from_dict, load
from nwnlib.core.nwn import SystemNet
from nwnlib.data.replay import replay, replay_one, to_csv_rows

DATA = Path(__file__).parent / "data"
AUTHORS = DATA / "authors"
SOURCE = Path(__file__).resolve().parents[1] / "data" / "authors" / "ShoppingMall"   # vendored
ENV = load("shopping_mall")

PHI = "G(!y7 & !y8 & !y9 & !y10)"
D4 = "F((y9 | y7) & F(y5 & y6)) & G !y3"
MISSIONS = {  # file: (normal mission, spurious mission), NOTES.md "Missions behind the files"
    "Dataset1": ("F(y8 & F(y7 & F y5)) & G(!y10 & !y9 & !y6)", "F(y8 & F(y7 & F y5))"),
    "Dataset2": ("F(y3 & F(y2 & F(y6 & F(y5 & F y1)))) & G(!y10 & !y9 & !y8 & !y7) & G(y1 -> y5)",
                 "F(y3 & F(y1 & F(y5 & F(y6 & F y2)))) & G(!y10 & !y9 & !y8 & !y7) & G(y2 -> y6)"),
    "Dataset3": ("F(y8 & y7 & y9 & y10)", "F y8 & F y7 & F y9 & F y10"),
    "Dataset6": (f"F(y5 | y6) & G !(y5 & y6) & {PHI}", f"F(y4 & y5) & {PHI}"),
}
D4_SPURIOUS = {"spuriousA": D4.replace("(y9 | y7)", "(y9 & y7)"),  # variant A: both branches
               "spuriousB": D4.replace("(y9 | y7)", "y7")}          # variant B: one branch forced
assert D4_SPURIOUS == {"spuriousA": "F((y9 & y7) & F(y5 & y6)) & G !y3",
                       "spuriousB": "F(y7 & F(y5 & y6)) & G !y3"}


def sample_mission(path: Path) -> tuple[str, str, str]:
    """(normal mission, the mission the sample was generated from, segment) of a sample file."""
    name, segment, _ = path.stem.split("_")
    if name == "Dataset4":
        return D4, D4 if segment == "normal" else D4_SPURIOUS[segment], segment
    normal, spurious = MISSIONS[name]
    return normal, normal if segment == "normal" else spurious, segment


SAMPLES = sorted(AUTHORS.glob("Dataset*_*_*-*.txt"))


def readme_table() -> dict[str, tuple[int, int, str]]:
    """sample name -> (trajectories, bytes, sha256) from the README's replay-samples section."""
    text = (DATA / "README.md").read_text(encoding="utf-8")
    section = text.split("## Published-data replay samples", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `authors/([^`]+)` \| [^|]+ \| (\d+) \| (\d+) \| `([0-9a-f]{64})` \|$",
                      section, flags=re.M)
    return {name: (int(n), int(size), sha) for name, n, size, sha in rows}


def test_samples_present_and_recorded():
    names = {p.name for p in SAMPLES}
    assert len(names) == 11
    assert {n.split("_")[0] for n in names} == {"Dataset1", "Dataset2", "Dataset3", "Dataset4", "Dataset6"}
    assert sum(p.stat().st_size for p in SAMPLES) < 400_000
    table = readme_table()
    assert set(table) == names
    for p in SAMPLES:
        data = p.read_bytes()
        n, size, sha = table[p.name]
        assert (len(trajlog.loads(data.decode())), len(data), hashlib.sha256(data).hexdigest()) == \
            (n, size, sha), p.name
        assert data.endswith(b")\n\n") and b"\n\n\n" not in data  # whole blocks, authors' layout


def test_samples_are_unchanged_slices_of_the_source():
    """Each sample is a block-aligned slice of its (vendored) file."""
    import gzip

    for p in SAMPLES:
        data = gzip.decompress((SOURCE / f"{p.stem.split('_')[0]}.txt.gz").read_bytes())
        blocks = [b + b"\n\n" for b in data[:-2].split(b"\n\n")]
        a, b = map(int, p.stem.split("_")[2].split("-"))
        assert b"".join(blocks[a:b + 1]) == p.read_bytes(), p.name


# -- the published data under the two observation rules --------------------------------------
@pytest.mark.parametrize("path", SAMPLES, ids=[p.stem for p in SAMPLES])
def test_renew_accepts_every_published_trajectory(path):
    _, mission, _ = sample_mission(path)
    trajectories = trajlog.read(path)
    results = replay(ENV, mission, trajectories, semantics="renew")
    bad = [(r.index, r.first_illegal_step, r.reason) for r in results if not r.accepted]
    assert len(results) == 50 and not bad, bad[:3]
    assert [len(r.observations) for r in results] == [len(t) for t in trajectories]


def test_post_semantics_rejects_some_published_trajectories():
    """The authors' Renew nets observe the movers' *sources* as well as their destinations, and
    check capacity before the sources are freed. Under ``post`` only the places after the step
    count, so a step where one robot *moves* between two labels no longer shows both: Dataset4's
    ``F(y5 & y6)`` is met in the authors' runs mostly by a robot crossing p1 (y5) <-> p2 (y6);
    Dataset2's ``G(y1 -> y5)`` holds there because the robot entering p3 (y1) leaves p1 (y5) in
    that very step, and breaks under post; Dataset3's ``F(y8 & y7 & y9 & y10)`` is met at a step
    where some robot is just leaving one of those places."""
    rates = {}
    for path in SAMPLES:
        _, mission, _ = sample_mission(path)
        results = replay(ENV, mission, trajlog.read(path), semantics="post")
        rates[path.stem] = sum(r.accepted for r in results)
    print("\npost semantics, accepted of 50:", rates)
    assert rates["Dataset3_normal_0-49"] < 25
    assert rates["Dataset2_normal_0-49"] < 50 and rates["Dataset4_normal_0-49"] < 50
    assert sum(rates.values()) < 50 * len(SAMPLES)


def test_published_label_noise_in_the_samples():
    """Spurious-segment runs that satisfy the NORMAL mission (NOTES.md "Known label noise"):
    every Dataset4 one, no Dataset2 one."""
    satisfied = {}
    for path in SAMPLES:
        normal, mission, segment = sample_mission(path)
        results = replay(ENV, mission, trajlog.read(path), semantics="renew")
        dfa = ltl.to_dfa(normal)
        satisfied[path.stem] = sum(ltl.monitor(dfa, r.observations).satisfied for r in results)
    print("\nsatisfy the normal mission, of 50:", satisfied)
    for stem, n in satisfied.items():
        if "normal" in stem or stem.startswith("Dataset4"):
            assert n == 50, stem
    assert satisfied["Dataset2_spurious_1000-1049"] == 0
    assert 0 < satisfied["Dataset1_spurious_1000-1049"] < 50


def test_some_published_runs_go_on_after_satisfaction():
    path = AUTHORS / "Dataset1_normal_0-49.txt"
    normal, _, _ = sample_mission(path)
    trajectories = trajlog.read(path)
    strict = replay(ENV, normal, trajectories, semantics="renew", strict_end=True)
    late = [r for r in strict if not r.accepted]
    assert 0 < len(late) < 25  # NOTES.md: about one run in eight
    for r in late:
        assert r.reason == "the run goes on after the mission is satisfied"
        assert 0 < r.first_illegal_step < len(trajectories[r.index])


# -- hand-made logs --------------------------------------------------------------------------
OK1 = "r1(5):p9(y4),p6(y3)"          # r1: p9 -> p6
OK2 = "r1(9):p6(y3),p3(y1)"          # r1: p6 -> p3
MISSION = "F(y1 & F(y2 & F y3))"

MALFORMED = [  # id, log lines, mission, first_illegal_step, reason fragment
    ("move-not-in-robot-net", [OK1, "r1(8):p6(y3),p8(y8)"], MISSION, 1,
     "robot r1 has no move p6 -> p8 in its robot net"),
    ("wrong-start-place", [OK1, "r1(6):p9(y4),p8(y8)"], MISSION, 1, "robot r1 is in p6, not p9"),
    ("wrong-start-at-step-0", ["r2(7):p3(y1),p4(y2)"], MISSION, 0, "robot r2 is in p9, not p3"),
    ("wrong-end-labels", [OK1, "r1(9):p6(y3),p3(y2)"], MISSION, 1,
     "r1: the log labels p3 {y2}, the environment {y1}"),
    ("wrong-start-labels", ["r1(5):p9(y8),p6(y3)"], MISSION, 0,
     "r1: the log labels p9 {y8}, the environment {y4}"),
    ("robot-moves-twice", [OK1 + "-" + OK2], MISSION, 0, "robot r1 moves twice in one step"),
    ("unknown-robot", [OK1, "r5(5):p9(y4),p6(y3)"], MISSION, 1, "unknown robot r5 (team: r1, r2, r3, r4)"),
    ("unknown-place", ["r1(5):p9(y4),p11(y4)"], MISSION, 0, "r1: unknown end place p11"),
    ("enters-a-trap", [OK1, "r2(6):p9(y4),p8(y8)"], "F y1 & G !y8", 1,
     "the observation {y3,y4,y8} enables no spec transition"),
    ("ends-unaccepted", [OK1, OK2], MISSION, -1, "not an accepting state"),
]


@pytest.mark.parametrize(("lines", "mission", "step", "reason"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
@pytest.mark.parametrize("semantics", ["post", "renew"])
def test_malformed_trajectory(lines, mission, step, reason, semantics):
    good = trajlog.loads(f"{OK1}\n{OK2}\nr1(8):p3(y1),p4(y2)-r2(5):p9(y4),p6(y3)\n")[0]
    bad = trajlog.loads("\n".join(lines) + "\n")[0]
    results = replay(ENV, mission, [good, bad, good], semantics=semantics)
    assert [r.index for r in results] == [0, 1, 2]
    assert results[0].accepted and results[2].accepted
    r = results[1]
    assert not r.accepted and r.first_illegal_step == step and reason in r.reason, r
    assert len(r.observations) == (len(bad) if step == -1 else step)  # the legal prefix


def test_empty_trajectory_is_rejected():
    r = replay_one(SystemNet(ENV, MISSION, guided=False), ())
    assert (r.accepted, r.first_illegal_step, r.reason) == (False, 0, "empty trajectory")


def test_strict_end_rejects_steps_after_satisfaction():
    log = f"{OK1}\n{OK2}\nr1(8):p3(y1),p4(y2)-r2(5):p9(y4),p6(y3)\nr2(9):p6(y3),p3(y1)\n\n"
    t = trajlog.loads(log)
    (lax,) = replay(ENV, MISSION, t)
    (strict,) = replay(ENV, MISSION, t, strict_end=True)
    assert (lax.accepted, lax.first_illegal_step, len(lax.observations)) == (True, -1, 4)
    assert (strict.accepted, strict.first_illegal_step) == (False, 3)
    assert strict.reason == "the run goes on after the mission is satisfied"
    (exact,) = replay(ENV, MISSION, [t[0][:3]], strict_end=True)
    assert exact.accepted


def test_observations_follow_the_semantics():
    t = trajlog.loads(f"{OK1}-r2(6):p9(y4),p8(y8)\n{OK2}\n")
    (post,) = replay(ENV, "F y1", t, semantics="post")
    (renew,) = replay(ENV, "F y1", t, semantics="renew")
    assert post.observations == (frozenset({"y3", "y8", "y4"}), frozenset({"y1", "y8", "y4"}))
    assert renew.observations == (frozenset({"y4", "y3", "y8"}), frozenset({"y3", "y1", "y8", "y4"}))


def test_capacity_depends_on_the_semantics():
    """Two robots swap the places of a capacity-1 corridor: legal when capacity counts the
    occupancy after the step (post), illegal when the sources are not freed (renew)."""
    env = from_dict({"name": "corridor", "places": {"p1": ["a"], "p2": ["b"]},
                     "moves": [["p1", "p2", 3]], "capacity": {"default": 1},
                     "team": {"robots": 2, "start": {"r1": "p1", "r2": "p2"}}})
    t = trajlog.loads("r1(3):p1(a),p2(b)-r2(3):p2(b),p1(a)\n")
    (post,) = replay(env, "F(a & b)", t, semantics="post")
    (renew,) = replay(env, "F(a & b)", t, semantics="renew")
    assert post.accepted
    assert (renew.accepted, renew.first_illegal_step) == (False, 0)
    assert "would hold 2 robots (before + entering), over its capacity 1" in renew.reason
    crowd = trajlog.loads("r1(3):p1(a),p2(b)\n")
    (over,) = replay(env, "F b", crowd, semantics="post")
    assert "p2 would hold 2 robots (after the step), over its capacity 1" in over.reason


def test_csv_rows():
    t = trajlog.loads(f"{OK1}\n\nr9(1):p9(y4),p6(y3)\n")
    rows = to_csv_rows(replay(ENV, "F y3", t))
    assert rows == ["index,accepted,first_illegal_step,reason", "0,1,-1,",
                    '1,0,0,"unknown robot r9 (team: r1, r2, r3, r4)"']
