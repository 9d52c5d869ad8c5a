"""The low-level simulator (docs/design.md §8): OMPL planning, VMAS execution with the step barrier,
duration tables, failures, rendering, the VMAS scenario, the ``simulate`` command, and the
generator's use of measured tables.

Runtime: the 30 mall moves are planned once per process (``Simulator`` caches planners at module
level); the duration tables use 2 repeats and 1 traffic robot; four planner subprocesses run at
once for the determinism checks. ``torch`` runs on one thread (DEPENDENCIES.md).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from PIL import Image

from nwnlib import durations, trajlog
from nwnlib.cli import main
from nwnlib.core.env import from_dict, load, shipped_path
from nwnlib.data.generate import GeneratorParams, generate
from nwnlib.lowlevel import SimulationParams, profile
from nwnlib.lowlevel.planner import Planner, PlanningError, path_length
from nwnlib.lowlevel.render import render_gif
from nwnlib.lowlevel.simulate import SimulationFailure, Simulator, duration_table
from nwnlib.lowlevel.world import MallScenario

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]
AUTHORS_LOG = ROOT / "tests" / "data" / "authors" / "Dataset1_first300.txt"
P = SimulationParams()
TABLE_PARAMS = dataclasses.replace(P, traffic=1)  # small traffic for the duration tables
REPEATS = 2
# tolerances
SEGMENT_STEP = 0.001          # the test's own dense wall check: a point every 1 mm
WALL_SLACK = 0.005            # recorded robots may touch a wall by at most 5 mm (VMAS soft contacts)
ROBOT_SLACK = 0.005           # ... and each other by at most 5 mm
HOLD_TOL = 0.05               # a robot waiting for the barrier moves less than this (pushes only)
PUSH_TOL = 0.10               # any holder, pushed by arriving robots, stays this close (< 1/3 of the
                              # shortest move, 0.32 m): it does not leave its place
# single robot, no traffic: duration / (route length / max_speed) within [1.0, 1.6] for the named
# moves (acceleration, corner cutting and the final approach to the parking slot add time), and
# within [1.0, 2.0] with at most 3 s overhead for every move (the short moves p1<->p3, p2<->p4
# carry a larger share of fixed approach time)
RATIO_MIN, RATIO_MAX = 1.0, 1.6
RATIO_MAX_ALL, OVERHEAD_MAX_ALL = 2.0, 3.0
SINGLE_MOVES = [("p9", "p6"), ("p1", "p2"), ("p3", "p5")]


# -- helpers -----------------------------------------------------------------------------------
def box_distance(points: np.ndarray, walls) -> np.ndarray:
    """Distance of every point ``(..., 2)`` to every box ``(W, 4)``: ``(..., W)``."""
    boxes = np.asarray(walls, float).reshape(-1, 4)
    pts = np.asarray(points, float)[..., None, :]
    nearest = np.clip(pts, boxes[:, :2], boxes[:, 2:])
    return np.linalg.norm(pts - nearest, axis=-1)


def dense(p, q, step: float = SEGMENT_STEP) -> np.ndarray:
    """Points every ``step`` metres from ``p`` to ``q`` (both ends included)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    n = max(2, int(math.ceil(np.linalg.norm(q - p) / step)) + 1)
    return p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)


def mall_dict() -> dict:
    return yaml.safe_load(shipped_path("shopping_mall").read_text(encoding="utf-8"))


def movers(step, env) -> list[int]:
    index = {r.id: i for i, r in enumerate(env.robots)}
    return [index[a.robot] for a in step]


# -- fixtures ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def env():
    return load("shopping_mall")


@pytest.fixture(scope="module")
def sim(env):
    s = Simulator(env, P, seed=0)
    s.planner.plan_all()  # the reproducible planning order, before anything plans lazily
    return s


@pytest.fixture(scope="module")
def paths(sim):
    return sim.planner.plan_all()


@pytest.fixture(scope="module")
def traj3():
    traj = trajlog.read(AUTHORS_LOG)[0][:3]
    assert [len(s) for s in traj] == [2, 3, 2]
    return traj


@pytest.fixture(scope="module")
def recorded(sim, traj3):
    return sim.execute(traj3, record=True)


