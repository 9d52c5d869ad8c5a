"""Issue 25, "nothing lost, no traceback": a corpus of bad inputs to every ``nwn`` subcommand.

Every case of :data:`CASES` must exit with status 2, print on stderr exactly one line, starting
``nwn: error: `` and naming the offending place (the flag, or the file and its line or key), print
no traceback, and leave every file where it ran as it was: the working directory (a fresh folder
holding a user's folder of a few files, hidden ones included, and the case's inputs) and the
shared artefacts (a dataset, a paper and a team checkpoint) are snapshotted before and after.
The cases run in-process through :func:`nwnlib.cli.main`; :data:`SUBPROCESS` repeats a few of
them through ``python -m nwnlib.cli`` and the ``nwn`` entry point, where a traceback would show.
The successful paths beside them: an empty log, CRLF line ends, ``generate --force``, and the
strict JSON of ``train`` and ``evaluate``.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import io
import json
import os
import random
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from nwnlib.cli import main

REPO = Path(__file__).resolve().parents[1]
AUTHORS_LOG = REPO / "data" / "authors" / "ShoppingMall" / "Testset6.txt.gz"
TRACEBACK = "Traceback (most recent call last)"
PREFIX = "nwn: error: "
MISSION = "F y1"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


# -- shared artefacts: built once per test session (xdist workers share them under a file lock) --
@dataclass(frozen=True)
class Artefacts:
    root: Path
    dataset: Path        # 60 runs of sequentiality on shopping_mall, 30 of each label
    log: Path            # its first three trajectories: a small valid log of shopping_mall
    paper: Path          # `nwn train --config paper --epochs 1` on the dataset
    team: Path           # `nwn train --config team --epochs 1`
    paper_stdout: str = field(repr=False)   # what those two commands printed
    team_stdout: str = field(repr=False)


def _train(dataset: Path, config: str, out: Path) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["train", "--data", str(dataset), "--config", config, "--epochs", "1",
                     "--quiet", "--out", str(out)])
    assert code == 0, f"training the {config} fixture failed: {buf.getvalue()}"
    return buf.getvalue()


def _build(root: Path) -> None:
    from nwnlib.data.generate import generate

    root.mkdir(parents=True, exist_ok=True)
    generate("sequentiality", 60, seed=0).write(root / "dataset")
    blocks = (root / "dataset" / "trajectories.txt").read_text(encoding="utf-8").split("\n\n")
    (root / "valid.txt").write_text("\n\n".join(blocks[:3]).strip("\n") + "\n", encoding="utf-8")
    for family in ("paper", "team"):
        text = _train(root / "dataset", family, root / f"{family}.pt")
        (root / f"{family}.stdout").write_text(text, encoding="utf-8")
    (root / "ready").write_text("1\n")


_BUILT: dict[Path, Artefacts] = {}   # this process's, by session (test_cli_fuzz.py shares it)


def shared_artefacts(tmp_path_factory) -> Artefacts:
    """The dataset and checkpoints, built by the first test process that asks; under
    pytest-xdist every worker of the session reuses them (a file lock around the build)."""
    session = tmp_path_factory.getbasetemp()
    if session not in _BUILT:
        _BUILT[session] = _shared_artefacts(tmp_path_factory)
    return _BUILT[session]


def _shared_artefacts(tmp_path_factory) -> Artefacts:
    if os.environ.get("PYTEST_XDIST_WORKER"):
        from filelock import FileLock

        root = tmp_path_factory.getbasetemp().parent / "nwn-cli-artefacts"
        with FileLock(f"{root}.lock"):
            if not (root / "ready").exists():
                shutil.rmtree(root, ignore_errors=True)
                _build(root)
    else:
        root = tmp_path_factory.mktemp("nwn-cli-artefacts")
        _build(root)
    return Artefacts(root, root / "dataset", root / "valid.txt", root / "paper.pt", root / "team.pt",
                     (root / "paper.stdout").read_text(encoding="utf-8"),
                     (root / "team.stdout").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def art(tmp_path_factory) -> Artefacts:
    a = shared_artefacts(tmp_path_factory)
    # the heavy imports happen here, so a case's time is the command's own
    import nwnlib.detect.detectors  # noqa: F401
    import nwnlib.lowlevel.render  # noqa: F401
    import nwnlib.lowlevel.simulate  # noqa: F401
    return a


# -- snapshots ---------------------------------------------------------------------------------
def snapshot(top: Path) -> dict[str, tuple]:
    """Every path under ``top`` (hidden ones too, links not followed): a file's mode and the
    SHA-256 of its bytes, a folder's mode, a link's target."""
    out: dict[str, tuple] = {}

    def walk(folder: str) -> None:
        with os.scandir(folder) as it:
            for e in it:
                rel = os.path.relpath(e.path, top)
                st = e.stat(follow_symlinks=False)
                if e.is_symlink():
                    out[rel] = ("link", os.readlink(e.path))
                elif e.is_dir(follow_symlinks=False):
                    out[rel] = ("dir", st.st_mode)
                    walk(e.path)
                else:
                    try:
                        digest = hashlib.sha256(Path(e.path).read_bytes()).hexdigest()
                    except PermissionError:
                        digest = f"unreadable {st.st_size} {st.st_mtime_ns}"
                    out[rel] = ("file", st.st_mode, digest)

    walk(str(top))
    return out


def assert_unchanged(before: dict[str, tuple], after: dict[str, tuple], where: Path) -> None:
    added = sorted(set(after) - set(before))
    removed = sorted(set(before) - set(after))
    changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
    assert not (added or removed or changed), (
        f"{where} changed: added {added}, removed {removed}, changed {changed}")


# -- running the command -----------------------------------------------------------------------
@dataclass
class Outcome:
    code: object
    out: str
    err: str
    seconds: float

    def describe(self) -> str:
        return f"exit {self.code!r}, stderr {self.err[-2000:]!r}, stdout {self.out[-500:]!r}"


def run_in_process(argv: list[str], cwd: Path, capsys, monkeypatch) -> Outcome:
    """``nwn ARGV`` in this process, in ``cwd``; an exception escaping main becomes the outcome
    (its traceback in ``err``) so that the assertions below report it."""
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    t0 = time.perf_counter()
    escaped = ""
    try:
        code: object = main(argv)
    except SystemExit as exc:
        code = 0 if exc.code is None else exc.code
    except Exception as exc:  # noqa: BLE001 - the point is to report it
        code = f"uncaught {type(exc).__name__}"
        escaped = traceback.format_exc()
    seconds = time.perf_counter() - t0
    out, err = capsys.readouterr()
    return Outcome(code, out, err + escaped, seconds)


def _entry_point() -> list[str]:
    nwn = Path(sys.executable).parent / "nwn"
    if not nwn.exists():
        pytest.skip(f"no nwn entry point beside {sys.executable}")
    return [str(nwn)]


def run_subprocess(argv: list[str], cwd: Path, launcher: str) -> Outcome:
    prefix = _entry_point() if launcher == "entry-point" else [sys.executable, "-m", "nwnlib.cli"]
    env = dict(os.environ)
    t0 = time.perf_counter()
    try:
        run = subprocess.run([*prefix, *argv], cwd=cwd, capture_output=True, text=True,
                             timeout=120, env=env)
    except subprocess.TimeoutExpired as exc:
        return Outcome("timeout after 120 s", str(exc.stdout), str(exc.stderr), 120.0)
    return Outcome(run.returncode, run.stdout, run.stderr, time.perf_counter() - t0)


def check_error(o: Outcome, expect: tuple[str | tuple[str, ...], ...]) -> str:
    """Exit 2, one stderr line ``nwn: error: ...`` holding every item of ``expect`` (a tuple:
    one of its strings), no traceback anywhere; returns the line."""
    assert TRACEBACK not in o.err and TRACEBACK not in o.out, o.describe()
    assert o.code == 2, o.describe()
    lines = [line for line in o.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(PREFIX), \
        f"expected exactly one line '{PREFIX}...' on stderr; {o.describe()}"
    line = lines[0]
    for item in expect:
        options = (item,) if isinstance(item, str) else item
        assert any(s in line for s in options), f"{options} not in the error line {line!r}"
    return line


# -- the cases ---------------------------------------------------------------------------------
@dataclass
class Ctx:
    """What a case's builder sees: the fresh working directory ``root`` (holding the user's
    folder ``user``), ``cwd`` (where the command runs; ``root`` unless the builder moves it) and
    the shared artefacts."""

    root: Path
    art: Artefacts
    cwd: Path = field(init=False)

    def __post_init__(self) -> None:
        self.cwd = self.root

    @property
    def user(self) -> Path:
        return self.root / "my_files"

    def write(self, name: str, data: bytes | str) -> Path:
        p = self.root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            p.write_text(data, encoding="utf-8", newline="")
        else:
            p.write_bytes(data)
        return p

    def copy_dataset(self, name: str) -> Path:
        return Path(shutil.copytree(self.art.dataset, self.root / name))

    @property
    def names(self) -> dict[str, str]:
        return {"cwd": str(self.cwd), "root": str(self.root)}


def make_sentinel(root: Path) -> None:
    """A user's folder with a few files, hidden ones and a sub-folder, and a hidden file beside it."""
    user = root / "my_files"
    (user / "nested").mkdir(parents=True)
    (user / "notes.txt").write_text("my notes, not nwn's\n")
    (user / ".hidden").write_text("secret\n")
    (user / "nested" / "data.bin").write_bytes(bytes(range(256)) * 4)
    (user / "nested" / ".keep").write_bytes(b"")
    (root / ".profile_of_the_user").write_text("export A=1\n")


