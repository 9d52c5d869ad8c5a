"""The dataset generator: random-policy simulation of the NWN with exact labels (paper §III-B/C).

``generate(case, n, seed)`` produces a balanced dataset of the case (docs/design.md §3, §5):

* **normal** runs simulate the system net of the normal mission until ``p_end`` is marked;
* **spurious** runs (mission cases) simulate the spurious mission and are labelled by the exact
  monitor against the normal mission; more are drawn until n/2 runs violate it. A run that
  satisfies the normal mission is *relabelled* normal: it is kept with label 0 (``relabelled``
  true, one fewer normal-mission run made) while relabelled runs fill at most
  ``relabelled_share`` of the label-0 half; further ones are counted and dropped;
* **low_level** runs all follow the normal mission; spurious ones carry an execution anomaly:
  ``slow``/``fast`` (one or more robots' durations scaled, or drawn from the simulator's
  slow/fast profile tables), ``slowdown`` (the same robot turns slow after its first 1–3
  moves: a mid-mission fault) or ``crowding`` (place capacities raised above the nominal ones;
  kept only if some place really exceeds its nominal capacity).

Durations: each action's duration is the move's nominal duration (environment) times the class
and anomaly factors, times a seeded multiplicative noise ``max(0.05, N(1, noise_std))``, written
with two decimals as in the authors' noisy logs (at least 0.01); or, with a duration table
(``durations.py``, measured by the simulator), a sample of the move's measured durations times
the anomaly factor. Deadlocks and runs that reach
``max_steps`` are counted in ``meta.json`` and never written.

Every run has its own seed (the ``seed`` column of ``labels.csv``): ``random.Random(seed)`` and
:func:`simulate` reproduce it alone. The same arguments give the same bytes.
"""

from __future__ import annotations

import hashlib
import random
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from .. import __version__, ltl
from ..core.env import Environment
from ..core.env import load as load_env
from ..core.nwn import SEMANTICS, State, Step, SystemNet
from .cases import Case
from .cases import get as get_case
from .durations import DurationTable
from .trajlog import Action, Duration, Trajectory

__all__ = ["Dataset", "GeneratorParams", "LowLevelParams", "Run", "generate", "simulate"]

LABEL_COLUMNS = ("index", "label", "case", "variant", "source", "relabelled", "seed", "steps",
                 "violation_step", "anomalous_robot")


@dataclass(frozen=True)
class LowLevelParams:
    """Anomalies of the ``low_level`` case (``params.yaml`` section ``generator.low_level``)."""

    variants: tuple[str, ...] = ("slow", "fast", "slowdown", "crowding")
    slow_factor: float = 1.6          # duration multiplier of a slow robot
    fast_factor: float = 0.6          # duration multiplier of an over-fast robot
    anomalous_robots: int = 1         # robots carrying a slow/fast anomaly in one run
    nominal_capacity: int = 2         # every place's capacity in the nominal net of this case
    start_capacity: int = 4           # ... except start places: max(this, robots starting there)
    crowding_capacity: int = 4        # capacities of the crowding variant

    def __post_init__(self) -> None:
        bad = [v for v in self.variants if v not in ("slow", "fast", "slowdown", "crowding")]
        if bad or not self.variants:
            raise ValueError("low_level.variants: expected some of slow, fast, slowdown, crowding, "
                             f"got {bad}")


@dataclass(frozen=True)
class GeneratorParams:
    """Generator options (``params.yaml`` section ``generator``)."""

    semantics: str = "post"
    max_steps: int = 200
    noise_std: float = 0.1
    guided: bool = True
    max_attempts_factor: int = 50     # give up after n * factor runs of one kind
    relabelled_share: float = 0.5     # at most this share of the label-0 half are relabelled runs
    low_level: LowLevelParams = field(default_factory=LowLevelParams)

    def __post_init__(self) -> None:
        if self.semantics not in SEMANTICS:
            raise ValueError(f"semantics: expected one of {SEMANTICS}, got {self.semantics!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps: expected >= 1, got {self.max_steps}")
        if not 0 <= self.noise_std < 1:
            raise ValueError(f"noise_std: expected in [0, 1), got {self.noise_std}")
        if not 0 <= self.relabelled_share <= 1:
            raise ValueError(f"relabelled_share: expected in [0, 1], got {self.relabelled_share}")