@pytest.fixture(scope="module")
def single_runs(env, sim):
    """Every directed move by a single robot (no traffic) from its start place's goal point to the
    destination's goal point, under each profile: {profile: (moves, lengths, arrival times)}."""
    sim0 = Simulator(env, dataclasses.replace(P, traffic=0), seed=0)
    moves = [(a, b) for a, b, _ in env.directed_moves()]
    starts, routes = [], []
    for a, b in moves:
        start = np.array(env.goal(a), float)
        route = sim0.route(start, a, b, sim0.slots[b][0])
        assert np.array_equal(route[0], start) and np.array_equal(route[-1], env.goal(b))
        starts.append(start[None])
        routes.append([route])
    lengths = np.array([path_length(r[0]) for r in routes])
    out = {}
    for name in ("nominal", "slow", "fast"):
        arrival = sim0.run(np.array(starts), routes, [profile(name, sim0.p)])[:, 0]
        out[name] = (moves, lengths, arrival)
    return out


@pytest.fixture(scope="module")
def tables(env, sim):
    """Duration tables of the mall, traffic 1, 2 repeats: nominal/slow/fast with seed 0, nominal
    again with seed 0, nominal with seed 1."""
    out = {name: duration_table(env, TABLE_PARAMS, 0, name, repeats=REPEATS)
           for name in ("nominal", "slow", "fast")}
    out["nominal_again"] = duration_table(env, TABLE_PARAMS, 0, "nominal", repeats=REPEATS)
    out["seed1"] = duration_table(env, TABLE_PARAMS, 1, "nominal", repeats=REPEATS)
    return out


PLAN_SCRIPT = """
import json, sys
from nwnlib.core.env import load
seed, first = int(sys.argv[1]), sys.argv[2:]
env = load("shopping_mall")
if first:  # plan as Simulator.execute does: lazily, in the order a trajectory asks
    import numpy as np
    from nwnlib.lowlevel.simulate import Simulator
    sim = Simulator(env, seed=seed)
    for move in first:
        a, b = move.split(",")
        sim.route(np.array(env.goal(a)), a, b, sim.slots[b][0])
    planner = sim.planner
else:
    from nwnlib.lowlevel.params import SimulationParams
    from nwnlib.lowlevel.planner import Planner
    p = SimulationParams()
    planner = Planner(env, p.robot_radius, p.clearance, p.planner_iterations, seed)
print(json.dumps({f"{a}->{b}": v.tolist() for (a, b), v in planner.plan_all().items()}))
"""


@pytest.fixture(scope="module")
def fresh_plans():
    """All 30 mall paths planned in fresh processes (run at once): seed 0 twice, and seed 0
    after the Simulator was first asked for a route of p9 -> p10."""
    runs = {"a": ["0"], "b": ["0"], "lazy": ["0", "p9,p10"]}
    envvars = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = {k: subprocess.Popen([sys.executable, "-c", PLAN_SCRIPT, *args], cwd=ROOT, env=envvars,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, args in runs.items()}
    out = {}
    for k, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=180)
        assert proc.returncode == 0, stderr[-2000:]
        out[k] = json.loads(stdout.strip().splitlines()[-1])
    return out


# -- 1. planner --------------------------------------------------------------------------------
def test_planner_paths_join_goal_points_and_keep_off_walls(env, sim, paths):
    walls = env.geometry.walls
    r = P.robot_radius
    assert set(paths) == {(a, b) for a, b, _ in env.directed_moves()} and len(paths) == 30
    for (a, b), path in paths.items():
        path = np.asarray(path)
        assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2, (a, b)
        assert np.all(np.isfinite(path)), (a, b)
        np.testing.assert_allclose(path[0], env.goal(a), atol=1e-9, err_msg=f"{a}->{b} start")
        np.testing.assert_allclose(path[-1], env.goal(b), atol=1e-9, err_msg=f"{a}->{b} end")
        pts = np.concatenate([dense(u, v) for u, v in zip(path[:-1], path[1:], strict=True)])
        gap = box_distance(pts, walls).min()
        assert gap >= r, f"{a}->{b}: a point of the path is {gap:.4f} m from a wall (< {r})"
        x0, y0, x1, y1 = env.geometry.bounds
        assert np.all((pts[:, 0] >= x0 + r) & (pts[:, 0] <= x1 - r)
                      & (pts[:, 1] >= y0 + r) & (pts[:, 1] <= y1 - r)), (a, b)
        straight = float(np.linalg.norm(np.subtract(env.goal(b), env.goal(a))))
        assert path_length(path) >= straight - 1e-9, (a, b)
        if len(path) > 2:  # a detour only where the straight line would touch the inflated walls
            assert box_distance(dense(path[0], path[-1]), walls).min() < r + P.clearance, (a, b)
    # the planner reuses its paths
    assert sim.planner.path("p9", "p8") is paths[("p9", "p8")]


