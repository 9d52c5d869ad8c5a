"""Typed configuration: ``params.yaml`` sections as frozen dataclasses (docs/design.md §9).

Each section of ``params.yaml`` has a dataclass here with the same keys; loading checks every key
(unknown keys and wrong types are errors naming the file and the key path, as VMAS's
``check_kwargs_consumed`` and nanoGPT's ``GPTConfig`` do). Later stages add their sections.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from ..base.errors import LocatedError
from ..core.env import read_yaml
from ..data.generate import GeneratorParams, LowLevelParams
from ..detect.detector_params import ModelConfig, TeamConfig, TrainConfig
from ..lowlevel.params import SimulationParams
from ..ltl.learn import LearnParams

__all__ = ["BACKENDS", "AblationParams", "BeyondParams", "CasesParams", "ConfigError", "EnvironmentParams",
           "GeneratorParams", "LearnParams", "LowLevelParams", "MineParams", "ModelConfig",
           "OnlineParams", "Params", "ParallelParams", "PublishedParams", "SimulationParams",
           "SmokeParams", "TeamConfig", "TrainConfig", "from_mapping", "load_params", "scaled"]

T = TypeVar("T")

#: where ``parallel.fit_many`` runs the fits: joblib's loky processes, or a Dask cluster (here,
#: not in the runner's module: reading the parameters does not load the runner)
BACKENDS = ("loky", "dask")


#: a bad configuration value: ``str(err)`` is ``"<file>: <key path>: <what was expected>"`` (the
#: package's one located error, :class:`nwnlib.base.errors.LocatedError`).
ConfigError = LocatedError


@dataclass(frozen=True)
class EnvironmentParams:
    """``environment``: which environment the pipeline models (a shipped name or a YAML path)."""

    name: str = "shopping_mall"


@dataclass(frozen=True)
class CasesParams:
    """``cases``: which cases the pipeline generates and trains on, and trajectories per case."""

    names: tuple[str, ...] = ("forbidden_zone", "sequentiality", "mutual_exclusion",
                              "conditional_access", "simultaneity", "recurrency", "low_level")
    n: int = 2000

    def __post_init__(self) -> None:
        from ..data.cases import CASES

        for name in self.names:
            if name not in CASES:
                raise ValueError(f"unknown case {name!r} (cases: {', '.join(CASES)})")
        if self.n < 20 or self.n % 2:
            raise ValueError(f"n must be an even number >= 20, got {self.n}")


@dataclass(frozen=True)
class AblationParams:
    """``ablation``: the paper's Table II rows (named configurations of ``model``) on one case,
    each trained for at most ``epochs`` epochs, and the numbers of layers L compared on
    validation (trained as ``train`` says)."""

    case: str = "simultaneity"
    configs: tuple[str, ...] = ("onehot", "raw", "mean_pool", "reduced_heads", "increased_heads")
    layers: tuple[int, ...] = (1, 2)
    epochs: int = 10

    def __post_init__(self) -> None:
        from ..detect.detector_params import ABLATIONS

        for name in self.configs:
            if name not in ABLATIONS:
                raise ValueError(f"unknown ablation {name!r} (ablations: {', '.join(ABLATIONS)})")
        if not self.layers or min(self.layers) < 1:
            raise ValueError(f"layers must be positive numbers, got {list(self.layers)}")
        if self.epochs < 1:
            raise ValueError(f"epochs must be at least 1, got {self.epochs}")

    @property
    def runs(self) -> tuple[str, ...]:
        """The runs of the ablation stages: each config, then ``layers_N`` for each N.

        >>> AblationParams(configs=("raw",), layers=(1, 2)).runs
        ('raw', 'layers_1', 'layers_2')
        """
        return (*self.configs, *(f"layers_{n}" for n in self.layers))


@dataclass(frozen=True)
class PublishedParams:
    """``published``: the authors' ShoppingMall files (a path relative to the repository root,
    where they are vendored; the stages report their absence and do nothing when it does not
    exist)."""

    data: str = "data/authors/ShoppingMall"
    datasets: tuple[str, ...] = ("1", "2", "3", "4", "5", "6", "7_1", "7_2")
    relabel: tuple[str, ...] = ("1", "2", "3", "6")  # the files whose normal mission is known

    def __post_init__(self) -> None:
        from ..data.authors import MISSIONS

        for k in self.relabel:
            if k not in MISSIONS:
                raise ValueError(f"relabel: no known normal mission for Dataset{k} "
                                 f"(known: {', '.join(MISSIONS)})")
            if k not in self.datasets:
                raise ValueError(f"relabel: Dataset{k} is not in datasets "
                                 f"({', '.join(self.datasets)})")


@dataclass(frozen=True)
class BeyondParams:
    """``beyond``: sizes of the experiments beyond the paper (notebook 07)."""

    other_environment: str = "office_floor"
    held_out_n: int = 1000         # runs per held-out mission (tested on, never trained on)
    cross_n: int = 1000            # runs per case generated on the other environment
    conditioned_epochs: int = 12   # at most; early stopping on the validation loss as in train

    def __post_init__(self) -> None:
        for k in ("held_out_n", "cross_n"):
            v = getattr(self, k)
            if v < 20 or v % 2:
                raise ValueError(f"{k} must be an even number >= 20, got {v}")


@dataclass(frozen=True)
class MineParams:
    """``mine``: the mission learner on Table I's mission cases and the published files
    (notebooks 09-11)."""

    learner: LearnParams = field(default_factory=LearnParams)
    cases: tuple[str, ...] = ("forbidden_zone", "sequentiality", "mutual_exclusion",
                              "conditional_access", "simultaneity", "recurrency")
    fresh_runs: int = 10_000        # fresh generated runs of both missions per case
    fresh_seed: int = 1             # their dataset seed (the cases' datasets use `seed`)
    sizes: tuple[int, ...] = (10, 20, 50, 100, 200, 400, 1600)   # sample-efficiency curve
    seeds: int = 5                  # subsets per size
    noise: float = 0.05             # share of training and validation labels flipped
    noise_max_error: float = 0.08   # the learner's error budget on those labels
    published_max_error: float = 0.1   # on the published files' README labels (label noise)
    published_max_conj: int = 4     # Dataset3's mission is one conjunction of four labels

    def __post_init__(self) -> None:
        from ..data.cases import CASES

        for name in self.cases:
            if name not in CASES or CASES[name].kind != "mission":
                raise ValueError(f"cases: {name!r} is not a mission case "
                                 f"({', '.join(c for c in CASES if CASES[c].kind == 'mission')})")
        if self.fresh_runs < 2 or self.fresh_runs % 2:
            raise ValueError(f"fresh_runs must be an even number >= 2, got {self.fresh_runs}")
        if not self.sizes or min(self.sizes) < 2:
            raise ValueError(f"sizes must be numbers of runs >= 2, got {list(self.sizes)}")
        if self.seeds < 1:
            raise ValueError(f"seeds must be at least 1, got {self.seeds}")
        for k in ("noise", "noise_max_error", "published_max_error"):
            if not 0 <= getattr(self, k) < 0.5:
                raise ValueError(f"{k} must be in [0, 0.5), got {getattr(self, k)}")


@dataclass(frozen=True)
class ParallelParams:
    """``parallel``: the stages that train several independent fits (``published``,
    ``published_team``, ``beyond``'s office-floor fits) run ``workers`` of them at a time
    (``experiments.parallel``), each on ``threads`` threads in place of ``train.threads``.
    The results do not depend on ``workers`` (no stage lists it as a parameter); ``threads``
    rounds the matmuls, so those stages list it. Keep ``workers x threads <= cores``.

    ``backend`` runs them in joblib's ``loky`` processes or on a Dask cluster (``dask``, issue
    29): a ``LocalCluster`` of ``workers`` one-thread processes here, or the cluster whose
    scheduler is at ``scheduler`` (``tcp://host:8786``; docs/cluster.md), which then decides how
    many run at a time. Neither changes a byte of the results (no stage lists them either).

    >>> ParallelParams(workers=2, threads=1).side_by_side(TrainConfig(threads=2)).threads
    1
    >>> ParallelParams(backend="ray")
    Traceback (most recent call last):
    ...
    ValueError: parallel.backend must be one of loky, dask, got 'ray'
    >>> ParallelParams(scheduler="tcp://10.0.0.5:8786")
    Traceback (most recent call last):
    ...
    ValueError: parallel.scheduler 'tcp://10.0.0.5:8786' needs parallel.backend: dask, got 'loky'
    """

    workers: int = 1
    threads: int = 1
    backend: Literal["loky", "dask"] = "loky"
    scheduler: str = ""

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ValueError(f"workers must be at least 1, got {self.workers}")
        if self.threads < 1:
            raise ValueError(f"threads must be at least 1, got {self.threads}")
        if self.backend not in BACKENDS:
            raise ValueError(f"parallel.backend must be one of {', '.join(BACKENDS)}, "
                             f"got {self.backend!r}")
        if self.scheduler and self.backend != "dask":
            raise ValueError(f"parallel.scheduler {self.scheduler!r} needs parallel.backend: "
                             f"dask, got {self.backend!r}")

    def side_by_side(self, train: TrainConfig) -> TrainConfig:
        """``train`` as each fit run side by side uses it: ``threads`` threads."""
        return dataclasses.replace(train, threads=self.threads)


@dataclass(frozen=True)
class OnlineParams:
    """``online``: notebook 12, online detection of Table I's test splits (beyond the paper).
    ``false_alarms`` is the share of the normal validation runs allowed an alarm: it sets the
    learned detectors' prefix thresholds (:func:`nwnlib.detect.online.prefix_threshold`).

    >>> OnlineParams(false_alarms=1.0)
    Traceback (most recent call last):
    ...
    ValueError: false_alarms must be in [0, 1), got 1.0
    """

    false_alarms: float = 0.01

    def __post_init__(self) -> None:
        if not 0 <= self.false_alarms < 1:
            raise ValueError(f"false_alarms must be in [0, 1), got {self.false_alarms}")


@dataclass(frozen=True)
class SmokeParams:
    """``smoke``: what ``scale: smoke`` shrinks (the same graph at toy scale)."""

    n: int = 40                   # trajectories per case
    epochs: int = 2
    threads: int = 1              # tests run beside each other: no OpenMP thread contention
    repeats: int = 2              # duration-table samples per move
    planner_iterations: int = 300
    published_limit: int = 200    # trajectories read from each published file


@dataclass(frozen=True)
class Params:
    """The whole of ``params.yaml``.

    ``scale`` selects the sizes: ``full`` reproduces the paper, ``smoke`` runs the same graph at
    toy scale (tests, CI). ``seed`` is the root of every random choice in the pipeline.
    """

    scale: Literal["full", "smoke"] = "smoke"
    seed: int = 0
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    generator: GeneratorParams = field(default_factory=GeneratorParams)
    lowlevel: SimulationParams = field(default_factory=SimulationParams)
    model: ModelConfig = field(default_factory=ModelConfig)
    team: TeamConfig = field(default_factory=TeamConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    cases: CasesParams = field(default_factory=CasesParams)
    ablation: AblationParams = field(default_factory=AblationParams)
    published: PublishedParams = field(default_factory=PublishedParams)
    beyond: BeyondParams = field(default_factory=BeyondParams)
    mine: MineParams = field(default_factory=MineParams)
    parallel: ParallelParams = field(default_factory=ParallelParams)
    online: OnlineParams = field(default_factory=OnlineParams)
    smoke: SmokeParams = field(default_factory=SmokeParams)

    @property
    def published_limit(self) -> int | None:
        """Trajectories read from each published file (``None``: all of them)."""
        return self.smoke.published_limit if self.scale == "smoke" else None


def scaled(params: Params) -> Params:
    """``params`` with the ``smoke`` sizes applied when ``scale`` is ``smoke`` (else unchanged).

    >>> p = scaled(Params(scale="smoke"))
    >>> p.cases.n, p.train.epochs, p.lowlevel.repeats, p.mine.fresh_runs
    (40, 2, 2, 40)
    >>> scaled(Params(scale="full")).cases.n
    2000
    """
    if params.scale == "full":
        return params
    s = params.smoke
    return dataclasses.replace(
        params, cases=dataclasses.replace(params.cases, n=s.n),
        train=dataclasses.replace(params.train, epochs=min(s.epochs, params.train.epochs),
                                  threads=s.threads),
        parallel=dataclasses.replace(params.parallel, threads=min(s.threads, params.parallel.threads)),
        team=dataclasses.replace(params.team, epochs=min(s.epochs, params.team.epochs)),
        ablation=dataclasses.replace(params.ablation, epochs=min(s.epochs, params.ablation.epochs)),
        beyond=dataclasses.replace(params.beyond, held_out_n=s.n, cross_n=s.n,
                                   conditioned_epochs=min(s.epochs, params.beyond.conditioned_epochs)),
        lowlevel=dataclasses.replace(params.lowlevel, repeats=s.repeats,
                                     planner_iterations=s.planner_iterations),
        mine=dataclasses.replace(params.mine, fresh_runs=s.n, seeds=min(2, params.mine.seeds)))


def from_mapping(cls: type[T], data: Any, source: str = "<params>", key: str = "") -> T:
    """Build the dataclass ``cls`` from a mapping, checking keys and types recursively.

    >>> from_mapping(Params, {"scale": "full", "environment": {"name": "shopping_mall"}}).scale
    'full'
    >>> try:
    ...     from_mapping(Params, {"sclae": "full"})
    ... except ConfigError as exc:
    ...     print(exc.key, "|", exc.message[:39])
    sclae | unknown key (expected one of: ablation,
    """
    if not isinstance(data, dict):
        raise ConfigError(source, key, f"expected a mapping, got {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            raise ConfigError(source, _join(key, k),
                              f"unknown key (expected one of: {', '.join(sorted(fields))})")
    values = {}
    for name, f in fields.items():
        if name in data:
            values[name] = _coerce(hints[name], data[name], source, _join(key, name))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(source, _join(key, name), "missing required key")
    try:
        return cls(**values)
    except ValueError as exc:  # a dataclass's own __post_init__ check
        raise ConfigError(source, key, str(exc)) from None


def _join(key: str, name: Any) -> str:
    return f"{key}.{name}" if key else str(name)


def _coerce(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, key)
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(source, key, f"expected one of {list(get_args(tp))}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in get_args(tp):
            try:
                return _coerce(arg, value, source, key)
            except ConfigError:
                continue
        raise ConfigError(source, key, f"expected {tp}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, list):
            raise ConfigError(source, key, f"expected a list, got {value!r}")
        (item,) = get_args(tp)[:1]
        return tuple(_coerce(item, v, source, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is type(None):
        if value is not None:
            raise ConfigError(source, key, f"expected null, got {value!r}")
        return None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {value!r}")
        return float(value)
    if tp in (int, str, bool):
        if type(value) is not tp:
            raise ConfigError(source, key, f"expected {tp.__name__}, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {key}")  # pragma: no cover


def load_params(path: str | Path = "params.yaml") -> Params:
    """Load and check ``params.yaml``."""
    p = Path(path)
    data = read_yaml(p)
    return from_mapping(Params, data if data is not None else {}, str(p))