@dataclass(frozen=True)
class Run:
    """One simulated run: how it ended, its steps, and its durations (parallel to the moves)."""

    status: str                       # "accepted", "deadlock" or "max_steps"
    steps: tuple[Step, ...]
    durations: tuple[tuple[float, ...], ...]
    final: State


@dataclass
class Dataset:
    """A generated dataset: trajectories, one label row per trajectory, metadata."""

    trajectories: list[Trajectory]
    labels: list[dict[str, Any]]
    meta: dict[str, Any]

    def write(self, directory, replace: bool = False) -> None:
        """Write the dataset directory (:func:`nwnlib.data.trajlog.write_dataset`; ``replace``:
        over a previous dataset directory)."""
        from .trajlog import write_dataset

        write_dataset(directory, self.trajectories, self.labels, self.meta, replace=replace)


def run_seed(seed: int, case: str, stream: str, attempt: int) -> int:
    """The seed of one run, derived from the dataset seed (stable across Python versions)."""
    digest = hashlib.sha256(f"{seed}/{case}/{stream}/{attempt}".encode()).digest()
    return int.from_bytes(digest[:6], "big")


def simulate(net: SystemNet, rng: random.Random, max_steps: int,
             duration: Any) -> Run:
    """Run the random policy on ``net`` until ``p_end``, a deadlock or ``max_steps``.

    ``duration(robot_index, source, target, rng)`` gives each action's duration.
    """
    state = net.initial_state()
    if not net.coreachable(state):
        return Run("deadlock", (), (), state)
    steps, durs = [], []
    while len(steps) < max_steps:
        moves = net.sample(state, rng)
        if moves is None:
            return Run("deadlock", tuple(steps), tuple(durs), state)
        state, step = net.fire(state, moves, check=False)
        steps.append(step)
        durs.append(tuple(duration(m.robot, m.source, m.target, rng) for m in moves))
        if net.is_final(state):
            return Run("accepted", tuple(steps), tuple(durs), state)
    return Run("max_steps", tuple(steps), tuple(durs), state)


def _trajectory(env: Environment, run: Run) -> Trajectory:
    pid = {p: env.place_id(p) for p in env.places}
    labels = env.place_labels
    ids = [r.id for r in env.robots]
    return tuple(
        tuple(Action(ids[m.robot], d, pid[m.source], pid[m.target], labels[m.source],
                     labels[m.target])
              for m, d in zip(step.moves, ds, strict=True))
        for step, ds in zip(run.steps, run.durations, strict=True))


_HUNDREDTHS: dict[int, Duration] = {}


def _two_decimals(x: float) -> Duration:
    """A duration written as the authors' noisy logs write them (``4.20``), at least 0.01 s.
    The few thousand distinct values are made once each."""
    k = max(1, round(x * 100))
    d = _HUNDREDTHS.get(k)
    if d is None:
        d = _HUNDREDTHS[k] = Duration(f"{k // 100}.{k % 100:02d}")
    return d