def test_planner_same_seed_same_paths_in_fresh_processes(fresh_plans):
    a, b = fresh_plans["a"], fresh_plans["b"]
    assert len(a) == 30
    assert a == b
    assert sum(len(v) > 2 for v in a.values()) >= 10  # most moves were planned by RRT*


def test_planner_paths_do_not_depend_on_the_order_moves_are_asked(fresh_plans):
    """A fresh Simulator (seed 0) that first routes p9 -> p10 (as executing a trajectory starting
    with that move does) must plan the same paths as one that plans all moves in order."""
    a, lazy = fresh_plans["a"], fresh_plans["lazy"]
    differ = sorted(k for k in a if a[k] != lazy[k])
    assert differ == [], f"paths differ for {differ}"


def test_goal_point_in_a_wall_is_a_planning_error():
    data = mall_dict()
    data["geometry"]["goals"]["y3"] = [0.0, 0.575]  # inside the wall [-0.35, 0.55, 0.35, 0.60]
    bad = from_dict(data, source="moved_goal.yaml")
    with pytest.raises(PlanningError, match="p6"):
        Planner(bad, P.robot_radius, P.clearance, P.planner_iterations)
    with pytest.raises(PlanningError, match="p6"):
        Simulator(bad, P)
    data["geometry"]["goals"]["y3"] = [0.0, 0.53]  # free, but 2 cm from that wall's face
    with pytest.raises(PlanningError, match="p6"):
        Planner(from_dict(data), P.robot_radius, P.clearance, P.planner_iterations)


# -- 2. single moves ---------------------------------------------------------------------------
def test_single_robot_duration_close_to_length_over_speed(single_runs):
    moves, lengths, arrival = single_runs["nominal"]
    ratio = arrival / (lengths / P.max_speed)
    assert np.all(np.isfinite(arrival)) and np.all(arrival > 0)
    named = {m: (lengths[moves.index(m)], arrival[moves.index(m)], ratio[moves.index(m)])
             for m in SINGLE_MOVES}
    for m, (length, t, q) in named.items():
        assert RATIO_MIN <= q <= RATIO_MAX, f"{m}: {t:.2f} s for {length:.3f} m (ratio {q:.3f})"
    for m, length, t, q in zip(moves, lengths, arrival, ratio, strict=True):
        assert RATIO_MIN <= q <= RATIO_MAX_ALL, f"{m}: {t:.2f} s for {length:.3f} m (ratio {q:.3f})"
        assert t - length / P.max_speed <= OVERHEAD_MAX_ALL, m
    # reverse moves along the same corridor take about as long
    assert abs(named[("p9", "p6")][1] - arrival[moves.index(("p6", "p9"))]) < 1.0


def test_single_robot_profiles_order_durations(single_runs):
    moves, lengths, nominal = single_runs["nominal"]
    slow, fast = single_runs["slow"][2], single_runs["fast"][2]
    for m, s, n, f in zip(moves, slow, nominal, fast, strict=True):
        assert s > n > f, f"{m}: slow {s}, nominal {n}, fast {f}"
    for name, t in (("slow", slow), ("fast", fast)):
        assert np.all(t >= lengths / profile(name, P).max_speed), name


# -- 3. the step barrier ---------------------------------------------------------------------
def test_execute_steps_follow_each_other(recorded, traj3):
    ex = recorded
    assert len(ex.durations) == len(ex.step_start) == len(ex.step_end) == len(traj3)
    assert ex.step_start[0] == 0.0
    for k, step in enumerate(traj3):
        ds = ex.durations[k]
        assert len(ds) == len(step)
        assert all(math.isfinite(d) and d > 0 for d in ds), ds
        assert ex.step_end[k] - ex.step_start[k] == pytest.approx(max(ds), abs=1e-9)
        if k + 1 < len(traj3):
            assert ex.step_start[k + 1] == ex.step_end[k]
    assert all(math.isfinite(t) for t in ex.step_start + ex.step_end)


