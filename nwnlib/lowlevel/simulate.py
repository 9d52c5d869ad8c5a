"""Executing high-level steps in VMAS and measuring duration tables (paper §III-C, docs/design.md §8).

A high-level step (one log line) moves all its movers at once, each along its RRT* path to a free
*parking slot* of its destination place (the place's goal point, or one of six points around it,
so that a place holds several robots); the step ends when every mover has arrived — the barrier
the paper's timing implies — and each action's duration is the simulated time its mover needed.
A mover that has not arrived after ``time_limit`` is a :class:`SimulationFailure` naming the robot
and the move; it is never recorded as a duration.

A duration table measures every directed move ``repeats`` times, in one batch of VMAS
environments: in each, the measured robot starts from a random slot (plus jitter) of the move's
start place while ``traffic`` other robots make random moves at the same time. The measured robot
runs under a profile (``nominal``, ``slow``, ``fast``: its speed and actuator gain scaled).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..core.env import Environment
from ..data.durations import DurationTable, MoveDurations
from .params import SimulationParams, profile
from .planner import Planner, segment_clear
from .world import Controller, MallScenario

__all__ = ["Execution", "SimulationFailure", "Simulator", "TrajectoryError", "check_profiles",
           "check_trajectory", "duration_table", "table_batch"]

_PLANNERS: dict[tuple, Planner] = {}


class TrajectoryError(ValueError):
    """A trajectory that cannot be replayed; ``.step`` (0-based) says where, ``.why`` what."""

    def __init__(self, where: str, step: int, why: str):
        self.step, self.why = step, why
        super().__init__(f"{where} step {step}: {why}")


def check_profiles(env: Environment, profiles: dict[int, str], label: str = "robot profile"
                   ) -> None:
    """Raise ``ValueError`` (``label`` naming the setting, e.g. a flag) unless every robot of
    ``profiles`` is one of ``env``'s team and every profile a known one.

    >>> from nwnlib.core.env import load
    >>> check_profiles(load("shopping_mall"), {9: "slow"}, "--robot-profile")
    Traceback (most recent call last):
    ...
    ValueError: --robot-profile r9=slow: no robot r9 in the team of 'shopping_mall' (robots: ...)
    """
    from .params import PROFILES

    team = [r.id for r in env.robots]
    for rid, name in profiles.items():
        if rid not in team:
            raise ValueError(f"{label} r{rid}={name}: no robot r{rid} in the team of "
                             f"{env.name!r} (robots: {', '.join(f'r{i}' for i in team)})")
        if name not in PROFILES:
            raise ValueError(f"{label} r{rid}={name}: unknown profile {name!r} "
                             f"(profiles: {', '.join(PROFILES)})")


def check_trajectory(env: Environment, trajectory, profiles: dict[int, str] | None = None,
                     where: str = "trajectory") -> None:
    """Raise ``ValueError`` naming the step, robot and move unless ``trajectory`` (steps of
    ``trajlog.Action``) can be replayed in ``env``: every robot is one of the team, every move
    one of the map's, each robot leaves from where it is; ``profiles`` name robots of the team
    and known anomaly profiles. Cheap: checked before any planning.

    >>> from nwnlib.core.env import load
    >>> from nwnlib.data.trajlog import loads
    >>> check_trajectory(load("shopping_mall"), loads("r1(5):p9(y4),p6(y3)\\n")[0])
    >>> check_trajectory(load("shopping_mall"), loads("r1(5):p9(y4),p99(y3)\\n")[0])
    Traceback (most recent call last):
    ...
    nwnlib.lowlevel.simulate.TrajectoryError: trajectory step 0: r1 p9->p99: unknown place 'p99' ...
    """
    check_profiles(env, profiles or {})
    team = {r.id: r.start for r in env.robots}
    place = dict(team)
    for k, step in enumerate(trajectory):
        for a in step:
            move = f"r{a.robot} p{a.p_start}->p{a.p_end}"
            if a.robot not in team:
                raise TrajectoryError(where, k, f"{move}: no robot r{a.robot} in the team of "
                                      f"{env.name!r} (robots: {', '.join(f'r{i}' for i in team)})")
            src, dst = f"p{a.p_start}", f"p{a.p_end}"
            try:
                env.duration(src, dst)
            except KeyError as exc:
                raise TrajectoryError(where, k, f"{move}: {exc.args[0]}") from None
            if place[a.robot] != src:
                raise TrajectoryError(where, k, f"{move}: robot r{a.robot} is in "
                                      f"{place[a.robot]}, not {src}")
            place[a.robot] = dst


class SimulationFailure(RuntimeError):
    """A mover did not arrive within the time limit; ``.failures`` lists the late movers:
    ``(env, robot index, "")`` from :meth:`Simulator.run`, ``(step, robot id, "a->b")`` from
    :meth:`Simulator.execute`."""

    def __init__(self, message: str, failures: list[tuple[int, int, str]]):
        super().__init__(message)
        self.failures = failures


@dataclass
class Execution:
    """A replayed trajectory: per step the movers' durations, the step's start time, and the
    positions of every robot at every simulation step ``(T, N, 2)``."""

    durations: list[list[float]] = field(default_factory=list)   # per step, per action
    step_start: list[float] = field(default_factory=list)        # simulated seconds
    step_end: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)    # each (N, 2)
    step_of_frame: list[int] = field(default_factory=list)


class Simulator:
    """The low-level simulator of one environment (geometry needed)."""

    def __init__(self, env: Environment, params: SimulationParams | None = None, seed: int = 0):
        self.env, self.p, self.seed = env, params or SimulationParams(), seed
        p = self.p
        g = env.geometry
        key = (env.name, g.bounds if g else None, g.walls if g else None,
               tuple(sorted(g.goals.items())) if g else None, tuple(env.moves),
               p.robot_radius, p.clearance, p.planner_iterations, seed)
        if key not in _PLANNERS:
            _PLANNERS[key] = Planner(env, p.robot_radius, p.clearance, p.planner_iterations, seed)
        self.planner = _PLANNERS[key]
        self.planner.plan_all()  # every move, in the environment's order: reproducible paths
        self.slots = {q: self._slots(q) for q in env.places}

    def _slots(self, place: str) -> np.ndarray:
        gx, gy = self.env.goal(place)
        ring = [(gx + self.p.slot_spacing * math.cos(a), gy + self.p.slot_spacing * math.sin(a))
                for a in np.linspace(0, 2 * math.pi, 7)[:-1]]
        margin = self.p.robot_radius + self.p.clearance
        ok = [(gx, gy)] + [pt for pt in ring if self.planner.space.valid(*pt)
                           and segment_clear((gx, gy), pt, self.env.geometry.walls, margin)]
        need = min(self.env.capacity(place), self.env.n_robots + self.p.traffic)
        if len(ok) < min(need, 2):
            raise ValueError(f"place {place} has room for {len(ok)} parking slots only")
        return np.array(ok, dtype=np.float64)

    def route(self, start: np.ndarray, a: str, b: str, slot: np.ndarray) -> np.ndarray:
        """Waypoints from ``start`` (near place ``a``) through the interior of the planned path
        of ``a -> b`` to ``slot`` of ``b``. Interior waypoints keep to the right by ``lane`` (so
        opposite moves on one corridor do not meet head-on) where that stays clear of the walls;
        the path's end points (the goal points, where other robots park) are used only where the
        shortcut to or from them would graze a wall."""
        path = self.planner.path(a, b)
        walls, r = self.env.geometry.walls, self.p.robot_radius
        inner = []
        for i in range(1, len(path) - 1):
            d = path[i + 1] - path[i - 1]
            d = d / max(np.linalg.norm(d), 1e-9)
            shifted = path[i] + self.p.lane * np.array([d[1], -d[0]])  # right of the direction
            ok = (segment_clear(path[i - 1], shifted, walls, r + self.p.clearance)
                  and segment_clear(shifted, path[i + 1], walls, r + self.p.clearance))
            inner.append(shifted if ok else path[i])
        pts = [np.asarray(start, float)] + inner + [np.asarray(slot, float)]
        margin = r + self.p.clearance
        if not segment_clear(pts[0], pts[1], walls, margin):
            pts.insert(1, path[0])
        if not segment_clear(pts[-2], pts[-1], walls, margin):
            pts.insert(len(pts) - 1, path[-1])
        return np.asarray(pts, dtype=np.float64)

    # -- the batched simulation loop ------------------------------------------------------
    def run(self, starts: np.ndarray, routes: Sequence[Sequence[np.ndarray | None]],
            robot_params: Sequence[SimulationParams] | None = None,
            on_step: Callable[[np.ndarray], None] | None = None,
            required: np.ndarray | None = None, strict: bool = True,
            on_frame: Callable[[Any], None] | None = None, frame_every: int = 5,
            progress: bool = False) -> np.ndarray:
        """Simulate ``B`` environments of ``N`` robots from ``starts`` ``(B, N, 2)``; robot n of
        env b follows ``routes[b][n]`` (waypoints ``(K, 2)``) or holds its place when None.
        Returns arrival times ``(B, N)`` in simulated seconds (NaN for holders and for movers
        still on their way). The run ends when every *required* mover (``required`` ``(B, N)``
        bool; default: every mover) has arrived; if one misses the time limit it raises
        :class:`SimulationFailure` listing them (``strict``), or is left NaN and listed in
        ``self.failures`` (``strict=False``). ``on_frame`` receives the VMAS environment every
        ``frame_every`` steps (for rendering)."""
        from vmas import make_env

        torch.set_num_threads(1)  # VMAS on 2 cores: one thread is fastest (DEPENDENCIES.md)
        b_n, n = starts.shape[0], starts.shape[1]
        p = self.p
        scenario = MallScenario()
        env = make_env(scenario, num_envs=b_n, device="cpu", continuous_actions=True, seed=0,
                       env=self.env, n_agents=n, params=p, robot_params=robot_params)
        start_t = torch.as_tensor(starts, dtype=torch.float32)                  # (B, N, 2)
        scenario.place(start_t)
        k_max = max(len(r) for rs in routes for r in rs if r is not None) if any(
            r is not None for rs in routes for r in rs) else 1
        way = start_t[:, :, None, :].repeat(1, 1, k_max, 1)                   # (B, N, K, 2)
        last = torch.zeros((b_n, n), dtype=torch.long)                         # (B, N)
        moving = torch.zeros((b_n, n), dtype=torch.bool)                       # (B, N)
        for bi, rs in enumerate(routes):
            for ni, r in enumerate(rs):
                if r is None:
                    continue
                pts = torch.as_tensor(r, dtype=torch.float32)
                way[bi, ni, :len(pts)] = pts
                way[bi, ni, len(pts):] = pts[-1]
                last[bi, ni] = len(pts) - 1
                moving[bi, ni] = True
        idx = torch.zeros((b_n, n), dtype=torch.long)                          # (B, N)
        idx[moving] = 1
        need = moving.clone() if required is None else torch.as_tensor(required) & moving
        arrival = torch.full((b_n, n), float("nan"))                           # (B, N)
        ctrl = Controller(self.env, p)
        bidx = torch.arange(b_n)[:, None].expand(b_n, n)
        nidx = torch.arange(n)[None, :].expand(b_n, n)
        steps = int(math.ceil(p.time_limit / p.dt))
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=int(need.sum()), desc="robots arrived", unit="robot", leave=False)
        rendered = False
        for step in range(steps):
            pos = torch.stack([a.state.pos for a in env.agents], dim=1)         # (B, N, 2)
            vel = torch.stack([a.state.vel for a in env.agents], dim=1)         # (B, N, 2)
            target = way[bidx, nidx, idx]                                      # (B, N, 2)
            dist = (target - pos).norm(dim=-1)                                 # (B, N)
            at_last = idx >= last
            # pass a waypoint when on it, or near it with a clear straight run to the next one
            nxt = way[bidx, nidx, (idx + 1).clamp_max(k_max - 1)]               # (B, N, 2)
            advance = moving & ~at_last & (dist < p.waypoint_reach)
            check = moving & ~at_last & ~advance & (dist < p.waypoint_tol)
            if check.any():  # near a waypoint: pass it if the run to the next one is clear
                ok = ctrl.clear(pos[check][None], nxt[check][None])[0]
                advance[check] = ok
            idx = idx + advance.long()
            done = moving & at_last & (dist < p.goal_tol)
            arrival = torch.where(done, torch.tensor(step * p.dt), arrival)
            moving = moving & ~done
            if bar is not None:
                bar.update(int((need & done).sum()))
            need = need & ~done
            if on_step is not None:
                on_step(pos.numpy().copy())
            rendered = on_frame is not None and step % frame_every == 0
            if rendered:
                on_frame(env)
            if not need.any():
                break
            target = way[bidx, nidx, idx]
            force = ctrl.force(pos, vel, target)                               # (B, N, 2)
            env.step([force[:, i] for i in range(n)])
        if bar is not None:
            bar.close()
        self.failures = [(int(bi), int(ni)) for bi, ni in need.nonzero().tolist()]
        self.final_positions = torch.stack([a.state.pos for a in env.agents], dim=1).numpy().astype(
            np.float64)                                                        # (B, N, 2)
        if on_frame is not None and not rendered:
            on_frame(env)  # the final state, unless that step was just rendered
        if self.failures and strict:
            fails = self.failures
            raise SimulationFailure(
                f"{len(fails)} mover(s) did not arrive within {p.time_limit} s "
                f"(first: env {fails[0][0]}, robot index {fails[0][1]})",
                [(bi, ni, "") for bi, ni in fails])
        return arrival.numpy().astype(np.float64)

    # -- trajectories ---------------------------------------------------------------------
    def execute(self, trajectory, profiles: dict[int, str] | None = None,
                record: bool = False, on_frame: Callable[[Any], None] | None = None,
                frame_every: int = 5) -> Execution:
        """Replay a trajectory (steps of ``trajlog.Action``) step by step, all movers of a line at
        once, the next line only after every mover arrived. ``profiles`` maps a robot id to an
        anomaly profile. Returns the measured durations (and positions when ``record``)."""
        env = self.env
        ids = [r.id for r in env.robots]
        index = {rid: i for i, rid in enumerate(ids)}
        params = [profile((profiles or {}).get(rid, "nominal"), self.p) for rid in ids]
        rng = np.random.default_rng(self.seed)
        place = [r.start for r in env.robots]
        slot_of: list[int] = []
        for i, q in enumerate(place):
            slot_of.append(self._free_slot(q, {(place[j], slot_of[j]) for j in range(i)}, rng))
        pos = np.array([self.slots[q][s] for q, s in zip(place, slot_of, strict=True)])
        out, clock = Execution(), 0.0
        for k, step in enumerate(trajectory):
            routes: list[np.ndarray | None] = [None] * len(ids)
            claimed = set(zip(place, slot_of, strict=True))  # movers still hold their slots
            movers = []
            for a in step:
                i = index.get(a.robot)
                if i is None:
                    raise ValueError(f"step {k}: unknown robot r{a.robot}")
                src, dst = f"p{a.p_start}", f"p{a.p_end}"
                if place[i] != src:
                    raise ValueError(f"step {k}: robot r{a.robot} is in {place[i]}, not {src}")
                slot = self._free_slot(dst, claimed, rng)
                claimed.add((dst, slot))
                routes[i] = self.route(pos[i], src, dst, self.slots[dst][slot])
                movers.append((i, src, dst, slot))
            frames: list[np.ndarray] = []
            try:
                arrival = self.run(pos[None], [routes], params,
                                   on_step=(lambda x, f=frames: f.append(x[0])) if record else None,
                                   on_frame=on_frame, frame_every=frame_every)[0]
            except SimulationFailure as exc:
                late = {f[1] for f in exc.failures}
                named = [(k, ids[i], f"{src}->{dst}") for i, src, dst, _ in movers if i in late]
                who = ", ".join(f"r{rid} {move}" for _, rid, move in named)
                raise SimulationFailure(f"step {k}: {who} did not arrive within "
                                        f"{self.p.time_limit} s", named) from None
            out.step_start.append(clock)
            out.durations.append([float(arrival[i]) for i, *_ in movers])
            clock += float(np.nanmax(arrival)) if movers else 0.0
            out.step_end.append(clock)
            if record:
                out.positions.extend(frames)
                out.step_of_frame.extend([k] * len(frames))
            for i, _, dst, slot in movers:
                place[i], slot_of[i] = dst, slot
            pos = self.final_positions[0].copy()  # every robot goes on from where it stopped
        return out

    def _free_slot(self, place: str, taken: set[tuple[str, int]], rng: np.random.Generator) -> int:
        """A parking slot of ``place`` not in ``taken``: the goal point if free, else a random one."""
        free = [s for s in range(len(self.slots[place])) if (place, s) not in taken]
        if not free:
            raise ValueError(f"place {place} has no free parking slot ({len(self.slots[place])} slots)")
        return int(free[0] if free[0] == 0 else rng.choice(free))


def table_batch(sim: Simulator, seed: int, reps: int, profile_name: str = "nominal"):
    """The batch a duration table simulates: starts ``(B, N, 2)``, routes, robot parameters
    and the ``required`` mask (only the measured robot, index 0, must arrive), B = moves x reps
    in the environment's move order."""
    env, p = sim.env, sim.p
    moves = list(env.directed_moves())
    rng = np.random.default_rng(seed)
    n = 1 + p.traffic
    starts = np.zeros((len(moves) * reps, n, 2))
    routes: list[list[np.ndarray]] = []
    for mi, (a, b, _) in enumerate(moves):
        for r in range(reps):
            bi = mi * reps + r
            chosen: dict[str, set[int]] = {}
            pairs = [(a, b)] + [moves[int(j)][:2] for j in rng.integers(len(moves), size=p.traffic)]
            env_routes = []
            for ni, (u, v) in enumerate(pairs):
                s0 = int(rng.choice([s for s in range(len(sim.slots[u])) if s not in chosen.get(u, ())]))
                chosen.setdefault(u, set()).add(s0)
                start = sim.slots[u][s0] + rng.uniform(-p.jitter, p.jitter, size=2)
                free = [s for s in range(len(sim.slots[v])) if s not in chosen.get(v, ())]
                s1 = int(rng.choice(free))
                chosen.setdefault(v, set()).add(s1)
                starts[bi, ni] = start
                env_routes.append(sim.route(start, u, v, sim.slots[v][s1]))
            routes.append(env_routes)
    robot_params = [profile(profile_name, p)] + [p] * p.traffic
    required = np.zeros((len(starts), n), dtype=bool)
    required[:, 0] = True  # only the measured robot must arrive; traffic may still be moving
    return starts, routes, robot_params, required