class _Durations:
    """Duration of an action: nominal (or table sample) x class factor x anomaly x noise."""

    def __init__(self, env: Environment, table: DurationTable | None, noise_std: float):
        self.env, self.table, self.noise = env, table, noise_std
        if table is not None:
            missing = table.missing((env.place_id(a), env.place_id(b))
                                    for a, b, _ in env.directed_moves())
            if missing:
                raise ValueError("duration table lacks the moves " + ", ".join(
                    f"p{a}->p{b}" for a, b in missing[:10]) + f" of environment {env.name!r}")
        self.class_factor = [env.classes[r.cls].duration_factor if r.cls else 1.0
                             for r in env.robots]
        self.nominal = dict(env.moves)
        self.ids = {p: env.place_id(p) for p in env.places}

    def make(self, factors: Mapping[int, float] | None = None,
             tables: Mapping[int, DurationTable] | None = None, nominal_moves: int = 0):
        """The duration function of one run: robot index -> duration factor (``factors``) or
        its own measured table (``tables``), applied after the robot's first ``nominal_moves``
        moves (0: from the start; > 0: a mid-mission anomaly)."""
        factors, tables = factors or {}, tables or {}
        table, noise, nominal, ids, cf = self.table, self.noise, self.nominal, self.ids, self.class_factor
        moves_done: dict[int, int] = {}

        def duration(robot: int, a: str, b: str, rng: random.Random) -> float:
            done = moves_done[robot] = moves_done.get(robot, 0) + 1
            anomalous = done > nominal_moves
            f = factors.get(robot, 1.0) if anomalous else 1.0
            own = tables.get(robot) if anomalous else None
            if own is not None:
                return _two_decimals(own.sample(ids[a], ids[b], rng))
            if table is not None:
                return _two_decimals(table.sample(ids[a], ids[b], rng) * f)
            base = nominal[(a, b)] * cf[robot] * f
            if noise == 0:
                return Duration(str(int(base))) if float(base).is_integer() else _two_decimals(base)
            return _two_decimals(base * max(0.05, rng.gauss(1.0, noise)))

        return duration


def generate(case: str | Case, n: int, seed: int, env: Environment | str = "shopping_mall",
             params: GeneratorParams | None = None, durations: DurationTable | None = None,
             profile_tables: Mapping[str, DurationTable] | None = None,
             progress: bool = False) -> Dataset:
    """Generate a balanced dataset of ``n`` runs of ``case`` (see the module docstring).

    ``durations`` is the nominal duration table (else nominal x noise); for ``low_level``,
    ``profile_tables`` (``{"slow": table, "fast": table}``, measured by the simulator) give the
    anomalous robot's durations instead of the ``slow_factor``/``fast_factor`` scaling.

    >>> d = generate("forbidden_zone", 4, seed=0)
    >>> [row["label"] for row in d.labels], d.meta["counts"]["label_1"]
    ([0, 0, 1, 1], 2)
    """
    c = case if isinstance(case, Case) else get_case(case)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2 or n % 2:
        raise ValueError(f"n must be an even integer >= 2 (half normal, half spurious), got {n!r}")
    p = params or GeneratorParams()
    e = load_env(env) if isinstance(env, str) else env
    dur = _Durations(e, durations, p.noise_std)
    profile_tables = dict(profile_tables or {})
    for name, t in profile_tables.items():
        if name not in ("slow", "fast"):
            raise ValueError(f"profile_tables: expected the profiles slow and/or fast, got {name!r}")
        _Durations(e, t, 0.0)  # checks that the table covers every move
    runs = _Runs(c.name, n, seed, p.max_attempts_factor, _progress(n, c.name, progress))
    if c.kind == "low_level":
        normal_net = _anomalous_runs(runs, e, c, p, dur, profile_tables)
    else:
        normal_net = _spurious_runs(runs, e, c, p, dur)
    for s in runs.attempts("normal", runs.rows_0):
        rng = random.Random(s)
        run = simulate(normal_net, rng, p.max_steps, dur.make())
        if runs.keep(run, "normal"):
            runs.add(runs.rows_0, _trajectory(e, run), 0, "normal", "normal", s)
    runs.bar.close()
    return _dataset(runs, c, e, p, seed, durations, profile_tables, normal_net)