def test_execute_recording_shows_the_barrier(env, sim, recorded, traj3):
    ex = recorded
    pos = np.asarray(ex.positions)                                        # (T, N, 2)
    sof = np.asarray(ex.step_of_frame)
    assert pos.shape == (len(sof), env.n_robots, 2) and np.all(np.isfinite(pos))
    assert list(sof) == sorted(sof) and set(sof) == set(range(len(traj3)))
    for k, step in enumerate(traj3):
        frames = np.flatnonzero(sof == k)
        assert len(frames) == round((ex.step_end[k] - ex.step_start[k]) / P.dt) + 1
        first, last = frames[0], frames[-1]
        moving = movers(step, env)
        # every mover is at a parking slot of its destination at the frame of its arrival, and
        # still there when the step ends
        for i, a, d in zip(moving, step, ex.durations[k], strict=True):
            slots = sim.slots[f"p{a.p_end}"]
            for f in (first + round(d / P.dt), last):
                gap = np.linalg.norm(slots - pos[f, i], axis=1).min()
                assert gap < P.goal_tol, f"step {k}: r{a.robot} is {gap:.3f} m from p{a.p_end}'s slots"
        # robots that do not move in step k stay in their place (arriving robots may push them);
        # the movers of step k+1 among them do not leave before every mover of step k arrived
        following = set(movers(traj3[k + 1], env)) if k + 1 < len(traj3) else set()
        for i in set(range(env.n_robots)) - set(moving):
            drift = np.linalg.norm(pos[frames, i] - pos[first, i], axis=1).max()
            tol = HOLD_TOL if i in following else PUSH_TOL
            assert drift < tol, f"step {k}: holder r{env.robots[i].id} drifted {drift:.3f} m"
        if k + 1 < len(traj3):
            nxt = np.flatnonzero(sof == k + 1)[0]
            assert nxt == last + 1
            for i in movers(traj3[k + 1], env):
                assert np.linalg.norm(pos[nxt, i] - pos[last, i]) < HOLD_TOL


def test_execute_robots_keep_off_walls_and_each_other(env, recorded):
    pos = np.asarray(recorded.positions)
    r = P.robot_radius
    gap = box_distance(pos, env.geometry.walls).min()
    assert gap >= r - WALL_SLACK, f"a robot centre came {gap:.4f} m from a wall"
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    iu = np.triu_indices(env.n_robots, 1)
    closest = d[:, iu[0], iu[1]].min()
    assert closest >= 2 * r - ROBOT_SLACK, f"robot centres came {closest:.4f} m apart"


def test_execute_recorded_positions_are_continuous(env, recorded):
    """No robot jumps between two recorded frames: each moves at most max_speed * dt (+1 mm)."""
    pos = np.asarray(recorded.positions)
    jump = np.linalg.norm(np.diff(pos, axis=0), axis=-1)                 # (T-1, N)
    f, i = np.unravel_index(jump.argmax(), jump.shape)
    assert jump.max() <= P.max_speed * P.dt + 1e-3, (
        f"r{env.robots[i].id} jumps {jump.max():.4f} m between frames {f} and {f + 1} "
        f"(steps {recorded.step_of_frame[f]} and {recorded.step_of_frame[f + 1]})")


def test_execute_recording_does_not_change_durations(sim, recorded, traj3):
    plain = sim.execute(traj3)
    assert plain.durations == recorded.durations
    assert plain.step_end == recorded.step_end


# -- 4. duration tables ------------------------------------------------------------------------
def test_duration_table_covers_every_move(env, tables):
    moves = {(env.place_id(a), env.place_id(b)) for a, b, _ in env.directed_moves()}
    for name in ("nominal", "slow", "fast", "seed1"):
        t = tables[name]
        assert set(t.moves) == moves and len(t.moves) == 30, name
        for m in t.moves.values():
            assert len(m.samples) == REPEATS, (name, m)
            assert all(math.isfinite(x) and x > 0 for x in m.samples), (name, m)
            assert m.mean == pytest.approx(sum(m.samples) / len(m.samples))