@dataclass(frozen=True)
class Case:
    id: str
    argv: Callable[[Ctx], list[str]]
    # every item must be in the error line; a tuple: one of its strings ("{cwd}": ctx.cwd)
    expect: tuple[str | tuple[str, ...], ...]
    max_seconds: float | None = None   # rejected before any work starts
    root_skip: str = ""                # why the case cannot be made when running as root


# -- bad logs: each maker writes one under ctx.root and returns its path
def _valid_bytes(ctx: Ctx) -> bytes:
    return ctx.art.log.read_bytes()


def _log_directory(ctx: Ctx) -> Path:
    d = ctx.root / "a_log_folder"
    d.mkdir()
    (d / "trajectories.txt").write_bytes(_valid_bytes(ctx))
    return d


def _log_truncated_gz(ctx: Ctx) -> Path:
    data = gzip.compress(_valid_bytes(ctx), mtime=0)
    return ctx.write("truncated.txt.gz", data[:len(data) // 2])


def _log_corrupt_gz(ctx: Ctx) -> Path:
    data = bytearray(gzip.compress(_valid_bytes(ctx), mtime=0))
    mid = len(data) // 2
    for i in range(mid, mid + 16):
        data[i] ^= 0xFF
    return ctx.write("corrupt.txt.gz", bytes(data))


def _log_random_bytes(ctx: Ctx) -> Path:
    return ctx.write("random.bin", random.Random(0).randbytes(4096))


def _log_not_utf8(ctx: Ctx) -> Path:
    # line 2, column 20: "r1(9):p6(y3),p3(y1)" is 19 characters, then the Latin-1 byte
    return ctx.write("latin1.txt", b"r1(7):p9(y4),p6(y3)\nr1(9):p6(y3),p3(y1)\xe9\n")


def _log_symlink_to_dir(ctx: Ctx) -> Path:
    target = ctx.root / "a_folder_target"
    target.mkdir()
    link = ctx.root / "link_to_dir"
    link.symlink_to(target, target_is_directory=True)
    return link


def _log_unreadable(ctx: Ctx) -> Path:
    p = ctx.write("unreadable.txt", _valid_bytes(ctx))
    p.chmod(0)
    return p


# why root cannot have an unreadable file: chmod 000 does not stop root reading it
_ROOT_READS = "running as root: chmod 000 does not stop reading the file"
BAD_LOGS: dict[str, tuple[Callable[[Ctx], Path], tuple[str | tuple[str, ...], ...], str]] = {
    "directory": (_log_directory, ("a_log_folder",), ""),
    "truncated_gz": (_log_truncated_gz, ("truncated.txt.gz",), ""),
    "corrupt_gz": (_log_corrupt_gz, ("corrupt.txt.gz",), ""),
    "random_bytes": (_log_random_bytes, ("random.bin",), ""),
    "not_utf8": (_log_not_utf8, ("latin1.txt:2:20",), ""),
    "symlink_to_dir": (_log_symlink_to_dir, ("link_to_dir",), ""),
    "unreadable": (_log_unreadable, ("unreadable.txt",), _ROOT_READS),
}


def _log_cmd(command: str, make: Callable[[Ctx], Path]) -> Callable[[Ctx], list[str]]:
    def argv(ctx: Ctx) -> list[str]:
        p = str(make(ctx))
        if command == "log":
            return ["log", p]
        if command == "replay":
            return ["replay", "--env", "shopping_mall", "--mission", MISSION, p]
        return ["detect", "--model", str(ctx.art.paper), p]
    return argv


# a log whose second line moves r1 p6 -> p1: both places are shopping_mall's, the move is not
# (p6's moves: p3 p4 p5 p7 p9; labels as the map has them)
MISSING_MOVE_LOG = "r1(5):p9(y4),p6(y3)\nr1(9):p6(y3),p1(y5)\n"
UNKNOWN_PLACE_LOG = "r1(5):p9(y4),p99(y4)\n"


def _folder(ctx: Ctx, name: str) -> str:
    (ctx.root / name).mkdir()
    return str(ctx.root / name)


def _config(ctx: Ctx, name: str, text: str) -> str:
    return str(ctx.write(name, text))


def _labels_without_last_row(ctx: Ctx) -> Path:
    d = ctx.copy_dataset("missing_row")
    lines = (d / "labels.csv").read_text(encoding="utf-8").splitlines()
    (d / "labels.csv").write_text("\n".join(lines[:-1]) + "\n", encoding="utf-8")
    return d


def _labels_with_extra_row(ctx: Ctx) -> Path:
    # 60 runs: rows on lines 2..61; line 62 labels a trajectory 60 the log does not have
    d = ctx.copy_dataset("extra_row")
    lines = (d / "labels.csv").read_text(encoding="utf-8").splitlines()
    extra = lines[-1].split(",")
    extra[lines[0].split(",").index("index")] = str(len(lines) - 1)
    (d / "labels.csv").write_text("\n".join([*lines, ",".join(extra)]) + "\n", encoding="utf-8")
    return d


def _one_label(ctx: Ctx) -> Path:
    d = ctx.copy_dataset("one_label")
    lines = (d / "labels.csv").read_text(encoding="utf-8").splitlines()
    col = lines[0].split(",").index("label")
    rows = [r.split(",") for r in lines[1:]]
    for r in rows:
        r[col] = "0"
    (d / "labels.csv").write_text("\n".join([lines[0], *map(",".join, rows)]) + "\n",
                                  encoding="utf-8")
    return d


def _dataset_cmd(command: str, make: Callable[[Ctx], Path]) -> Callable[[Ctx], list[str]]:
    def argv(ctx: Ctx) -> list[str]:
        d = str(make(ctx))
        if command == "train":
            return ["train", "--data", d, "--epochs", "1", "--out", "model.pt"]
        if command == "mine":
            return ["mine", "--data", d, "--budget", "1", "--out", "mined.json"]
        return ["evaluate", "--model", str(ctx.art.paper), "--data", d]
    return argv


def _truncated_checkpoint(ctx: Ctx) -> Path:
    data = ctx.art.paper.read_bytes()
    return ctx.write("truncated.pt", data[:len(data) // 2])


def _random_checkpoint(ctx: Ctx) -> Path:
    return ctx.write("random.pt", random.Random(1).randbytes(65536))


def _relabelled_checkpoint(source: str, fmt: str) -> Callable[[Ctx], Path]:
    """A checkpoint of one family whose ``format`` names the other family."""
    def make(ctx: Ctx) -> Path:
        import torch

        ck = torch.load(getattr(ctx.art, source), weights_only=True, map_location="cpu")
        ck["format"] = fmt
        p = ctx.root / f"{source}_relabelled.pt"
        torch.save(ck, p)
        return p
    return make


BAD_MODELS: dict[str, tuple[Callable[[Ctx], Path], str]] = {
    "truncated": (_truncated_checkpoint, "truncated.pt"),
    "random_bytes": (_random_checkpoint, "random.pt"),
    "paper_as_team": (_relabelled_checkpoint("paper", "nwnlib-team-1"), "paper_relabelled.pt"),
    "team_as_paper": (_relabelled_checkpoint("team", "nwnlib-detector-1"), "team_relabelled.pt"),
}


def _model_cmd(command: str, make: Callable[[Ctx], Path]) -> Callable[[Ctx], list[str]]:
    def argv(ctx: Ctx) -> list[str]:
        m = str(make(ctx))
        if command == "evaluate":
            return ["evaluate", "--model", m, "--data", str(ctx.art.dataset)]
        if command == "watch":
            return ["watch", str(ctx.art.log), "--env", "shopping_mall", "--model", m,
                    "--threshold", "0.5"]
        return ["detect", "--model", m, str(ctx.art.log)]
    return argv


def _watch(*extra: str | Callable[[Ctx], str]) -> Callable[[Ctx], list[str]]:
    return lambda ctx: ["watch", str(ctx.art.log), "--env", "shopping_mall",
                        *[e(ctx) if callable(e) else e for e in extra]]


GENERATE = ["generate", "--case", "forbidden_zone", "--n", "10", "--seed", "0"]


def _gen(out: Callable[[Ctx], str], *extra: str) -> Callable[[Ctx], list[str]]:
    return lambda ctx: [*GENERATE, *extra, "--out", out(ctx)]


def _in_nested(ctx: Ctx) -> str:
    ctx.cwd = ctx.user / "nested"   # run inside the user's folder: ".." is my_files
    return ".."


def _root_from_nested(ctx: Ctx) -> str:
    ctx.cwd = ctx.user / "nested"
    return str(ctx.root)


def _previous_dataset(ctx: Ctx) -> str:
    return str(ctx.copy_dataset("prev_dataset"))


def _link_to_user(ctx: Ctx) -> str:
    link = ctx.root / "link_to_my_files"
    link.symlink_to(ctx.user, target_is_directory=True)
    return str(link)


def _env_duplicate_key(ctx: Ctx) -> list[str]:
    text = (REPO / "nwnlib" / "environments" / "shopping_mall.yaml").read_text(encoding="utf-8")
    assert "capacity: {default: 5}\n" in text
    text = text.replace("capacity: {default: 5}\n", "capacity: {default: 5}\ncapacity: {default: 2}\n")
    return ["env", str(ctx.write("dup_env.yaml", text))]


def _empty_repo(ctx: Ctx) -> list[str]:
    (ctx.root / "empty_repo").mkdir()
    return ["reproduce", "--root", str(ctx.root / "empty_repo")]


OUT = "--out"
CASES: list[Case] = [
    # -- logs: nwn log, nwn replay, nwn detect ---------------------------------------------
    *[Case(f"{cmd}_{kind}", _log_cmd(cmd, make), expect, root_skip=skip)
      for kind, (make, expect, skip) in BAD_LOGS.items() for cmd in ("log", "replay", "detect")],
    Case("log_frame_dir", lambda c: ["log", str(c.art.log), "--frame", str(c.user)],
         (("my_files", "--frame"),)),
    Case("log_frame_user_file", lambda c: ["log", str(c.art.log), "--frame", str(c.user / "notes.txt")],
         (("notes.txt", "--frame"),)),
    # -- simulate: every bad input is rejected before the simulator is built -------------------
    Case("simulate_repeats_0", lambda c: ["simulate", "--repeats", "0", "--out", "table.json"],
         ("--repeats",), max_seconds=5),
    Case("simulate_repeats_-3", lambda c: ["simulate", "--repeats", "-3", "--out", "table.json"],
         ("--repeats",), max_seconds=5),
    Case("simulate_frame_every_0",
         lambda c: ["simulate", "--replay", str(c.art.log), "--gif", "out.gif", "--frame-every", "0"],
         ("--frame-every",), max_seconds=5),
    Case("simulate_profile_turbo", lambda c: ["simulate", "--profile", "turbo", "--out", "table.json"],
         ("--profile", "turbo"), max_seconds=5),
    Case("simulate_replay_missing_move",
         lambda c: ["simulate", "--replay", str(c.write("missing_move.txt", MISSING_MOVE_LOG))],
         ("missing_move.txt", ("missing_move.txt:2", "line 2"), "p1"), max_seconds=5),
    Case("simulate_replay_unknown_place",
         lambda c: ["simulate", "--replay", str(c.write("unknown_place.txt", UNKNOWN_PLACE_LOG))],
         ("unknown_place.txt", ("unknown_place.txt:1", "line 1"), "p99"), max_seconds=5),
    Case("simulate_robot_profile_r9",
         lambda c: ["simulate", "--replay", str(c.art.log), "--robot-profile", "r9=slow"],
         ("--robot-profile", "r9"), max_seconds=5),
    Case("simulate_out_dir", lambda c: ["simulate", "--repeats", "1", "--out", str(c.user)],
         (("my_files", OUT),), max_seconds=5),
    # -- train ----------------------------------------------------------------------------
    *[Case(f"train_epochs_{n}_{config}",
           lambda c, n=n, config=config: ["train", "--data", str(c.art.dataset), "--config", config,
                                          "--epochs", n, "--out", "model.pt"],
           ("--epochs",), max_seconds=5)
      for config in ("paper", "team") for n in ("0", "-1")],
    Case("train_config_dir",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1", "--out", "model.pt",
                    "--config", _folder(c, "a_config_folder")],
         ("a_config_folder",)),
    Case("train_config_missing",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1", "--out", "model.pt",
                    "--config", "missing.yaml"],
         ("missing.yaml",)),
    Case("train_config_unknown_key",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1", "--out", "model.pt",
                    "--config", _config(c, "unknown_key.yaml", "layers: 1\nfrobnicate: 3\n")],
         ("unknown_key.yaml", "frobnicate")),
    Case("train_config_duplicate_key",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1", "--out", "model.pt",
                    "--config", _config(c, "dup_key.yaml", "layers: 1\nheads: 2\nlayers: 2\n")],
         ("dup_key.yaml", "layers")),
    Case("train_out_dir",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1", "--out", str(c.user)],
         (("my_files", OUT),), max_seconds=5),
    Case("train_out_user_file",
         lambda c: ["train", "--data", str(c.art.dataset), "--epochs", "1",
                    "--out", str(c.user / "notes.txt")],
         (("notes.txt", OUT),), max_seconds=5),
    Case("train_one_label", _dataset_cmd("train", _one_label), ("one_label",)),
    # -- labels.csv that does not cover the log, for every command reading a dataset ----------
    *[Case(f"{cmd}_labels_missing_row", _dataset_cmd(cmd, _labels_without_last_row),
           ("missing_row", "labels.csv")) for cmd in ("train", "mine", "evaluate")],
    *[Case(f"{cmd}_labels_extra_row", _dataset_cmd(cmd, _labels_with_extra_row),
           ("extra_row", ("labels.csv:62", "line 62"))) for cmd in ("train", "mine", "evaluate")],
    Case("mine_out_dir",
         lambda c: ["mine", "--data", str(c.art.dataset), "--budget", "1", "--out", str(c.user)],
         (("my_files", OUT),), max_seconds=5),
    # -- checkpoints ------------------------------------------------------------------------
    *[Case(f"{cmd}_model_{kind}", _model_cmd(cmd, make), (name,))
      for kind, (make, name) in BAD_MODELS.items() for cmd in ("evaluate", "detect", "watch")],
    # -- nwn watch: its detectors and thresholds are checked before any run is read
    Case("watch_mined_without_formula",
         _watch("--mined", lambda c: str(c.write("mined.json", '{"train": {}}'))),
         ("mined.json", "'formula'")),
    Case("watch_mined_not_json", _watch("--mined", lambda c: str(c.write("m.json", "F y1"))),
         ("--mined", "m.json")),
    Case("watch_mined_bad_formula",
         _watch("--mined", lambda c: str(c.write("bad.json", '{"formula": "F (y1"}'))),
         ("bad.json", "'formula'", "column")),
    Case("watch_validation_not_a_dataset",
         _watch("--model", lambda c: str(c.art.team), "--validation", lambda c: _folder(c, "val")),
         ("val",)),
    Case("watch_source_missing", lambda c: ["watch", "no_such.txt", "--env", "shopping_mall",
                                            "--mission", MISSION], ("no_such.txt",)),
    Case("watch_env_unknown", _watch("--env", "no_such_map", "--mission", MISSION),
         ("no_such_map",)),
    # -- generate --out: never the working directory, a folder above it, a user's folder or file
    Case("generate_out_cwd", _gen(lambda c: "."), ((OUT, "working directory"),)),
    Case("generate_out_cwd_absolute", _gen(lambda c: str(c.cwd)), ((OUT, "{cwd}"),)),
    Case("generate_out_parent", _gen(_in_nested), ((OUT, "working directory"),)),
    Case("generate_out_ancestor_absolute", _gen(_root_from_nested), ((OUT, "{root}"),)),
    Case("generate_out_user_folder", _gen(lambda c: str(c.user)), ((OUT, "my_files"),)),
    Case("generate_out_user_file", _gen(lambda c: str(c.user / "notes.txt")), ((OUT, "notes.txt"),)),
    Case("generate_out_symlink", _gen(_link_to_user), ((OUT, "link_to_my_files"),)),
    Case("generate_out_previous_dataset", _gen(_previous_dataset), ((OUT, "prev_dataset"), "--force")),
    Case("generate_force_user_folder", _gen(lambda c: str(c.user), "--force"), ((OUT, "my_files"),)),
    Case("generate_force_cwd", _gen(lambda c: ".", "--force"), ((OUT, "working directory"),)),
    Case("authors_dataset_out_user_folder",
         lambda c: ["authors-dataset", str(AUTHORS_LOG), "--preset", "ShoppingMall/Testset6",
                    "--out", str(c.user)],
         ((OUT, "my_files"),)),
    Case("authors_dataset_out_cwd",
         lambda c: ["authors-dataset", str(AUTHORS_LOG), "--preset", "ShoppingMall/Testset6",
                    "--out", "."],
         ((OUT, "working directory"),)),
    # -- env, reproduce -----------------------------------------------------------------------
    Case("env_duplicate_key", _env_duplicate_key, ("dup_env.yaml", "capacity")),
    Case("reproduce_no_dvc_yaml", _empty_repo, ("empty_repo",)),
]
BY_ID = {c.id: c for c in CASES}
assert len(BY_ID) == len(CASES), "duplicate case ids"