class _Runs:
    """The two halves of a dataset being drawn, the counts of what was drawn, the run seeds."""

    def __init__(self, case: str, n: int, seed: int, max_attempts_factor: int, bar):
        self.case, self.n, self.seed, self.half = case, n, seed, n // 2
        self.limit = n * max_attempts_factor
        self.counts: Counter[str] = Counter()
        self.rows_0: list[tuple[Trajectory, dict]] = []   # label 0
        self.rows_1: list[tuple[Trajectory, dict]] = []   # label 1
        self.bar = bar

    def attempts(self, stream: str, rows: list) -> Iterator[int]:
        """Run seeds of ``stream`` until ``rows`` holds half of the dataset."""
        attempt = 0
        while len(rows) < self.half:
            if attempt == self.limit:
                raise RuntimeError(f"case {self.case!r}: {stream} runs: fewer than needed after "
                                   f"{self.limit} attempts ({dict(self.counts)})")
            yield run_seed(self.seed, self.case, stream, attempt)
            attempt += 1

    def keep(self, run: Run, stream: str) -> bool:
        """Count how ``run`` ended; whether it was accepted."""
        self.counts[f"{stream}_{run.status}"] += 1
        return run.status == "accepted"

    def add(self, rows: list, traj: Trajectory, label: int, variant: str, source: str, s: int,
            relabelled: bool = False, violation: int = -1, robot: int = -1) -> None:
        """Keep a run in ``rows`` with its label row."""
        rows.append((traj, {"label": label, "case": self.case, "variant": variant,
                            "source": source, "relabelled": relabelled, "seed": s,
                            "steps": len(traj), "violation_step": violation,
                            "anomalous_robot": robot}))
        self.bar.update(1)


def _net(e: Environment, c: Case, p: GeneratorParams, mission: ltl.Formula,
         capacity: Mapping[str, int] | None = None) -> SystemNet:
    """The system net of ``mission``; an error if the mission cannot be completed at all."""
    net = SystemNet(e, mission, semantics=p.semantics, guided=p.guided, capacity=capacity)
    if not net.coreachable(net.initial_state()):
        raise ValueError(f"case {c.name!r}: mission {mission} cannot be completed from the start "
                         f"in environment {e.name!r} under {p.semantics!r} semantics")
    return net


def _spurious_runs(runs: _Runs, e: Environment, c: Case, p: GeneratorParams,
                   dur: _Durations) -> SystemNet:
    """A mission case's label-1 half: runs of the spurious mission that violate the normal one;
    those that satisfy it are relabelled runs of the label-0 half (up to ``relabelled_share``).
    Returns the normal mission's net, for the rest of the label-0 half."""
    normal_dfa = ltl.to_dfa(c.normal_formula)
    max_relabelled = int(runs.half * p.relabelled_share)
    normal_net = _net(e, c, p, c.normal_formula)
    spurious_net = _net(e, c, p, c.spurious_formula)
    for s in runs.attempts("spurious", runs.rows_1):
        rng = random.Random(s)
        run = simulate(spurious_net, rng, p.max_steps, dur.make())
        if not runs.keep(run, "spurious"):
            continue
        verdict = ltl.monitor(normal_dfa, [st.observation for st in run.steps])
        traj = _trajectory(e, run)
        if verdict.satisfied:
            runs.counts["relabelled"] += 1
            if len(runs.rows_0) < max_relabelled:
                runs.add(runs.rows_0, traj, 0, "relabelled", "spurious", s, relabelled=True)
            continue
        at = -1 if verdict.decided_at is None else verdict.decided_at
        runs.add(runs.rows_1, traj, 1, "spurious", "spurious", s, violation=at)
    return normal_net