def duration_table(env: Environment, params: SimulationParams | None = None, seed: int = 0,
                   profile_name: str = "nominal", repeats: int | None = None,
                   progress: bool = False) -> DurationTable:
    """Measure every directed move ``repeats`` times (see the module docstring)."""
    sim = Simulator(env, params, seed)
    p = sim.p
    reps = p.repeats if repeats is None else repeats
    moves = list(env.directed_moves())
    starts, routes, robot_params, required = table_batch(sim, seed, reps, profile_name)
    arrival = sim.run(starts, routes, robot_params, required=required, strict=False,
                      progress=progress)                                      # (B, N)
    failures = [{"p_start": env.place_id(moves[bi // reps][0]),
                 "p_end": env.place_id(moves[bi // reps][1]), "sample": bi % reps}
                for bi, _ in sim.failures]
    for f in failures:
        print(f"nwnlib.lowlevel: move p{f['p_start']} -> p{f['p_end']}, sample {f['sample']}: the "
              f"robot did not arrive within {p.time_limit} s (left out of the table)", file=sys.stderr)
    table = []
    for mi, (a, b, _) in enumerate(moves):
        xs = [round(float(x), 2) for x in arrival[mi * reps:(mi + 1) * reps, 0] if not math.isnan(x)]
        if not xs:
            raise SimulationFailure(f"move {a} -> {b}: no sample arrived within {p.time_limit} s",
                                    [(mi, 0, f"{a}->{b}")])
        table.append(MoveDurations.of(env.place_id(a), env.place_id(b), xs))
    return DurationTable.from_moves(table, environment=env.name, profile=profile_name, seed=seed,
                                    repeats=reps, traffic=p.traffic, failures=failures,
                                    max_speed=profile(profile_name, p).max_speed,
                                    params=dataclasses.asdict(p))
