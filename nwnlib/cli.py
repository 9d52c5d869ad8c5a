"""The ``nwn`` command (argparse). ``nwn --help`` lists the commands; each lives in one function.

Commands so far: ``env`` (inspect an environment file), ``log`` (check and summarise a trajectory
log). Later issues add generate, replay, monitor, simulate, train, evaluate, detect, cases.
Errors in the user's input print ``nwn: error: ...`` naming the file and place, exit status 2.
Nothing imports this module (DESIGN.md §10).
"""

from __future__ import annotations

import argparse
import json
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"nwn: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
