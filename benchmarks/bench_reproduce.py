"""Benchmark: ``nwn reproduce -j N`` against one stage at a time, on the same graph in one run
(docs/benchmarks.md, issue 29).

Each ``--jobs`` value gets its own copy of the working tree (tracked and untracked files git does
not ignore; ``--scale`` written into its params.yaml, smoke by default) and runs the whole graph
there with ``nwn reproduce -j N``; the walls and their ratio to the first value are printed. Then
the copies' outputs are compared: every output DVC recorded in each copy's dvc.lock (its hash),
and where the hashes differ, whether only the timings do (metrics JSON with every key naming
seconds, a rate or the runtime left out; tables, CSV or Markdown, compared without their
columns naming seconds; executed notebooks are left out: they hold the kernel's timings).
``--toy`` runs a synthetic graph of sleeping stages instead (the test of this script).

    python benchmarks/bench_reproduce.py --jobs 1,2            # the smoke graph, twice
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _machine import table

from nwnlib.experiments.runtime import cpu_model

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TIMING = ("seconds", "per_s", "runtime", "elapsed")


def _env() -> dict[str, str]:
    return {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}


def _sh(cwd: Path, *cmd: str) -> None:
    subprocess.run(list(cmd), cwd=cwd, env=_env(), check=True, capture_output=True)


def copy_tree(dest: Path, scale: str) -> Path:
    """The working tree copied to ``dest`` (a git repository of its own, committed), at ``scale``."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split("\0")
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)
    params = yaml.safe_load((dest / "params.yaml").read_text())
    params["scale"] = scale
    (dest / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    _commit(dest)
    return dest


def toy_tree(dest: Path) -> Path:
    """Six stages: three independent sleeps, one reading two of them, a sleep on two threads."""
    dest.mkdir(parents=True)
    (dest / "in.txt").write_text("1\n")
    (dest / "params.yaml").write_text("scale: smoke\ntrain: {threads: 2}\nsmoke: {threads: 2}\n")

    def stage(name: str, reads: list[str], **extra) -> dict:
        body = "+".join(f"open('{r}').read()" for r in reads)
        return {"cmd": f"python -c \"import time; time.sleep(0.5); "
                       f"open('{name}.out','w').write({body} + '{name}')\"",
                "deps": reads, "outs": [f"{name}.out"], **extra}

    stages = {"a": stage("a", ["in.txt"]), "b": stage("b", ["in.txt"]),
              "c": stage("c", ["in.txt"]), "d": stage("d", ["a.out", "b.out"]),
              "fit": stage("fit", ["in.txt"], params=["train"]), "e": stage("e", ["c.out"])}
    (dest / "dvc.yaml").write_text(yaml.safe_dump({"stages": stages}, sort_keys=False))
    _sh(dest, "git", "init", "-q")
    _sh(dest, str(BIN / "dvc"), "init", "-q")
    _commit(dest)
    return dest


def _commit(dest: Path) -> None:
    if not (dest / ".git").exists():
        _sh(dest, "git", "init", "-q")
    _sh(dest, "git", "add", "-A")
    _sh(dest, "git", "-c", "user.name=bench", "-c", "user.email=bench@localhost", "commit",
        "-qm", "copy")


def outs(root: Path) -> dict[str, str]:
    """Every output's hash in ``root``'s dvc.lock: path -> md5."""
    lock = yaml.safe_load((root / "dvc.lock").read_text())
    return {o["path"]: o["md5"] for st in lock["stages"].values() for o in st.get("outs", [])}


def _untimed(value):
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if not any(t in k for t in TIMING)}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _table(path: Path) -> list[list[str]] | None:
    """A CSV or Markdown table's rows without its timing columns (None: not a table)."""
    lines = path.read_text().splitlines()
    if path.suffix == ".csv":
        rows = list(csv.reader(lines))
    elif path.suffix == ".md" and lines and lines[0].startswith("|"):
        rows = [[c.strip() for c in re.split(r"(?<!\\)\|", ln.strip().strip("|"))]
                for ln in lines if ln.startswith("|") and not set(ln) <= set("|-: ")]
    else:
        return None
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if not any(t in h for t in TIMING)]
    return [[r[i] for i in keep if i < len(r)] for r in rows]


def _timing_only(a: Path, b: Path) -> bool:
    if not (a.is_file() and b.is_file()):
        return False
    if a.suffix == ".json":
        return _untimed(json.loads(a.read_text())) == _untimed(json.loads(b.read_text()))
    ta = _table(a)
    return ta is not None and ta == _table(b)


def differences(a: Path, b: Path) -> tuple[int, list[str], list[str]]:
    """Outputs compared between two copies: how many, those that differ only in their timings,
    and those that differ otherwise (executed notebooks left out)."""
    ha, hb = outs(a), outs(b)
    paths = sorted(p for p in set(ha) | set(hb) if not p.endswith(".ipynb"))
    timing, other = [], []
    for p in paths:
        if ha.get(p) == hb.get(p):
            continue
        if _timing_only(a / p, b / p):
            timing.append(p)
        else:
            other.append(p)
    return len(paths), timing, other


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", default="1,2", help="the -j values, comma-separated (the first is "
                                                  "the baseline)")
    ap.add_argument("--scale", default="smoke", choices=["smoke", "full"])
    ap.add_argument("--toy", action="store_true", help="a synthetic graph of sleeping stages")
    ap.add_argument("--keep", default=None, metavar="DIR", help="make the copies under DIR and "
                                                                 "keep them (default: a temporary folder)")
    args = ap.parse_args(argv)
    values = [int(j) for j in args.jobs.split(",")]
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.2f} at start; graph: {'toy' if args.toy else args.scale}")
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
    rows, copies, walls = [], [], []
    for j in values:
        dest = base / f"j{j}"
        if dest.exists():
            raise SystemExit(f"{dest}: exists (a copy from an earlier run): remove it or give --keep")
        dest = toy_tree(dest) if args.toy else copy_tree(dest, args.scale)
        t0 = time.perf_counter()
        run = subprocess.run([str(BIN / "nwn"), "reproduce", "-j", str(j)], cwd=dest, env=_env(),
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if run.returncode:
            print(run.stdout[-3000:], run.stderr[-2000:])
            raise SystemExit(f"nwn reproduce -j {j} in {dest}: exit {run.returncode}")
        ran = run.stdout.rstrip().splitlines()[-1]
        copies.append(dest)
        walls.append(wall)
        rows.append([str(j), f"{wall:.1f}", f"{walls[0] / wall:.2f}", ran.split(": ")[1].split(" (")[0]])
    table(["-j", "wall s", "speed-up over -j " + str(values[0]), "stages"], rows)
    for dest in copies[1:]:
        n, timing, other = differences(copies[0], dest)
        print(f"\n{dest.name} against {copies[0].name}: {n} outputs, {n - len(timing) - len(other)} "
              f"the same bytes, {len(timing)} differing in timings only, {len(other)} otherwise"
              f"{': ' + ', '.join(other) if other else ''}")
    if not args.keep:
        shutil.rmtree(base)
    return 0


if __name__ == "__main__":
    sys.exit(main())
