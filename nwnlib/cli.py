"""The ``nwn`` command (argparse). ``nwn --help`` lists the commands; each is two functions side
by side: ``_add_<command>`` (its sub-parser and flags) and ``_cmd_<command>`` (what it does),
and :data:`COMMANDS` lists them in the help's order.

Commands: ``env`` (check an environment file and print it), ``log`` (check and summarise a
trajectory log), ``cases`` (the registered cases and their missions), ``generate`` (a labelled
dataset directory), ``replay`` (validate a log against the NWN model), ``simulate`` (VMAS
duration tables, replays and GIFs), ``train`` (a detector: the paper's Transformer, its
ablations, or the team detector), ``evaluate`` (a detector's metrics on a dataset), ``detect``
(score a log's trajectories, with ``--explain`` the step and robot to blame), ``watch`` (judge
runs while they happen: a JSON line per alarm, at the earliest step, with a witness), ``mine`` (learn
the mission, an LTLf formula, from labelled runs or benchmark traces), ``authors-dataset`` (a
dataset directory from a published log), ``reproduce`` (the pipeline: ``dvc repro``).

Every flag and output path is checked before any work starts. A command writes an output only
where nothing stands, or over a previous output of the same kind with ``--force``
(:mod:`nwnlib.data.outputs`). Errors in the user's input print one line
``nwn: error: <what>: <why>`` naming the flag, file, line or key, exit status 2; expected
conditions print ``nwn: warning: ...``; JSON output is strict (an undefined metric is ``null``
with a note). Nothing imports this module (docs/design.md §10).

>>> (sub,) = [a for a in build_parser()._actions if a.dest == "command"]
>>> doc = " ".join(__doc__.split())
>>> [c for c in sub.choices if f"``{c}`` (" not in doc]   # this docstring names every command
[]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import __version__


def _output(path: str | None, kind, args: argparse.Namespace, flag: str = "--out") -> None:
    """Check an output path before any work (:func:`nwnlib.data.outputs.check`)."""
    from .data import outputs

    if path is not None:
        outputs.check(path, kind, replace=args.force, label=f"{flag} {path}",
                      force_hint="--force")


def _add_force(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="replace a previous output of the same kind (never anything else)")


def _flag_error(exc: ValueError) -> ValueError:
    """A dataclass's ``field: why`` error as the flag's: ``--field-name: field: why``."""
    return ValueError(f"--{str(exc).split(':')[0].replace('_', '-')}: {exc}")


def _at_least(value: int | None, flag: str, low: int = 1) -> None:
    if value is not None and value < low:
        raise ValueError(f"{flag} {value}: expected an integer >= {low}")


def _strict(value: Any, notes: list[str], where: str = "") -> Any:
    """``value`` with every NaN or infinity replaced by ``None`` (a note says where)."""
    if isinstance(value, float) and not math.isfinite(value):
        why = "undefined: the runs have one label" if where.endswith("roc_auc") else \
            f"not a finite number ({value})"
        notes.append(f"{where}: {why}; written as null")
        return None
    if isinstance(value, dict):
        return {k: _strict(v, notes, f"{where}.{k}" if where else str(k)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v, notes, f"{where}[{i}]") for i, v in enumerate(value)]
    return value


def _json(value: dict[str, Any]) -> str:
    """Strict JSON text (no NaN): undefined numbers become ``null``, listed under ``notes``."""
    notes: list[str] = []
    out = _strict(value, notes)
    if notes:
        out["notes"] = list(out.get("notes", [])) + notes
    return json.dumps(out, indent=2, allow_nan=False)


def _add_env(sub: argparse._SubParsersAction) -> None:
    """``nwn env``: its sub-parser and flags."""
    p = sub.add_parser("env", help="check an environment file and print its places and moves",
                       description="Load an environment (a YAML path or a shipped name such as "
                                   "shopping_mall), check it, and print it.")
    p.add_argument("env", metavar="ENV", help="environment YAML file or shipped name")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_env)


def _cmd_env(args: argparse.Namespace) -> int:
    from .core.env import load

    env = load(args.env)
    if args.json:
        out = {
            "name": env.name,
            "source": env.source,
            "places": {p: sorted(env.labels(p)) for p in env.places},
            "moves": [[a, b, s] for a, b, s in env.directed_moves()],
            "capacity": {p: env.capacity(p) for p in env.places},
            "robots": [{"id": r.id, "start": r.start, "class": r.cls} for r in env.robots],
            "geometry": env.geometry is not None,
        }
        print(_json(out))
        return 0
    print(f"{env.name} ({env.source})")
    print(f"  {len(env.places)} places, {len(env.moves)} directed moves, "
          f"{env.n_robots} robots, geometry: {'yes' if env.geometry else 'no'}")
    for p in env.places:
        moves = ", ".join(f"{b} {env.duration(p, b):g}s" for b in env.neighbours(p))
        print(f"  {p:>4} {{{','.join(sorted(env.labels(p)))}}} cap {env.capacity(p)}: {moves}")
    starts = Counter(r.start for r in env.robots)
    print("  start: " + ", ".join(f"{n} in {p}" for p, n in starts.items()))
    return 0


def _frame_kind():
    from .data import outputs, trajlog

    return outputs.CSV_HEADERS("log frame (CSV)", ",".join(trajlog.FRAME_COLUMNS))


def _add_log(sub: argparse._SubParsersAction) -> None:
    """``nwn log``: its sub-parser and flags."""
    p = sub.add_parser("log", help="check a trajectory log strictly and summarise it",
                       description="Parse a log in the authors' format (docs/design.md §5); any "
                                   "malformed action is an error naming its line and column.")
    p.add_argument("log", metavar="LOG", help="trajectory log file")
    p.add_argument("--frame", metavar="CSV", help="also write one row per action to CSV")
    _add_force(p)
    p.set_defaults(func=_cmd_log)


def _cmd_log(args: argparse.Namespace) -> int:
    from .data import outputs, trajlog

    _output(args.frame, _frame_kind(), args, "--frame")
    n_traj = n_steps = n_actions = 0
    robots: set[int] = set()
    lengths: Counter[int] = Counter()
    for traj in trajlog.iter_read(args.log):
        n_traj += 1
        n_steps += len(traj)
        lengths[len(traj)] += 1
        for step in traj:
            n_actions += len(step)
            robots.update(a.robot for a in step)
    if args.frame:
        frame = trajlog.to_frame(trajlog.read(args.log))
        outputs.write_text(args.frame, frame.to_csv(index=False, lineterminator="\n"),
                           _frame_kind(), replace=args.force)
    summary = {
        "path": args.log,
        "trajectories": n_traj,
        "steps": n_steps,
        "actions": n_actions,
        "robots": sorted(robots),
        "mean_steps": round(n_steps / n_traj, 3) if n_traj else None,
        "max_steps": max(lengths) if lengths else None,
    }
    print(_json(summary))
    return 0


def _add_cases(sub: argparse._SubParsersAction) -> None:
    """``nwn cases``: its sub-parser and flags."""
    p = sub.add_parser("cases", help="list the registered cases with their missions")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_cases)


def _cmd_cases(args: argparse.Namespace) -> int:
    from .data.cases import CASES

    if args.json:
        print(_json({c.name: {"normal": c.normal, "spurious": c.spurious, "kind": c.kind,
                              "description": c.description} for c in CASES.values()}))
        return 0
    for c in CASES.values():
        print(f"{c.name}  ({c.kind}): {c.description}")
        print(f"  normal:   {c.normal}")
        print(f"  spurious: {c.spurious}")
    return 0


def _add_generate(sub: argparse._SubParsersAction) -> None:
    """``nwn generate``: its sub-parser and flags."""
    from .data.generate import GeneratorParams

    gen = GeneratorParams()
    p = sub.add_parser("generate", help="generate a labelled dataset directory for a case",
                       description="Simulate the NWN of a case with the random policy and write "
                                   "trajectories.txt, labels.csv and meta.json (docs/design.md §5).")
    p.add_argument("--case", required=True, help="a registered case (see `nwn cases`)")
    p.add_argument("--n", type=int, required=True, help="number of trajectories (even)")
    p.add_argument("--seed", type=int, required=True, help="dataset seed")
    p.add_argument("--env", default="shopping_mall", help="environment YAML or shipped name")
    p.add_argument("--semantics", choices=["post", "renew"],
                   help=f"observation semantics ({gen.semantics})")
    p.add_argument("--durations", metavar="TABLE", help="duration table JSON from `nwn simulate`")
    p.add_argument("--profile-table", action="append", metavar="PROFILE=TABLE",
                   help="low_level: the anomalous robot's table, e.g. slow=slow.json (repeatable)")
    p.add_argument("--max-steps", type=int, help=f"step limit of a run ({gen.max_steps})")
    p.add_argument("--noise-std", type=float,
                   help=f"multiplicative duration noise std ({gen.noise_std})")
    p.add_argument("--unguided", action="store_true",
                   help="no dead-end guidance: avoid traps only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="dataset directory to write (must not exist)")
    _add_force(p)
    p.set_defaults(func=_cmd_generate)


def _cmd_generate(args: argparse.Namespace) -> int:
    import dataclasses

    from .data import durations, trajlog
    from .data.cases import get as get_case
    from .data.generate import GeneratorParams, generate

    _output(args.out, trajlog.DATASET, args)
    try:
        get_case(args.case)
    except KeyError as exc:
        raise ValueError(f"--case: {exc.args[0]}") from None
    if args.n < 2 or args.n % 2:
        raise ValueError(f"--n {args.n}: expected an even integer >= 2 (half normal, half "
                         "spurious)")
    params = GeneratorParams()
    changes = {k: v for k, v in (("semantics", args.semantics), ("max_steps", args.max_steps),
                                 ("noise_std", args.noise_std)) if v is not None}
    if args.unguided:
        changes["guided"] = False
    try:
        params = dataclasses.replace(params, **changes)
    except ValueError as exc:
        raise _flag_error(exc) from None
    profiles = {}
    for spec in args.profile_table or []:
        name, _, path = spec.partition("=")
        if not path or name not in ("slow", "fast"):
            raise ValueError(f"--profile-table {spec!r}: expected PROFILE=TABLE with PROFILE slow "
                             "or fast, e.g. slow=slow.json")
        profiles[name] = durations.load(path)
    table = durations.load(args.durations) if args.durations else None
    data = generate(args.case, args.n, args.seed, env=args.env, params=params, durations=table,
                    profile_tables=profiles, progress=not args.quiet)
    data.write(args.out, replace=args.force)
    c = data.meta["counts"]
    print(f"{args.out}: {len(data.trajectories)} trajectories ({c['label_0']} normal, of which "
          f"{c.get('relabelled_kept', 0)} relabelled runs; {c['label_1']} spurious), mean "
          f"{data.meta['mean_steps']} steps", file=sys.stderr)
    return 0


def _add_replay(sub: argparse._SubParsersAction) -> None:
    """``nwn replay``: its sub-parser and flags."""
    p = sub.add_parser("replay", help="check a log against the NWN model of an environment and mission",
                       description="Replay every trajectory; CSV on stdout: index,accepted,"
                                   "first_illegal_step,reason.")
    p.add_argument("--env", required=True, help="environment YAML or shipped name")
    p.add_argument("--mission", required=True, help="LTLf mission formula")
    p.add_argument("--semantics", choices=["post", "renew"], default="post")
    p.add_argument("--strict-end", action="store_true",
                   help="a step after the mission is first satisfied is illegal")
    p.add_argument("log", metavar="LOG", help="trajectory log file")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    from .core.env import load
    from .data import trajlog
    from .data.replay import replay, to_csv_rows

    results = replay(load(args.env), args.mission, trajlog.read(args.log), args.semantics,
                     args.strict_end)
    for line in to_csv_rows(results):
        print(line)
    ok = sum(r.accepted for r in results)
    print(f"{ok}/{len(results)} trajectories accepted", file=sys.stderr)
    return 0


def _robot_profiles(specs: Sequence[str] | None) -> dict[int, str]:
    profiles = {}
    for spec in specs or []:
        rid, _, name = spec.partition("=")
        if not rid.startswith("r") or not rid[1:].isdigit() or not name:
            raise ValueError(f"--robot-profile {spec!r}: expected r<id>=<profile>, e.g. r2=slow")
        profiles[int(rid[1:])] = name
    return profiles


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    """``nwn simulate``: its sub-parser and flags."""
    from .lowlevel.params import PROFILES, SimulationParams

    p = sub.add_parser("simulate", help="measure a duration table in VMAS, or replay a trajectory",
                       description="Low-level simulation (VMAS + OMPL RRT* + potential fields): "
                                   "a duration table of every directed move (--out), or a replay "
                                   "of one logged trajectory (--replay, optionally --gif).")
    p.add_argument("--env", default="shopping_mall", help="environment YAML or shipped name")
    p.add_argument("--out", metavar="TABLE", help="duration table JSON to write")
    p.add_argument("--repeats", type=int,
                   help=f"samples per directed move ({SimulationParams().repeats})")
    p.add_argument("--profile", help="profile of the measured robot: "
                   f"{', '.join(PROFILES)} (nominal)")
    p.add_argument("--seed", type=int, default=0, help="planner and sampling seed (0)")
    p.add_argument("--replay", metavar="LOG", help="replay a trajectory of this log")
    p.add_argument("--index", type=int, default=0, help="which trajectory of --replay (0)")
    p.add_argument("--gif", metavar="OUT.gif", help="write the replay as an animated GIF")
    p.add_argument("--frame-every", type=int, default=5,
                   help="simulation steps per GIF frame (5)")
    p.add_argument("--robot-profile", action="append", metavar="rID=PROFILE",
                   help="anomaly profile of one robot in the replay, e.g. r2=slow")
    _add_force(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import dataclasses

    from .core.env import load
    from .data import durations, outputs
    from .lowlevel.params import PROFILES, SimulationParams

    _at_least(args.repeats, "--repeats")
    _at_least(args.frame_every, "--frame-every")
    if args.profile is not None and args.profile not in PROFILES:
        raise ValueError(f"--profile {args.profile!r}: expected one of {', '.join(PROFILES)}")
    if (args.out is None) == (args.replay is None):
        raise ValueError("give one of --out TABLE (a duration table) and --replay LOG")
    if args.gif and not args.replay:
        raise ValueError("--gif: only with --replay LOG")
    if args.replay and args.profile is not None:
        raise ValueError("--profile: for --out tables; a replay takes --robot-profile rID=PROFILE")
    if args.out and args.robot_profile:
        raise ValueError("--robot-profile: for --replay; a table takes --profile PROFILE")
    profile = args.profile or "nominal"
    _output(args.out, durations.TABLE, args)
    _output(args.gif, outputs.GIF, args, "--gif")
    env = load(args.env)
    params = SimulationParams()
    if args.repeats is not None:
        params = dataclasses.replace(params, repeats=args.repeats)
    if args.replay:
        from .data import trajlog
        from .lowlevel.simulate import TrajectoryError, check_profiles, check_trajectory

        trajs = trajlog.read(args.replay)
        if not 0 <= args.index < len(trajs):
            raise ValueError(f"--index {args.index}: {args.replay} has no trajectory "
                             f"{args.index} (it has {len(trajs)})")
        profiles = _robot_profiles(args.robot_profile)
        check_profiles(env, profiles, label="--robot-profile")
        try:
            check_trajectory(env, trajs[args.index], where=f"trajectory {args.index}")
        except TrajectoryError as exc:
            line = trajlog.line_of(args.replay, args.index, exc.step)
            raise ValueError(f"{args.replay}:{line}: trajectory {args.index} step {exc.step}: "
                             f"{exc.why}") from None
        from .lowlevel.render import render_gif
        from .lowlevel.simulate import Simulator

        sim = Simulator(env, params, args.seed)
        if args.gif:
            n = render_gif(sim, trajs[args.index], args.gif, frame_every=args.frame_every,
                           profiles=profiles, replace=args.force)
            print(f"{args.gif}: {n} frames", file=sys.stderr)
        else:
            out = sim.execute(trajs[args.index], profiles=profiles)
            for k, (step, ds) in enumerate(zip(trajs[args.index], out.durations, strict=True)):
                print(" ".join(f"r{a.robot} p{a.p_start}->p{a.p_end} {d:.2f}s (log {a.duration})"
                               for a, d in zip(step, ds, strict=True)) + f"  [step {k}]")
        return 0
    from .lowlevel.simulate import duration_table

    table = duration_table(env, params, args.seed, profile, progress=not args.quiet)
    durations.save(table, args.out, replace=args.force)
    print(f"{args.out}: {len(table.moves)} moves x {params.repeats} repeats, profile "
          f"{profile}, {len(table.meta['failures'])} failures", file=sys.stderr)
    return 0


def _model_config(spec: str | None):
    from .detect.detectors import NAMES as CONFIGS
    from .detect.model import ModelConfig

    if spec is None:
        return CONFIGS["paper"]
    if spec in CONFIGS:
        return CONFIGS[spec]
    from .core.env import read_yaml
    from .experiments.config import from_mapping

    if not Path(spec).is_file():
        why = "a directory" if Path(spec).is_dir() else "no such file"
        raise ValueError(f"--config {spec}: neither a named configuration ({', '.join(CONFIGS)}) "
                         f"nor a YAML file ({why})")
    return from_mapping(ModelConfig, read_yaml(spec), spec)


def _curves_kind():
    from .data import outputs

    return outputs.CSV_HEADERS("training curves (CSV)", "epoch,")


def _add_train(sub: argparse._SubParsersAction) -> None:
    """``nwn train``: its sub-parser and flags."""
    from .detect.detector_params import DEVICES, TeamConfig, TrainConfig

    p = sub.add_parser("train", help="train a detector on a dataset directory",
                       description="Split 80/10/10 (stratified, seeded, no trajectory in two "
                                   "splits), train, pick the threshold on validation, report the "
                                   "test metrics as JSON; writes MODEL and MODEL.curves.csv.")
    p.add_argument("--data", required=True, help="dataset directory (log + labels.csv)")
    p.add_argument("--config", help="paper (default), onehot, raw, mean_pool, reduced_heads, "
                   "increased_heads (the paper's detector and its ablations), team (step tokens "
                   "of the team's state and timing, a GRU), or a YAML file of ModelConfig keys")
    p.add_argument("--seed", type=int, default=TrainConfig().seed,
                   help=f"split and initialisation seed ({TrainConfig().seed})")
    p.add_argument("--epochs", type=int, help=f"maximum epochs (the paper configurations "
                   f"{TrainConfig().epochs}, team {TeamConfig().epochs})")
    p.add_argument("--device", choices=DEVICES, default="auto",
                   help="where to train: auto (CUDA when torch sees one, else the CPU), cpu, cuda")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True,
                   help="checkpoint file to write (must not exist), and OUT.curves.csv")
    _add_force(p)
    p.set_defaults(func=_cmd_train)


def _cmd_train(args: argparse.Namespace) -> int:
    import dataclasses

    from .data import outputs, trajlog
    from .detect import detectors, train

    _at_least(args.epochs, "--epochs")
    _output(args.out, outputs.CHECKPOINT, args)
    _output(f"{args.out}.curves.csv", _curves_kind(), args)
    tc = train.TrainConfig(seed=args.seed, device=args.device)
    if args.epochs is not None:
        tc = dataclasses.replace(tc, epochs=args.epochs)
    config = _model_config(args.config)
    if args.epochs is not None and "epochs" in {f.name for f in dataclasses.fields(config)}:
        config = dataclasses.replace(config, epochs=args.epochs)
    data = trajlog.read_dataset(args.data)
    try:
        result = detectors.fit(data.trajectories, data.y, config, tc, progress=not args.quiet)
    except ValueError as exc:
        raise ValueError(f"--data {args.data}: {exc}") from None
    p = detectors.trained(result).predict([data.trajectories[i] for i in result.split.test])
    test = train.metrics([data.y[i] for i in result.split.test], p, result.threshold)
    extra = {"data": str(args.data), "dataset_hash": train.dataset_hash(data.trajectories),
             "test_indices": list(result.split.test), "test_metrics": test,
             "split": {"train": len(result.split.train), "val": len(result.split.val),
                       "test": len(result.split.test), "duplicates": result.split.duplicates,
                       "conflicts": result.split.conflicts}}
    detectors.save(args.out, result, tc, extra, replace=args.force)
    outputs.write_text(f"{args.out}.curves.csv", train.curves_csv(result.history), _curves_kind(),
                       replace=args.force)
    print(_json({"test": test, "threshold": result.threshold, "best_epoch": result.best_epoch,
                 "epochs": len(result.history), "seconds": round(result.seconds, 2),
                 "device": train.resolve_device(tc.device).type,
                 **{k: v for k, v in extra.items() if k == "split"}}))
    return 0


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    """``nwn evaluate``: its sub-parser and flags."""
    p = sub.add_parser("evaluate", help="metrics of a detector on a dataset directory (JSON)")
    p.add_argument("--model", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", choices=["all", "test"], default="all",
                   help="all trajectories, or the test split of the training run")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .data import trajlog
    from .detect import detectors, train

    det = detectors.load(args.model)
    ck = det.checkpoint
    data = trajlog.read_dataset(args.data)
    idx = list(range(len(data.trajectories)))
    if args.split == "test":
        if ck["extra"].get("dataset_hash") != train.dataset_hash(data.trajectories):
            raise ValueError(f"--split test: {args.data} is not the dataset {args.model} was "
                             "trained on (use --split all)")
        idx = list(ck["extra"]["test_indices"])
    p = det.predict([data.trajectories[i] for i in idx])
    print(_json(train.metrics([data.y[i] for i in idx], p, det.threshold)))
    return 0


def _scores_kind():
    from .data import outputs

    return outputs.CSV_HEADERS("scores (CSV)", "index,score,label")


def _add_detect(sub: argparse._SubParsersAction) -> None:
    """``nwn detect``: its sub-parser and flags."""
    p = sub.add_parser("detect", help="score every trajectory of a log (CSV: index,score,label)")
    p.add_argument("--model", required=True)
    p.add_argument("log", metavar="LOG")
    p.add_argument("--explain", action="store_true",
                   help="add the step and robot with the highest blame (gradient x input) of each "
                        "flagged trajectory (columns step,robot)")
    p.add_argument("--out", metavar="CSV", help="write the CSV here instead of stdout")
    _add_force(p)
    p.set_defaults(func=_cmd_detect)


def _cmd_detect(args: argparse.Namespace) -> int:
    from .data import outputs, trajlog
    from .detect import detectors

    _output(args.out, _scores_kind(), args)
    det = detectors.load(args.model)
    threshold = det.threshold
    trajs = trajlog.read(args.log)
    p = det.predict(trajs)
    lines = []
    if not args.explain:
        lines.append("index,score,label")
        lines += [f"{i},{s:.6f},{int(s >= threshold)}" for i, s in enumerate(p)]
    else:
        flagged = [i for i, s in enumerate(p) if s >= threshold]
        blame = dict(zip(flagged, det.explain([trajs[i] for i in flagged]), strict=True))
        lines.append("index,score,label,step,robot")  # step: 0-based log step of the highest blame
        for i, s in enumerate(p):
            where = f"{blame[i].step},r{blame[i].robot}" if i in blame else ","
            lines.append(f"{i},{s:.6f},{int(s >= threshold)},{where}")
    text = "\n".join(lines) + "\n"
    if args.out:
        outputs.write_text(args.out, text, _scores_kind(), replace=args.force)
        print(f"{args.out}: {len(trajs)} trajectories scored, {sum(s >= threshold for s in p)} "
              "flagged", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _add_watch(sub: argparse._SubParsersAction) -> None:
    """``nwn watch``: its sub-parser and flags."""
    p = sub.add_parser("watch", help="judge runs while they happen: one JSON line per alarm",
                       description="Judge every run of SOURCE step by step and print one JSON "
                                   "line per alarm as soon as it is raised: {run, step, detector, "
                                   "robots, witness}. At most one alarm per run and detector; "
                                   "the monitors raise it after the first step after which no "
                                   "continuation satisfies the formula (or at the end of a run "
                                   "that ends unsatisfied), the learned detectors after the "
                                   "first step whose score reaches the threshold.")
    p.add_argument("source", metavar="SOURCE", help="a log in the authors' format or the JSON-"
                   "lines step form (docs/semantics.md); - for standard input")
    p.add_argument("--env", required=True, help="environment YAML or shipped name (the team's "
                   "start places and labels)")
    p.add_argument("--semantics", choices=["post", "renew"], default="post",
                   help="observation semantics of the monitors (post)")
    p.add_argument("--mission", metavar="FORMULA", help="monitor this LTLf formula exactly "
                   "(detector monitor)")
    p.add_argument("--mined", metavar="FILE.json", help="monitor the formula nwn mine wrote "
                   "(detector mined)")
    p.add_argument("--model", metavar="CHECKPOINT", action="append", default=[],
                   help="a team or paper detector checkpoint, scored after every step "
                        "(repeatable, one per family)")
    p.add_argument("--validation", metavar="DIR", help="dataset directory whose normal runs "
                   "choose each --model's threshold (the checkpoint's own validation split when "
                   "it was trained on this directory)")
    p.add_argument("--false-alarms", type=float, default=0.01,
                   help="share of normal runs with an alarm the threshold allows (0.01)")
    p.add_argument("--threshold", type=float, help="instead of --validation: the score at "
                   "which one --model raises its alarm")
    p.add_argument("--threads", type=int, default=1, help="torch threads of the --model "
                   "detectors (1: a step's small operations gain nothing from more)")
    p.add_argument("--follow", action="store_true", help="SOURCE is still being written: read "
                   "on at its end (like tail -f) until interrupted or --idle-exit")
    p.add_argument("--idle-exit", type=float, metavar="SECONDS",
                   help="with --follow: stop after this long without new lines")
    p.add_argument("--form", choices=["auto", "log", "jsonl"], default="auto",
                   help="SOURCE's form (auto: JSON lines when its first line opens with {)")
    p.add_argument("--summary", action="store_true", help="also one line at the end of each run: "
                   "{run, end: true, verdict, steps, alarms}")
    p.set_defaults(func=_cmd_watch)


def _watch_learned(args: argparse.Namespace, env):
    """The --model detectors with their thresholds (chosen before any run is read)."""
    from .data import trajlog
    from .detect import detectors, online

    if not args.model:
        if args.validation or args.threshold is not None:
            raise ValueError(f"--{'validation' if args.validation else 'threshold'}: for --model")
        return []
    if args.threshold is not None and (len(args.model) > 1 or args.validation):
        raise ValueError("--threshold: one --model and no --validation")
    if args.threshold is None and not args.validation:
        raise ValueError("--model: give --validation DIR (its normal runs choose the threshold "
                         "for --false-alarms) or --threshold SCORE")
    _at_least(args.threads, "--threads")
    import torch

    torch.set_num_threads(args.threads)
    start = {r.id: env.place_id(r.start) for r in env.robots}
    loaded = [detectors.load(m) for m in args.model]
    seen = Counter(d.family for d in loaded)
    if max(seen.values()) > 1:
        raise ValueError(f"--model: one checkpoint per family, got {dict(seen)}")
    if args.threshold is not None:
        return [online.Learned(loaded[0], args.threshold, start)]
    data = trajlog.read_dataset(args.validation)
    out = []
    for path, d in zip(args.model, loaded, strict=True):
        runs, where = online.validation_normal_runs(d, data)
        if not runs:
            raise ValueError(f"--validation {args.validation}: no normal run (label 0) {where}")
        t = online.prefix_threshold(online.Learned(d, 0.0, start).prefix_scores(runs),
                                    args.false_alarms)
        print(f"nwn watch: {path}: threshold {t:.6f} for {args.false_alarms:g} false alarms per "
              f"normal run, on {len(runs)} normal runs {where}", file=sys.stderr)
        out.append(online.Learned(d, t, start))
    return out


def _cmd_watch(args: argparse.Namespace) -> int:
    from . import ltl
    from .core.env import load as load_env
    from .data import stream
    from .detect import online
    from .detect.watch import Watch

    if args.idle_exit is not None and (not args.follow or args.idle_exit <= 0):
        raise ValueError("--idle-exit: a positive number of seconds, with --follow")
    if args.follow and args.source == "-":
        raise ValueError("--follow: for a file; standard input is read until it ends")
    if args.source != "-" and not os.path.isfile(args.source):
        raise ValueError(f"{args.source}: no such file")
    if not 0 <= args.false_alarms < 1:
        raise ValueError(f"--false-alarms: expected a share in [0, 1), got {args.false_alarms}")
    env = load_env(args.env)
    formulas = {}
    if args.mission:
        try:
            formulas["monitor"] = ltl.parse(args.mission)
        except ltl.LTLSyntaxError as exc:
            raise ValueError(f"--mission: {exc}") from None
    if args.mined:
        formulas["mined"] = online.mined_formula(args.mined)
    learned = _watch_learned(args, env)
    if not formulas and not learned:
        raise ValueError("give a detector: --mission FORMULA, --mined FILE.json or --model "
                         "CHECKPOINT")
    monitors = online.Monitors(formulas, env, args.semantics) if formulas else None
    label = "<stdin>" if args.source == "-" else args.source
    watch = Watch(monitors, learned, label, summary=args.summary,
                         stepwise=args.follow or args.source == "-",
                         warn=lambda m: print(f"nwn: warning: {m}", file=sys.stderr, flush=True))
    out = sys.stdout
    events = stream.events(args.source, follow=args.follow, form=args.form,
                           idle_exit=args.idle_exit, label=label)
    for event in events:
        for line in watch.feed(event):
            out.write(json.dumps(line) + "\n")
            out.flush()
    for line in watch.close():
        out.write(json.dumps(line) + "\n")
    out.flush()
    c = watch.counts
    print(f"nwn watch: {c['runs']} runs, {c['steps']} steps, {c['alarms']} alarms"
          + (f", {c['unreadable']} unreadable runs" if c["unreadable"] else ""), file=sys.stderr)
    return 0


def _add_authors_dataset(sub: argparse._SubParsersAction) -> None:
    """``nwn authors-dataset``: its sub-parser and flags."""
    p = sub.add_parser("authors-dataset", help="a dataset directory from an authors' log and "
                       "its label segments")
    p.add_argument("file", metavar="FILE", help="one of the authors' published logs")
    p.add_argument("--preset", help="segments of a published file, e.g. ShoppingMall/Dataset2")
    p.add_argument("--segments", help="segments as START:END=LABEL,..., e.g. 0:1000=0,1000:2000=1")
    p.add_argument("--out", required=True, help="dataset directory to write (must not exist)")
    _add_force(p)
    p.set_defaults(func=_cmd_authors_dataset)


def _cmd_authors_dataset(args: argparse.Namespace) -> int:
    from .data import authors, trajlog

    _output(args.out, trajlog.DATASET, args)
    if (args.preset is None) == (args.segments is None):
        raise ValueError("give exactly one of --preset NAME and --segments A:B=L,...")
    segments = authors.preset(args.preset) if args.preset else authors.parse_segments(args.segments)
    out = authors.build(args.file, segments, args.out, source=args.preset or str(args.file),
                        replace=args.force)
    print(f"{out}: {sum(b - a for a, b, _, _ in segments)} trajectories", file=sys.stderr)
    return 0


def _mined_kind():
    from .data import outputs

    return outputs.JSON_WITH("mined formula (JSON)", "formula", "train")


def _add_mine(sub: argparse._SubParsersAction) -> None:
    """``nwn mine``: its sub-parser and flags."""
    from .ltl.patterns import FAMILIES
    from .ltl.search import LearnParams

    learn = LearnParams()
    off = ", ".join(f"--{f.option}" for f in FAMILIES.values() if f.option and not getattr(learn, f.option))
    p = sub.add_parser("mine", help="learn the mission (an LTLf formula) from labelled runs",
                       description="Learn an LTLf formula that the normal runs (label 0) of a "
                                   "dataset directory satisfy and its spurious runs (label 1) "
                                   "violate: ordered visits, avoidances, guards, responses, "
                                   "precedences and repeated visits (ordered phases, factors and "
                                   f"positions from the start with {off}) combined by & and |, "
                                   "or, where those do not fit, a formula of the general LTLf "
                                   "search. JSON on stdout: formula, size, seconds, "
                                   "consistent, train counts (and test counts with --test). Exit "
                                   "status 3 (the JSON still printed) when the formula "
                                   "misclassifies more training runs than --max-error allows.")
    p.add_argument("--data", help="dataset directory (log + labels.csv)")
    p.add_argument("--traces", metavar="FILE.json", help="instead of --data: a file of the "
                   "LTLf-learning benchmark format (positive_traces: label 0; .json.gz too)")
    p.add_argument("--env", help="environment YAML or shipped name (default: the dataset's "
                   "meta.json environment, else shopping_mall)")
    p.add_argument("--semantics", choices=["post", "renew"],
                   help="observation semantics (default: the dataset's, else post)")
    p.add_argument("--test", help="dataset directory (with --traces: a benchmark file) to test "
                   "the learned formula on")
    p.add_argument("--budget", type=float, help=f"search time in seconds ({learn.budget:g}); "
                   "anytime: the best formula so far when it ends, within about 10 %%; memory "
                   f"bounded (at most {learn.beam} chains kept per length)")
    p.add_argument("--max-size", type=int,
                   help=f"largest formula, in syntax-tree nodes ({learn.max_size})")
    p.add_argument("--max-error", type=float,
                   help="share of the runs the formula may misclassify, for noisy labels "
                        f"({learn.max_error:g})")
    p.add_argument("--seed", type=int, help=f"seed of the held-out validation split ({learn.seed})")
    p.add_argument("--prefer", choices=["specific", "smallest"],
                   help="the formula kept when both fit the held-out runs equally: the most "
                        f"specific or the smallest ({learn.prefer})")
    p.add_argument("--strict", action="store_true",
                   help="also ordered visits with strict links, F(a & X F b)")
    for fam in FAMILIES.values():   # the pattern families a flag switches (the registry's)
        if fam.option:
            on = getattr(learn, fam.option)
            p.add_argument(f"--{fam.option}", action=argparse.BooleanOptionalAction, default=None,
                           help=f"{fam.help} ({'on' if on else 'off'} by default)")
    p.add_argument("--out", metavar="FILE.json", help="also write the JSON here")
    _add_force(p)
    p.set_defaults(func=_cmd_mine)


def _cmd_mine(args: argparse.Namespace) -> int:
    from .data import outputs
    from .data.mine import mine_dataset, mine_traces
    from .ltl.learn import LearnParams
    from .ltl.patterns import FAMILIES

    if (args.data is None) == (args.traces is None):
        raise ValueError("give one of --data DIR (a dataset directory) and --traces FILE.json")
    if args.traces and (args.env or args.semantics):
        raise ValueError(f"--{'env' if args.env else 'semantics'}: for --data; benchmark "
                         "traces are letters already")
    _output(args.out, _mined_kind(), args)
    options = {k: v for k, v in (("budget", args.budget), ("max_size", args.max_size),
                                 ("max_error", args.max_error), ("seed", args.seed),
                                 ("prefer", args.prefer))
               if v is not None}
    options["strict"] = args.strict
    options.update({f.option: getattr(args, f.option) for f in FAMILIES.values()
                    if f.option and getattr(args, f.option) is not None})
    try:
        params = LearnParams(**options)
    except ValueError as exc:
        raise _flag_error(exc) from None
    if args.traces:
        result = mine_traces(args.traces, test=args.test, params=params)
    else:
        result = mine_dataset(args.data, env=args.env, semantics=args.semantics, test=args.test,
                              params=params)
    text = _json(result.as_dict()) + "\n"
    if args.out:
        outputs.write_text(args.out, text, _mined_kind(), replace=args.force)
    sys.stdout.write(text)
    if not result.learned.consistent:   # the JSON says so too: a formula that does not fit
        t = result.learned.train
        print(f"nwn: the learned formula misclassifies {t.errors} of the {t.n} training runs "
              f"(--max-error allows {result.learned.allowed_errors}): exit status 3",
              file=sys.stderr)
        return 3
    return 0


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    """``nwn reproduce``: listed here; its own options are :func:`nwnlib.experiments.reproduce.cli`'s
    (:func:`main` hands it the arguments before this parser sees them)."""
    sub.add_parser("reproduce", add_help=False,
                   help="run the pipeline (dvc repro) saying what runs and how far it is; "
                        "`nwn reproduce --help` for its options")


#: the commands in the order ``nwn --help`` lists them: each adds its flags beside its function
COMMANDS = (_add_env, _add_log, _add_cases, _add_generate, _add_replay, _add_simulate, _add_train,
            _add_evaluate, _add_detect, _add_watch, _add_mine, _add_authors_dataset, _add_reproduce)


def build_parser() -> argparse.ArgumentParser:
    """The ``nwn`` parser: every command of :data:`COMMANDS` with its flags."""
    parser = argparse.ArgumentParser(
        prog="nwn",
        description="Nets-within-Nets multi-robot missions: model, generate, simulate, detect.")
    parser.add_argument("--version", action="version", version=f"nwnlib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """An expected condition: one line on stderr, no source line."""
    print(f"nwn: warning: {message}", file=sys.stderr)


def _run(func, *args) -> int:
    try:
        return func(*args)
    except BrokenPipeError:  # e.g. `nwn cases | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("nwn: interrupted", file=sys.stderr)
        return 130
    except (ValueError, KeyError, RuntimeError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"nwn: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:   # a file that cannot be opened, read or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"nwn: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug of ours: one line, the trace on request
        if os.environ.get("NWN_TRACEBACK"):
            raise
        print(f"nwn: internal error (a bug; NWN_TRACEBACK=1 shows where): "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        if argv[:1] == ["reproduce"]:   # its own options, the rest passed on to dvc repro
            from .experiments import reproduce

            return _run(reproduce.cli, argv[1:])
        args = build_parser().parse_args(argv)
        return _run(args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