def test_duration_table_profiles_order_means(tables):
    nom, slow, fast = tables["nominal"], tables["slow"], tables["fast"]
    for key in nom.moves:
        assert slow.mean(*key) > nom.mean(*key) > fast.mean(*key), (
            key, slow.get(*key).samples, nom.get(*key).samples, fast.get(*key).samples)


def test_duration_table_is_determined_by_its_seed(tables):
    assert tables["nominal"].to_json() == tables["nominal_again"].to_json()
    nom, other = tables["nominal"], tables["seed1"]
    differ = [k for k in nom.moves if nom.get(*k).samples != other.get(*k).samples]
    assert len(differ) >= 20, f"only {len(differ)} of 30 moves differ under another seed"


def test_duration_table_metadata_and_round_trip(tables, tmp_path):
    for name in ("nominal", "slow"):
        t = tables[name]
        meta = dict(t.meta)
        assert meta["environment"] == "shopping_mall"
        assert meta["profile"] == name
        assert meta["repeats"] == REPEATS
        assert meta["failures"] == []
        assert meta["traffic"] == TABLE_PARAMS.traffic and meta["seed"] == 0
        assert meta["max_speed"] == profile(name, TABLE_PARAMS).max_speed
        assert meta["params"] == dataclasses.asdict(TABLE_PARAMS)
        path = tmp_path / f"{name}.json"
        durations.save(t, path)
        back = durations.load(path)
        assert back.to_json() == t.to_json()
        assert dict(back.moves) == dict(t.moves)
        assert dict(back.meta) == meta


# -- 5. failures -------------------------------------------------------------------------------
def test_execute_time_limit_is_a_failure_naming_robot_and_move(env, traj3):
    tight = Simulator(env, dataclasses.replace(P, time_limit=0.5))
    with pytest.raises(SimulationFailure) as err:
        tight.execute(traj3[:1])
    msg = str(err.value)
    assert "step 0" in msg and "0.5 s" in msg
    assert "r4 p9->p6" in msg and "r3 p9->p8" in msg
    assert len(err.value.failures) == 2


def test_execute_failure_names_only_the_late_mover(env, recorded, traj3):
    d_r4, d_r3 = recorded.durations[0]  # r4 p9->p6, r3 p9->p8 (the first step is the same)
    assert abs(d_r4 - d_r3) >= 0.3
    limit = round((d_r4 + d_r3) / 2, 2)
    late, early = ("r4 p9->p6", "r3 p9->p8") if d_r4 > d_r3 else ("r3 p9->p8", "r4 p9->p6")
    with pytest.raises(SimulationFailure) as err:
        Simulator(env, dataclasses.replace(P, time_limit=limit)).execute(traj3[:1])
    assert late in str(err.value) and early not in str(err.value)
    assert len(err.value.failures) == 1


def test_simulation_failure_lists_the_moves(env, traj3):
    """SimulationFailure.failures lists (env, robot, move): the move must be named."""
    with pytest.raises(SimulationFailure) as err:
        Simulator(env, dataclasses.replace(P, time_limit=0.5)).execute(traj3[:1])
    assert sorted(f[2] for f in err.value.failures) == ["p9->p6", "p9->p8"]


def test_duration_table_time_limit_failures(env, tables, capsys):
    with pytest.raises(SimulationFailure, match="p1 -> p2"):
        duration_table(env, dataclasses.replace(TABLE_PARAMS, time_limit=0.5), 0, repeats=REPEATS)
    # a limit that only some samples miss: those are left out and reported
    full = tables["nominal"]
    floor = max(min(m.samples) for m in full.moves.values())  # every move has a sample <= floor
    limit = floor + 0.05
    assert max(max(m.samples) for m in full.moves.values()) > limit + 0.1, "no sample to miss"
    capsys.readouterr()
    part = duration_table(env, dataclasses.replace(TABLE_PARAMS, time_limit=limit), 0,
                          repeats=REPEATS)
    expected_failures = []
    for key, m in full.moves.items():
        kept = tuple(x for x in m.samples if x < limit)
        assert part.get(*key).samples == kept, key
        expected_failures += [{"p_start": key[0], "p_end": key[1], "sample": j}
                              for j, x in enumerate(m.samples) if x >= limit]
    assert expected_failures
    assert sorted(part.meta["failures"], key=lambda f: (f["p_start"], f["p_end"], f["sample"])) == \
        sorted(expected_failures, key=lambda f: (f["p_start"], f["p_end"], f["sample"]))
    err = capsys.readouterr().err
    assert err.count("left out of the table") == len(expected_failures)


