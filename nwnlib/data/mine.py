"""Mining a dataset's mission: the log layer over :mod:`nwnlib.ltl.learn` (``nwn mine``).

A dataset directory (or any log with 0/1 labels) becomes observation traces — the per-step
label sets the exact monitor reads (docs/design.md §4), under ``post`` or ``renew`` semantics, from
the environment's start configuration (``meta.json``'s ``team_start`` when it has one) — and the
learner returns a formula. Its detector is the project's exact monitor on that formula: it
explains every flag by the formula and the step at which the run left its language.

Two ways to compare a learned formula with a known mission: the exact one (the languages,
:func:`nwnlib.ltl.compare.equivalent`), and on runs the environment can produce
(:func:`disagreements`: fresh generated runs of both missions of a case, where two formulas that
differ only on traces no run can produce agree).

>>> from nwnlib.data.generate import generate
>>> d = generate("sequentiality", 200, seed=0)
>>> r = mine_runs(d.trajectories, [row["label"] for row in d.labels], "shopping_mall", "post")
>>> str(r.learned.formula), r.learned.train.errors
('F(y1 & F(y2 & F(y3 & F(y4 & F y5))))', 0)
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import ltl
from ..core.env import Environment
from ..core.env import load as load_env
from ..ltl.compare import equivalent
from ..ltl.learn import Confusion, Learned, LearnParams, confusion, learn
from .cases import Case
from .trajlog import Dataset, Trajectory, observations, read_dataset

__all__ = ["MineResult", "disagreements", "environment_of", "mine_dataset", "mine_runs",
           "mine_traces", "observation_traces", "start_labels"]

SEMANTICS = ("post", "renew")


def environment_of(env: str | os.PathLike | Environment | None, meta: Mapping[str, Any] | None
                   ) -> Environment:
    """The environment: given (a shipped name or a YAML path), else the dataset's
    ``meta.json`` ``environment``, else the mall."""
    if isinstance(env, Environment):
        return env
    if env is None:
        env = (meta or {}).get("environment") or "shopping_mall"
    return load_env(str(env))


def start_labels(env: Environment, team_start: Mapping[str, str] | None = None
                 ) -> dict[int, frozenset[str]]:
    """Robot id -> the labels of its start place (``team_start``: ``{"r1": "p9", ...}``, else
    the environment's team)."""
    if team_start:
        out = {}
        for r, place in team_start.items():
            if place not in env.place_labels:
                raise ValueError(f"team_start: robot {r} starts in {place!r}, not a place of "
                                 f"environment {env.name!r}")
            out[int(str(r).lstrip("r"))] = env.labels(place)
        return out
    return {r.id: env.labels(r.start) for r in env.robots}


def observation_traces(trajectories: Sequence[Trajectory], env: Environment, semantics: str,
                       team_start: Mapping[str, str] | None = None, where: str = "log"
                       ) -> list[list[frozenset[str]]]:
    """The observation trace of every trajectory; an error names the trajectory, the step and
    what does not fit the environment (an unknown robot, a place label the environment lacks)."""
    if semantics not in SEMANTICS:
        raise ValueError(f"--semantics: expected one of {', '.join(SEMANTICS)}, got {semantics!r}")
    start = start_labels(env, team_start)
    labels = set(env.label_set)
    out = []
    for i, t in enumerate(trajectories):
        if not t:
            raise ValueError(f"{where}: trajectory {i} is empty")
        for k, step in enumerate(t):
            for a in step:
                unknown = (a.y_start | a.y_end) - labels
                if unknown:
                    raise ValueError(f"{where}: trajectory {i}, step {k}: labels "
                                     f"{', '.join(sorted(unknown))} are not labels of environment "
                                     f"{env.name!r} ({', '.join(env.label_set)})")
        try:
            out.append(observations(t, start, semantics))
        except ValueError as exc:
            raise ValueError(f"{where}: trajectory {i}: {exc} (team of environment "
                             f"{env.name!r}: {', '.join(f'r{r}' for r in sorted(start))})") from None
    return out


@dataclass(frozen=True)
class MineResult:
    """A learned mission and how it does (test counts when test runs were given)."""

    learned: Learned
    env: str | None          # None: benchmark traces, not runs of an environment
    semantics: str | None
    test: Confusion | None

    def as_dict(self) -> dict[str, Any]:
        r = self.learned

        def cand(c) -> dict[str, Any]:
            out = {"formula": str(c.formula), "size": c.size, "fit_errors": c.fit.errors}
            if c.validation is not None:
                out["validation_errors"] = c.validation.errors
            return out

        train = {k: v for k, v in r.train.as_dict().items() if k not in ("precision", "recall")}
        out = {"formula": str(r.formula), "size": r.size, "seconds": round(r.seconds, 3),
               "consistent": r.consistent, "train": train,
               "allowed_errors": r.allowed_errors, "choice": r.choice, "smallest": cand(r.smallest),
               "specific": cand(r.specific), "dfa_states": r.dfa_states, "complete": r.complete,
               "patterns": r.n_patterns, "fit_runs": r.n_fit, "validation_runs": r.n_validation,
               "environment": self.env, "semantics": self.semantics, "notes": list(r.notes)}
        if self.test is not None:
            out["test"] = self.test.as_dict()
        return out


def mine_runs(trajectories: Sequence[Trajectory], labels: Sequence[int],
              env: str | Environment = "shopping_mall", semantics: str = "post",
              team_start: Mapping[str, str] | None = None,
              validation: tuple[Sequence[Trajectory], Sequence[int]] | None = None,
              test: tuple[Sequence[Trajectory], Sequence[int]] | None = None,
              params: LearnParams | None = None, where: str = "log", **options) -> MineResult:
    """Learn the mission of labelled trajectories (label 1 = spurious); ``validation`` and
    ``test`` runs are optional ``(trajectories, labels)``."""
    e = environment_of(env, None)
    traces = observation_traces(trajectories, e, semantics, team_start, where)
    val = None
    if validation is not None:
        val = (observation_traces(validation[0], e, semantics, team_start, f"{where} (validation)"),
               list(validation[1]))
    r = learn(traces, list(labels), params, validation=val, **options)
    t = None
    if test is not None:
        tt = observation_traces(test[0], e, semantics, team_start, f"{where} (test)")
        t = confusion(r.formula, tt, list(test[1]))
    return MineResult(r, e.name, semantics, t)


def mine_dataset(data: str | os.PathLike | Dataset, env: str | None = None,
                 semantics: str | None = None, test: str | os.PathLike | Dataset | None = None,
                 params: LearnParams | None = None) -> MineResult:
    """``nwn mine``: learn from a dataset directory, test on another (optional)."""
    d = data if isinstance(data, Dataset) else read_dataset(data)
    e = environment_of(env, d.meta)
    sem = semantics or d.meta.get("semantics") or "post"
    if sem not in SEMANTICS:
        raise ValueError(f"{d.path}/meta.json: semantics {sem!r} is not one of "
                         f"{', '.join(SEMANTICS)}")
    tt = None
    if test is not None:
        td = test if isinstance(test, Dataset) else read_dataset(test)
        tt = (td.trajectories, td.y)
    where = str(Path(d.path) / "trajectories.txt") if d.path else "log"
    team = d.meta.get("team_start") if env is None else None
    try:
        return mine_runs(d.trajectories, d.y, e, sem, team, test=tt, params=params, where=where)
    except ValueError as exc:
        if str(exc).startswith(where) or "(test)" in str(exc):
            raise
        raise ValueError(f"{d.path}: {exc}") from None


def mine_traces(path: str | os.PathLike, test: str | os.PathLike | None = None,
                params: LearnParams | None = None) -> MineResult:
    """``nwn mine --traces``: learn from an LTLf-learning benchmark file
    (:mod:`nwnlib.data.benchmark_traces`: positive traces label 0), test on another (optional).
    The result has no environment or semantics (``None``): the traces are the letters.

    >>> import tempfile, os; d = tempfile.mkdtemp(); f = os.path.join(d, "b.json")
    >>> _ = open(f, "w").write('{"positive_traces": [{"a": [1, 0], "b": [0, 1]}],'
    ...                        ' "negative_traces": [{"a": [0, 1], "b": [1, 0]}]}')
    >>> r = mine_traces(f, params=LearnParams(budget=1, validation=0))
    >>> str(r.learned.formula), r.learned.consistent, r.env
    ('!b U a', True, None)
    """
    from .benchmark_traces import read_traces

    b = read_traces(path)
    r = learn(b.traces, b.labels, params)
    t = None
    if test is not None:
        bt = read_traces(test)
        t = confusion(r.formula, bt.traces, bt.labels)
    return MineResult(r, None, None, t)


def disagreements(formula: ltl.Formula | str, case: Case, n: int = 10_000, seed: int = 1,
                  env: str | Environment = "shopping_mall", **generator) -> dict[str, Any]:
    """How many of ``n`` fresh generated runs of ``case`` (both missions, the generator's
    balance and labels, dataset seed ``seed``) the learned ``formula`` and the case's normal
    mission judge differently; the exact language comparison beside it."""
    from .generate import GeneratorParams, generate

    e = environment_of(env, None)
    p = GeneratorParams(**generator) if generator else GeneratorParams()
    d = generate(case, n, seed, env=e, params=p)
    team = d.meta["team_start"]
    traces = observation_traces(d.trajectories, e, p.semantics, team)
    mine = ltl.monitor_batch(formula, traces).satisfied
    truth = ltl.monitor_batch(case.normal_formula, traces).satisfied
    exact = equivalent(formula, case.normal_formula)
    return {"runs": n, "seed": seed, "disagreements": int((mine != truth).sum()),
            "normal_runs_rejected": int((~mine & truth).sum()),
            "spurious_runs_accepted": int((mine & ~truth).sum()),
            "same_language": exact.equal,
            "counterexample": None if exact.equal else [sorted(w) for w in exact.counterexample]}