# run again through a real process: (case, launcher)
SUBPROCESS = [("log_corrupt_gz", "entry-point"), ("detect_random_bytes", "module"),
              ("evaluate_model_paper_as_team", "module"), ("generate_out_cwd", "entry-point"),
              ("train_epochs_0_team", "module"), ("simulate_replay_unknown_place", "module"),
              ("train_config_duplicate_key", "module")]


def _prepare(case: Case, tmp_path: Path, art: Artefacts) -> tuple[Ctx, list[str]]:
    if case.root_skip and IS_ROOT:
        pytest.skip(case.root_skip)
    root = tmp_path / "work"
    root.mkdir()
    make_sentinel(root)
    ctx = Ctx(root, art)
    return ctx, case.argv(ctx)


def _check_case(case: Case, ctx: Ctx, o: Outcome, before: dict, shared: dict) -> None:
    expect = tuple(e.format_map(ctx.names) if isinstance(e, str)
                   else tuple(s.format_map(ctx.names) for s in e) for e in case.expect)
    check_error(o, expect)
    if case.max_seconds is not None:
        assert o.seconds < case.max_seconds, \
            f"rejected after {o.seconds:.1f} s (expected before any work, < {case.max_seconds} s)"
    assert_unchanged(before, snapshot(ctx.root), ctx.root)
    assert_unchanged(shared, snapshot(ctx.art.root), ctx.art.root)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_error_line_and_touches_nothing(case, art, tmp_path, capsys, monkeypatch):
    ctx, argv = _prepare(case, tmp_path, art)
    before, shared = snapshot(ctx.root), snapshot(art.root)
    o = run_in_process(argv, ctx.cwd, capsys, monkeypatch)
    _check_case(case, ctx, o, before, shared)