# -- 6. rendering ------------------------------------------------------------------------------
def test_render_gif_frames_and_content(env, sim, traj3, tmp_path):
    out = tmp_path / "replay.gif"
    n = render_gif(sim, traj3[:2], out, frame_every=10)
    assert n > 2
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == n
        im.seek(0)
        first = np.asarray(im.convert("RGB")).astype(int)
        im.seek(im.n_frames - 1)
        final = np.asarray(im.convert("RGB")).astype(int)
    assert first.var() > 0
    assert np.abs(final - first).sum() > 0  # the robots moved (and left trails)
    dark = (first < 90).all(axis=-1)
    rows, cols = np.flatnonzero(dark.any(axis=1)), np.flatnonzero(dark.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1], cols[0], cols[-1]
    x0, y0, x1, y1 = env.geometry.bounds  # the outer walls span the bounds
    assert (c1 - c0) / (r1 - r0) == pytest.approx((x1 - x0) / (y1 - y0), rel=0.03)

    def pixel(x, y):
        return (round(r0 + (y1 - y) / (y1 - y0) * (r1 - r0)),
                round(c0 + (x - x0) / (x1 - x0) * (c1 - c0)))

    for a, b, c, d in env.geometry.walls:  # every wall's centre is drawn dark
        assert dark[pixel((a + c) / 2, (b + d) / 2)], (a, b, c, d)
    zone = first[pixel(*env.goal("p3"))]  # a goal zone is drawn in colour
    assert not (zone > 235).all() and not (zone < 90).all()


def test_render_gif_frame_count_when_a_step_ends_on_a_frame(sim, recorded, traj3, tmp_path):
    """The returned frame count equals the GIF's also when the last simulation step of a
    high-level step falls on a rendered frame."""
    steps = round(max(recorded.durations[0]) / P.dt)  # last simulation step of step 0
    out = tmp_path / "one.gif"
    n = render_gif(sim, traj3[:1], out, frame_every=steps)
    with Image.open(out) as im:
        assert im.n_frames == n


# -- 7. the VMAS scenario ----------------------------------------------------------------------
def test_vmas_scenario_world(env):
    import vmas

    venv = vmas.make_env(MallScenario(), num_envs=2, device="cpu", continuous_actions=True,
                         env=env, n_agents=4)
    world = venv.world
    walls = [lm for lm in world.landmarks if lm.name.startswith("wall_")]
    # the label zones are drawn (extra_render), not simulated: only the walls are landmarks
    zones = venv.scenario.zones
    assert len(walls) == 24 and len(zones) == len(env.geometry.goals) == 10
    assert len(world.landmarks) == 24
    for lm, (a, b, c, d) in zip(walls, env.geometry.walls, strict=True):
        assert lm.collide and not lm.movable
        assert lm.shape.length == pytest.approx(c - a) and lm.shape.width == pytest.approx(d - b)
        np.testing.assert_allclose(lm.state.pos.numpy(), [[(a + c) / 2, (b + d) / 2]] * 2, atol=1e-6)
    assert [xy for xy, _ in zones] == list(env.geometry.goals.values())
    assert len(venv.agents) == 4
    for agent in venv.agents:
        assert agent.max_speed == P.max_speed and agent.u_multiplier == P.u_multiplier
        assert agent.shape.radius == P.robot_radius
    assert venv.reset()[0].shape == (2, 4)
    slow = [profile("slow", P)] + [P] * 3
    venv2 = vmas.make_env(MallScenario(), num_envs=1, device="cpu", env=env, n_agents=4,
                          robot_params=slow)
    assert [a.max_speed for a in venv2.agents] == [0.06, 0.1, 0.1, 0.1]
    with pytest.raises(ValueError, match="robot_params"):
        vmas.make_env(MallScenario(), num_envs=1, device="cpu", env=env, n_agents=4,
                      robot_params=slow[:2])


