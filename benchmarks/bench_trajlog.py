"""Benchmark: parse the authors' 16 ShoppingMall dataset logs (docs/design.md §5).

Prints actions/s of ``nwnlib.data.trajlog.read`` and of a naive reader run in the same process: one
``re.match`` per action building the same ``Action`` objects (what the authors' notebook does),
and the ratio. Goal: >= 1M actions/s and >= 3x the naive loop. Best of ``--repeat`` runs each.

    python benchmarks/bench_trajlog.py [--data DIR] [--repeat 3]
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import re
import time
from pathlib import Path

from _machine import cpu_model

from nwnlib import trajlog
from nwnlib.data.trajlog import Action

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT / "data" / "authors" / "ShoppingMall"   # vendored (data/authors/README.md)
NAIVE_RE = re.compile(r"r(\d+)\((\d+(?:\.\d+)?)\):p(\d+)\(([^)]+)\),p(\d+)\(([^)]+)\)")


def naive_read(path: Path) -> list:
    """The per-action regex loop: split blocks, lines, actions; ``re.match`` each one."""
    out = []
    for block in path.read_text(encoding="utf-8").strip().split("\n\n"):
        traj = []
        for line in block.strip().split("\n"):
            step = []
            for text in line.strip().split("-"):
                m = NAIVE_RE.match(text.strip())
                if m is None:
                    raise ValueError(f"{path}: bad action {text!r}")
                r, d, ps, ys, pe, ye = m.groups()
                step.append(Action(int(r), float(d), int(ps), int(pe),
                                   frozenset(ys.split(",")), frozenset(ye.split(","))))
            traj.append(tuple(step))
        out.append(tuple(traj))
    return out


def best_time(fn, files, repeat):
    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = [fn(f) for f in files]
        best = min(best, time.perf_counter() - t0)
        del result[:-1]
    return best, result


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    files = sorted(args.data.glob("Dataset*.txt"))
    packed = sorted(args.data.glob("Dataset*.txt.gz"))
    if not files and packed:   # the vendored copies: parse their text, not the gunzip
        import gzip
        import tempfile

        plain = Path(tempfile.mkdtemp(prefix="nwn-logs-"))
        for f in packed:
            (plain / f.name.removesuffix(".gz")).write_bytes(gzip.decompress(f.read_bytes()))
        files = sorted(plain.glob("Dataset*.txt"))
    if not files:
        raise SystemExit(f"no Dataset*.txt(.gz) under {args.data} (pass --data DIR)")
    ours = [trajlog.read(f) for f in files]
    naive = [naive_read(f) for f in files]
    assert ours == naive, "the two readers disagree"
    n_actions = sum(len(s) for d in ours for t in d for s in t)
    n_traj = sum(len(d) for d in ours)
    t_ours, _ = best_time(trajlog.read, files, args.repeat)
    t_naive, _ = best_time(naive_read, files, args.repeat)
    gc.disable()  # the same loop without the cyclic collector's passes (read() pauses it too)
    t_naive_nogc, _ = best_time(naive_read, files, args.repeat)
    gc.enable()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, python {platform.python_version()}")
    print(f"files: {len(files)}, trajectories: {n_traj}, actions: {n_actions}")
    print(f"nwnlib.data.trajlog.read: {t_ours:.3f} s, {n_actions / t_ours:,.0f} actions/s")
    print(f"naive re.match loop: {t_naive:.3f} s, {n_actions / t_naive:,.0f} actions/s")
    print(f"naive loop, GC paused: {t_naive_nogc:.3f} s, {n_actions / t_naive_nogc:,.0f} actions/s")
    print(f"ratio: {t_naive / t_ours:.2f}x (vs the GC-paused naive loop: {t_naive_nogc / t_ours:.2f}x)")


if __name__ == "__main__":
    main()