@pytest.mark.parametrize("case_id, launcher", SUBPROCESS, ids=[f"{c}-{w}" for c, w in SUBPROCESS])
def test_bad_input_in_a_real_process_prints_no_traceback(case_id, launcher, art, tmp_path):
    case = BY_ID[case_id]
    ctx, argv = _prepare(case, tmp_path, art)
    before, shared = snapshot(ctx.root), snapshot(art.root)
    o = run_subprocess(argv, ctx.cwd, launcher)
    # a process pays the imports; the case's own time is checked in-process
    _check_case(Case(case.id, case.argv, case.expect), ctx, o, before, shared)


# -- successful paths --------------------------------------------------------------------------
def _strict_json(text: str):
    def no_constant(name: str):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=no_constant)


def _ok(argv: list[str], cwd: Path, capsys, monkeypatch) -> Outcome:
    o = run_in_process(argv, cwd, capsys, monkeypatch)
    assert o.code == 0 and TRACEBACK not in o.err, o.describe()
    return o


def test_an_empty_log_is_zero_trajectories(art, tmp_path, capsys, monkeypatch):
    empty = tmp_path / "empty.txt"
    empty.write_bytes(b"")
    summary = _strict_json(_ok(["log", str(empty)], tmp_path, capsys, monkeypatch).out)
    assert summary["trajectories"] == 0 and summary["steps"] == 0 and summary["actions"] == 0
    replay = _ok(["replay", "--env", "shopping_mall", "--mission", MISSION, str(empty)],
                 tmp_path, capsys, monkeypatch)
    assert replay.out.splitlines() == ["index,accepted,first_illegal_step,reason"]
    detect = _ok(["detect", "--model", str(art.paper), str(empty)], tmp_path, capsys, monkeypatch)
    assert detect.out.splitlines() == ["index,score,label"]
    assert sorted(os.listdir(tmp_path)) == ["empty.txt"]