def test_vmas_scenario_unknown_keyword_is_an_error(env):
    import vmas

    with pytest.raises(ValueError, match="bogus"):
        vmas.make_env(MallScenario(), num_envs=1, device="cpu", env=env, n_agents=4, bogus=1)


def test_unknown_profile_is_named():
    with pytest.raises(ValueError, match="'nope'"):
        profile("nope", P)
    assert profile("slow", P).max_speed == pytest.approx(0.06)
    assert profile("fast", P).u_multiplier == pytest.approx(1.6)
    assert profile("nominal", P) == P


# -- 8. the simulate command -------------------------------------------------------------------
LOG2 = "r1(5):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\nr1(9):p6(y3),p3(y1)\n\n"


def test_cli_simulate_table(tmp_path, capsys, sim):
    out = tmp_path / "table.json"
    assert main(["simulate", "--out", str(out), "--repeats", "2", "--quiet"]) == 0
    t = durations.load(out)
    assert len(t.moves) == 30 and all(len(m.samples) == 2 for m in t.moves.values())
    assert t.meta["repeats"] == 2 and t.meta["profile"] == "nominal"
    assert "30 moves x 2 repeats" in capsys.readouterr().err


def test_cli_simulate_replay_and_gif(tmp_path, capsys, sim):
    log = tmp_path / "two.txt"
    log.write_text(LOG2)
    assert main(["simulate", "--replay", str(log), "--index", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("r1 p9->p6 ") and "(log 5)" in lines[0] and "r2 p9->p8 " in lines[0]
    assert lines[1].startswith("r1 p6->p3 ") and lines[1].endswith("[step 1]")
    gif = tmp_path / "two.gif"
    assert main(["simulate", "--replay", str(log), "--index", "0", "--gif", str(gif),
                 "--frame-every", "40"]) == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames >= 2
    assert f"{gif}: " in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--robot-profile", "x"], "--robot-profile 'x'"),
    (["--robot-profile", "r1=nope"], "'nope'"),
    (["--index", "3"], "no trajectory 3"),
])
def test_cli_simulate_bad_replay_input(tmp_path, capsys, args, message):
    log = tmp_path / "two.txt"
    log.write_text(LOG2)
    assert main(["simulate", "--replay", str(log), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error:") and message in err


def test_cli_simulate_bad_profile_and_missing_out(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "t.json"), "--repeats", "2", "--quiet",
                 "--profile", "nope"]) == 2
    assert "nwn: error:" in capsys.readouterr().err and not (tmp_path / "t.json").exists()
    assert main(["simulate"]) == 2
    assert "--out" in capsys.readouterr().err


# -- 9. the generator draws from measured tables -------------------------------------------------
def test_generator_uses_nominal_and_slow_tables(tables):
    nom, slow = tables["nominal"], tables["slow"]
    fast_factor = GeneratorParams().low_level.fast_factor
    nom_s = {k: set(m.samples) for k, m in nom.moves.items()}
    slow_s = {k: set(m.samples) for k, m in slow.moves.items()}
    fast_s = {k: {max(1, round(x * fast_factor * 100)) / 100 for x in m.samples}
              for k, m in nom.moves.items()}
    data = generate("low_level", 20, 1, durations=nom, profile_tables={"slow": slow})
    variants = {row["variant"] for row in data.labels}
    assert {"normal", "slow", "slowdown"} <= variants, variants
    from_slow = 0
    for traj, row in zip(data.trajectories, data.labels, strict=True):
        variant, robot, at = row["variant"], row["anomalous_robot"], row["violation_step"]
        for k, step in enumerate(traj):
            for a in step:
                key, d = (a.p_start, a.p_end), float(a.duration)
                anomalous = variant in ("slow", "slowdown", "fast") and a.robot == robot and k >= at
                if anomalous and variant != "fast":
                    assert d in slow_s[key], (row, k, a)
                    from_slow += d not in nom_s[key]
                elif anomalous:
                    assert d in fast_s[key], (row, k, a)
                else:
                    assert d in nom_s[key], (row, k, a)
        if variant == "slowdown":  # nominal moves of the robot before its mid-mission switch
            assert any(a.robot == robot for step in traj[:at] for a in step), row
    assert from_slow > 0  # the check can tell the tables apart