def _anomalous_runs(runs: _Runs, e: Environment, c: Case, p: GeneratorParams, dur: _Durations,
                    profile_tables: Mapping[str, DurationTable]) -> SystemNet:
    """The low-level case's label-1 half: runs of the normal mission with an execution anomaly
    (slow, fast, slowdown or crowding). Returns the nominal net, for the label-0 half."""
    ll = p.low_level
    at_start = Counter(r.start for r in e.robots)
    nominal_cap = {q: (max(ll.start_capacity, at_start[q]) if q in at_start
                       else ll.nominal_capacity) for q in e.places}
    normal_net = _net(e, c, p, c.normal_formula, nominal_cap)
    crowd_net = _net(e, c, p, c.normal_formula, {q: max(ll.crowding_capacity, nominal_cap[q])
                                                  for q in e.places})
    for s in runs.attempts("anomalous", runs.rows_1):
        rng = random.Random(s)
        variant = ll.variants[rng.randrange(len(ll.variants))]
        if variant == "crowding":
            run = simulate(crowd_net, rng, p.max_steps, dur.make())
            if not runs.keep(run, "anomalous"):
                continue
            where = _first_crowding(e, run, nominal_cap)
            if where is None:
                runs.counts["crowding_without_crowd"] += 1
                continue
            step_i, robot = where
        else:
            k = min(ll.anomalous_robots, e.n_robots)
            robots = sorted(rng.sample(range(e.n_robots), k))
            kind = "slow" if variant in ("slow", "slowdown") else "fast"
            f = ll.slow_factor if kind == "slow" else ll.fast_factor
            before = rng.randint(1, 3) if variant == "slowdown" else 0
            measured = profile_tables.get(kind)
            run = simulate(normal_net, rng, p.max_steps, dur.make(
                dict.fromkeys(robots, f), dict.fromkeys(robots, measured) if measured else None,
                nominal_moves=before))
            if not runs.keep(run, "anomalous"):
                continue
            moved = [i for i, st in enumerate(run.steps) if any(m.robot in robots for m in st.moves)]
            if len(moved) <= before:
                runs.counts["anomaly_never_moved"] += 1
                continue
            step_i, robot = moved[before], e.robots[robots[0]].id
        runs.counts[f"variant_{variant}"] += 1
        runs.add(runs.rows_1, _trajectory(e, run), 1, variant, "normal", s, violation=step_i,
                 robot=robot)
    return normal_net


def _dataset(runs: _Runs, c: Case, e: Environment, p: GeneratorParams, seed: int,
             durations: DurationTable | None, profile_tables: Mapping[str, DurationTable],
             normal_net: SystemNet) -> Dataset:
    """The drawn runs as a dataset: label-0 rows first, indices, and ``meta.json``'s content."""
    rows = runs.rows_0 + runs.rows_1
    trajectories = [t for t, _ in rows]
    labels = [{"index": i, **r} for i, (_, r) in enumerate(rows)]
    lengths = [len(t) for t in trajectories]
    counts = runs.counts
    meta = {
        "case": c.name,
        "kind": c.kind,
        "environment": e.name,
        "missions": {"normal": str(c.normal_formula), "spurious": str(c.spurious_formula)},
        "semantics": p.semantics,
        "team_start": {f"r{r.id}": r.start for r in e.robots},
        "seed": seed,
        "n": runs.n,
        "generator": asdict(p),
        "durations": "nominal x noise" if durations is None else _table_meta(durations),
        "profile_tables": {k: _table_meta(t) for k, t in profile_tables.items()},
        "guidance": {"normal": normal_net.guidance},
        "counts": {"label_0": len(runs.rows_0), "label_1": len(runs.rows_1),
                   "relabelled": counts["relabelled"],
                   "relabelled_kept": sum(1 for _, r in runs.rows_0 if r["relabelled"]),
                   **{k: v for k, v in sorted(counts.items()) if k != "relabelled"}},
        "mean_steps": round(sum(lengths) / len(lengths), 3),
        "nwnlib_version": __version__,
    }
    return Dataset(trajectories, labels, meta)


def _table_meta(table: DurationTable) -> dict[str, Any]:
    return {k: v for k, v in table.meta.items() if k != "params"}


def _first_crowding(env: Environment, run: Run, nominal: Mapping[str, int]
                    ) -> tuple[int, int] | None:
    """The first step after which a place holds more robots than its nominal capacity, and the
    robot that entered it then (its log id)."""
    places = [r.start for r in env.robots]
    for i, st in enumerate(run.steps):
        for m in st.moves:
            places[m.robot] = m.target
        occ = Counter(places)
        for m in st.moves:
            if occ[m.target] > nominal[m.target]:
                return i, env.robots[m.robot].id
    return None


class _NoBar:
    def update(self, k: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, name: str, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=name, unit="run", leave=False)