def test_crlf_line_ends_read_as_lf(art, tmp_path, capsys, monkeypatch):
    lf = art.log.read_bytes()
    assert b"\r" not in lf and lf.count(b"\n\n") == 2
    crlf = tmp_path / "crlf.txt"
    crlf.write_bytes(lf.replace(b"\n", b"\r\n"))
    commands = {"log": ["log"], "replay": ["replay", "--env", "shopping_mall", "--mission", MISSION],
                "detect": ["detect", "--model", str(art.paper)]}
    for name, argv in commands.items():
        want = _ok([*argv, str(art.log)], tmp_path, capsys, monkeypatch)
        got = _ok([*argv, str(crlf)], tmp_path, capsys, monkeypatch)
        if name == "log":
            w, g = _strict_json(want.out), _strict_json(got.out)
            assert w["trajectories"] == 3
            assert g | {"path": None} == w | {"path": None}
        else:
            assert got.out == want.out and got.out.count("\n") == 4, name


def test_generate_force_replaces_a_previous_dataset_whole(tmp_path, capsys, monkeypatch):
    from nwnlib.data import trajlog

    work = tmp_path / "work"
    work.mkdir()
    _ok([*GENERATE, "--quiet", "--out", "d"], work, capsys, monkeypatch)
    first = trajlog.read_dataset(work / "d")
    assert len(first.trajectories) == 10
    o = run_in_process(["generate", "--case", "forbidden_zone", "--n", "10", "--seed", "1", "--quiet",
                        "--out", "d", "--force"], work, capsys, monkeypatch)
    assert o.code == 0 and TRACEBACK not in o.err, o.describe()
    second = trajlog.read_dataset(work / "d")
    assert len(second.trajectories) == 10 and second.y.count(0) == second.y.count(1) == 5
    assert second.trajectories != first.trajectories   # seed 1's runs, not seed 0's
    assert sorted(os.listdir(work)) == ["d"], "something beside the dataset (a .tmp/.old?)"
    assert sorted(os.listdir(work / "d")) == ["labels.csv", "meta.json", "trajectories.txt"]


