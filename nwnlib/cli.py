"""The ``nwn`` command (argparse). ``nwn --help`` lists the commands; each lives in one function.

Commands: ``env`` (inspect an environment file), ``log`` (check and summarise a trajectory log),
``cases`` (the registered cases), ``generate`` (a dataset directory), ``replay`` (validate a log
against the NWN model). Later issues add monitor, simulate, train, evaluate, detect.
Errors in the user's input print ``nwn: error: ...`` naming the file and place, exit status 2.
Nothing imports this module (DESIGN.md §10).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter
from collections.abc import Sequence

from . import __version__


def _cmd_env(args: argparse.Namespace) -> int:
    from .env import load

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
        print(json.dumps(out, indent=2))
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


def _cmd_log(args: argparse.Namespace) -> int:
    from . import trajlog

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
        trajlog.write_text_atomic(args.frame, frame.to_csv(index=False, lineterminator="\n"))
    summary = {
        "path": args.log,
        "trajectories": n_traj,
        "steps": n_steps,
        "actions": n_actions,
        "robots": sorted(robots),
        "mean_steps": round(n_steps / n_traj, 3) if n_traj else None,
        "max_steps": max(lengths) if lengths else None,
    }
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_cases(args: argparse.Namespace) -> int:
    from .cases import CASES

    if args.json:
        print(json.dumps({c.name: {"normal": c.normal, "spurious": c.spurious, "kind": c.kind,
                                   "description": c.description} for c in CASES.values()}, indent=2))
        return 0
    for c in CASES.values():
        print(f"{c.name}  ({c.kind}): {c.description}")
        print(f"  normal:   {c.normal}")
        print(f"  spurious: {c.spurious}")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    import dataclasses

    from . import durations
    from .generate import GeneratorParams, generate

    params = GeneratorParams()
    changes = {k: v for k, v in (("semantics", args.semantics), ("max_steps", args.max_steps),
                                 ("noise_std", args.noise_std)) if v is not None}
    if args.unguided:
        changes["guided"] = False
    params = dataclasses.replace(params, **changes)
    table = durations.load(args.durations) if args.durations else None
    data = generate(args.case, args.n, args.seed, env=args.env, params=params, durations=table,
                    progress=not args.quiet)
    data.write(args.out)
    c = data.meta["counts"]
    print(f"{args.out}: {len(data.trajectories)} trajectories ({c['label_0']} normal, "
          f"{c['label_1']} spurious), mean {data.meta['mean_steps']} steps, "
          f"{c.get('relabelled', 0)} relabelled", file=sys.stderr)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from . import trajlog
    from .env import load
    from .replay import replay, to_csv_rows

    results = replay(load(args.env), args.mission, trajlog.read(args.log), args.semantics,
                     args.strict_end)
    for line in to_csv_rows(results):
        print(line)
    ok = sum(r.accepted for r in results)
    print(f"{ok}/{len(results)} trajectories accepted", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nwn",
        description="Nets-within-Nets multi-robot missions: model, generate, simulate, detect.")
    parser.add_argument("--version", action="version", version=f"nwnlib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("env", help="check an environment file and print its places and moves",
                       description="Load an environment (a YAML path or a shipped name such as "
                                   "shopping_mall), check it, and print it.")
    p.add_argument("env", metavar="ENV", help="environment YAML file or shipped name")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_env)

    p = sub.add_parser("log", help="check a trajectory log strictly and summarise it",
                       description="Parse a log in the authors' format (DESIGN.md §5); any "
                                   "malformed action is an error naming its line and column.")
    p.add_argument("log", metavar="LOG", help="trajectory log file")
    p.add_argument("--frame", metavar="CSV", help="also write one row per action to CSV")
    p.set_defaults(func=_cmd_log)

    p = sub.add_parser("cases", help="list the registered cases with their missions")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_cmd_cases)

    p = sub.add_parser("generate", help="generate a labelled dataset directory for a case",
                       description="Simulate the NWN of a case with the random policy and write "
                                   "trajectories.txt, labels.csv and meta.json (DESIGN.md §5).")
    p.add_argument("--case", required=True, help="a registered case (see `nwn cases`)")
    p.add_argument("--n", type=int, required=True, help="number of trajectories (even)")
    p.add_argument("--seed", type=int, required=True, help="dataset seed")
    p.add_argument("--env", default="shopping_mall", help="environment YAML or shipped name")
    p.add_argument("--semantics", choices=["post", "renew"], help="observation semantics (post)")
    p.add_argument("--durations", metavar="TABLE", help="duration table JSON from `nwn simulate`")
    p.add_argument("--max-steps", type=int, help="step limit of a run (200)")
    p.add_argument("--noise-std", type=float, help="multiplicative duration noise std (0.1)")
    p.add_argument("--unguided", action="store_true",
                   help="no dead-end guidance: avoid traps only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="dataset directory to write")
    p.set_defaults(func=_cmd_generate)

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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # e.g. `nwn cases | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ValueError, FileNotFoundError, KeyError, RuntimeError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"nwn: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