def test_generate_force_never_replaces_a_folder_holding_a_users_file(tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    _ok([*GENERATE, "--quiet", "--out", "d"], work, capsys, monkeypatch)
    (work / "d" / "my_notes.txt").write_text("mine\n")
    before = snapshot(work)
    o = run_in_process([*GENERATE, "--quiet", "--out", "d", "--force"], work, capsys, monkeypatch)
    check_error(o, (("--out", "d"),))
    assert_unchanged(before, snapshot(work), work)


@pytest.mark.parametrize("family", ["paper", "team"])
def test_train_prints_strict_json(art, family):
    got = _strict_json(getattr(art, f"{family}_stdout"))
    assert {"test", "threshold", "best_epoch", "epochs", "seconds", "split"} <= set(got)
    assert got["epochs"] == 1 and got["split"]["train"] + got["split"]["val"] + got["split"]["test"] == 60
    assert 0 <= got["threshold"] <= 1


@pytest.mark.parametrize("family", ["paper", "team"])
@pytest.mark.parametrize("split", ["all", "test"])
def test_evaluate_prints_strict_json(art, family, split, tmp_path, capsys, monkeypatch):
    o = _ok(["evaluate", "--model", str(getattr(art, family)), "--data", str(art.dataset),
             "--split", split], tmp_path, capsys, monkeypatch)
    got = _strict_json(o.out)
    assert got["n"] == (60 if split == "all" else _strict_json(art.paper_stdout)["split"]["test"])
    assert got["tp"] + got["fp"] + got["fn"] + got["tn"] == got["n"]
    assert os.listdir(tmp_path) == []
