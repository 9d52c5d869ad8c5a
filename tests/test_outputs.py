"""Where nwn may write (:mod:`nwnlib.data.outputs`): nothing it did not write is ever replaced,
a previous output only on request, atomically (a writer killed midway leaves the old output
whole), and no temporary file is left behind by a failure."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import torch

from nwnlib.data import durations, outputs, trajlog
from nwnlib.data.outputs import OutputError

DEMO = outputs.Kind("demo folder", True, lambda p: (p / "demo.txt").is_file()
                    and {x.name for x in p.iterdir()} == {"demo.txt"})


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` (hidden ones too): a file's bytes, a folder None."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def fill(text: str):
    return lambda tmp: (tmp / "demo.txt").write_text(text)


def test_new_paths_are_written_with_their_missing_folders(tmp_path):
    out = outputs.write_dir(tmp_path / "a" / "b" / "out", DEMO, fill("1"))
    assert (out / "demo.txt").read_text() == "1"
    assert tree(tmp_path) == {"a": None, "a/b": None, "a/b/out": None, "a/b/out/demo.txt": b"1"}


def test_a_previous_output_is_replaced_only_on_request(tmp_path):
    out = outputs.write_dir(tmp_path / "out", DEMO, fill("old"))
    with pytest.raises(OutputError, match=r"out: already exists \(a previous demo folder\); "
                                          r"replace=True replaces it"):
        outputs.write_dir(out, DEMO, fill("new"))
    assert (out / "demo.txt").read_text() == "old"
    outputs.write_dir(out, DEMO, fill("new"), replace=True)
    assert tree(tmp_path) == {"out": None, "out/demo.txt": b"new"}


@pytest.mark.parametrize("exchange", [True, False])
def test_replacing_is_atomic_and_leaves_nothing_aside(exchange, tmp_path, monkeypatch):
    if not exchange:   # a file system without renameat2(RENAME_EXCHANGE): two renames
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    out = outputs.write_dir(tmp_path / "out", DEMO, fill("old"))
    outputs.write_dir(out, DEMO, fill("new"), replace=True)
    assert tree(tmp_path) == {"out": None, "out/demo.txt": b"new"}


def test_the_exchange_swaps_two_folders_in_one_step(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "x").write_text("a")
    (tmp_path / "b" / "y").write_text("b")
    if not outputs._exchange(tmp_path / "a", tmp_path / "b"):
        pytest.skip("this file system has no RENAME_EXCHANGE (the two-rename path is tested)")
    assert tree(tmp_path) == {"a": None, "a/y": b"b", "b": None, "b/x": b"a"}


@pytest.mark.parametrize("foreign", ["notes.txt", ".hidden", "sub/deeper.txt"])
def test_a_folder_holding_anything_else_is_never_replaced(foreign, tmp_path):
    out = outputs.write_dir(tmp_path / "out", DEMO, fill("old"))
    (out / foreign).parent.mkdir(exist_ok=True)
    (out / foreign).write_text("the user's")
    before = tree(tmp_path)
    with pytest.raises(OutputError, match="already exists and is not a demo folder written by nwn"):
        outputs.write_dir(out, DEMO, fill("new"), replace=True)
    assert tree(tmp_path) == before


def test_the_working_directory_and_its_parents_are_never_outputs(tmp_path, monkeypatch):
    work = tmp_path / "a" / "work"
    work.mkdir(parents=True)
    (work / "demo.txt").write_text("looks like one")   # even one that the kind recognises
    monkeypatch.chdir(work)
    before = tree(tmp_path)
    for path, why in ((".", "is the working directory"), (str(work), "is the working directory"),
                      ("..", "holds the working directory"), (str(tmp_path), "holds the working"),
                      ("/", "holds the working directory")):
        with pytest.raises(OutputError, match=why):
            outputs.write_dir(path, DEMO, fill("new"), replace=True)
    assert tree(tmp_path) == before


def test_symlinks_files_of_another_kind_and_folders_for_files_are_refused(tmp_path):
    target = outputs.write_dir(tmp_path / "out", DEMO, fill("old"))
    (tmp_path / "link").symlink_to(target)
    (tmp_path / "file.txt").write_text("the user's")
    (tmp_path / "anim.gif").write_bytes(b"GIF89a...")
    before = tree(tmp_path)
    cases = [(tmp_path / "link", DEMO, "is a symbolic link"),
             (tmp_path / "file.txt", DEMO, "is a file, not a demo folder"),
             (tmp_path / "out", outputs.GIF, "is a directory; expected the path of a GIF"),
             (tmp_path / "file.txt", outputs.GIF, "is not a GIF animation written by nwn"),
             (tmp_path / "file.txt" / "x.gif", outputs.GIF, "is a file, not a folder")]
    for path, kind, why in cases:
        with pytest.raises(OutputError, match=why):
            outputs.check(path, kind, replace=True)
    outputs.check(tmp_path / "anim.gif", outputs.GIF, replace=True)   # a GIF: may be replaced
    assert tree(tmp_path) == before


def test_a_failing_writer_leaves_no_temporary_file_and_no_new_folder(tmp_path):
    def boom(tmp: Path) -> None:
        tmp.write_text("half")
        raise RuntimeError("simulated failure while writing")

    (tmp_path / "old.gif").write_bytes(b"GIF89a old")
    before = tree(tmp_path)
    for path in (tmp_path / "old.gif", tmp_path / "new" / "deeper" / "x.gif"):
        with pytest.raises(RuntimeError, match="simulated"):
            outputs.write_file(path, outputs.GIF, boom, replace=True)
        assert tree(tmp_path) == before

    def boom_dir(tmp: Path) -> None:
        (tmp / "demo.txt").write_text("half")
        raise RuntimeError("simulated failure while filling")

    with pytest.raises(RuntimeError, match="simulated"):
        outputs.write_dir(tmp_path / "new" / "out", DEMO, boom_dir)
    assert tree(tmp_path) == before



def _write_file(path: Path) -> None:
    outputs.write_file(path, outputs.GIF, lambda t: t.write_bytes(b"GIF89a new"), replace=True)


def _write_text(path: Path) -> None:
    outputs.write_text(path, "index,score,label\n", outputs.CSV_HEADERS("scores", "index,"),
                       replace=True)


def _write_dir(path: Path) -> None:
    outputs.write_dir(path, DEMO, fill("new"), replace=True)


def _floor(path: Path) -> None:
    from nwnlib.base import files

    files.write_atomic(path, lambda t: t.write_bytes(b"new"))


def _floor_text(path: Path) -> None:
    from nwnlib.base import files

    files.write_text_atomic(path, "new")


def _log(path: Path) -> None:
    trajlog.write(trajlog.loads("r1(5):p9(y4),p6(y3)\n"), path)


def _pnml(path: Path) -> None:
    from nwnlib.core import petri

    net = petri.PetriNet("n", ("p",), (), {}, {}, petri.Marking({"p": 1}))
    petri.write_pnml(net, path)


@pytest.mark.parametrize("write", [_floor, _floor_text, _write_file, _write_text, _write_dir, _log,
                                   _pnml], ids=lambda w: w.__name__.strip("_"))
def test_every_atomic_writer_leaves_no_temporary_when_the_rename_fails(write, tmp_path,
                                                                      monkeypatch):
    """The package's atomic writers (one file writer in :mod:`nwnlib.base.files`, the output
    rule's file and folder writers on it): when renaming fails, the old output stands whole
    and nothing else is left beside it (the folder writer's ``.NAME.XXXX.old`` aside too)."""
    old = tmp_path / "out"
    if write is _write_dir:
        outputs.write_dir(old, DEMO, fill("old"))
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)   # the two-rename path
    else:
        old.write_bytes(b"GIF89a old" if write is _write_file else b"index,score,label\nold\n")
    before = tree(tmp_path)

    def replace_fails(src, dst):
        raise OSError(28, "simulated: no space left on device")

    monkeypatch.setattr(os, "replace", replace_fails)
    with pytest.raises(OSError, match="simulated"):
        write(old)
    monkeypatch.undo()
    assert tree(tmp_path) == before


def test_a_failing_write_of_the_floor_writer_leaves_no_temporary(tmp_path):
    """Text that cannot be encoded fails while writing: no temporary file, no new file."""
    from nwnlib.base.files import write_text_atomic

    with pytest.raises(UnicodeEncodeError):
        write_text_atomic(tmp_path / "t.txt", "a lone surrogate \ud800")
    assert tree(tmp_path) == {}
    write_text_atomic(tmp_path / "t.txt", "whole\r\n")
    assert tree(tmp_path) == {"t.txt": b"whole\r\n"}


def test_checkpoints_are_recognised_by_their_format(tmp_path):
    torch.save({"format": "nwnlib-detector-1", "state_dict": {}}, tmp_path / "ours.pt")
    torch.save({"format": "someone-else", "state_dict": {}}, tmp_path / "theirs.pt")
    with zipfile.ZipFile(tmp_path / "plain.zip", "w") as z:
        z.writestr("x/data.pkl", b"nwnlib- but not a pickle of ours")
        z.writestr("y/data.pkl", b"two pickles")
    (tmp_path / "text.pt").write_text("nwnlib-detector-1")
    held = {p.name: outputs.CHECKPOINT.holds(p) for p in sorted(tmp_path.iterdir())}
    assert held == {"ours.pt": True, "plain.zip": False, "text.pt": False, "theirs.pt": False}


def test_dataset_and_duration_table_kinds(tmp_path):
    trajs = trajlog.loads("r1(5):p9(y4),p6(y3)\n\n")
    d = trajlog.write_dataset(tmp_path / "ds", trajs, [{"index": 0, "label": 0}], {"n": 1})
    assert trajlog.DATASET.holds(d)
    (d / "meta.json").write_text("[1, 2]")   # a dataset's meta.json is a JSON object
    assert not trajlog.DATASET.holds(d)
    table = durations.DurationTable.from_moves([durations.MoveDurations.of(9, 6, [5.0, 5.2])],
                                               environment="shopping_mall")
    durations.save(table, tmp_path / "t.json")
    assert durations.TABLE.holds(tmp_path / "t.json")
    (tmp_path / "other.json").write_text(json.dumps({"moves": "not a list"}))
    assert not durations.TABLE.holds(tmp_path / "other.json")
    with pytest.raises(OutputError, match="already exists and is not a duration table"):
        durations.save(table, tmp_path / "other.json", replace=True)


KILLED_WRITER = """
import sys, time
from pathlib import Path
from nwnlib.data import outputs
kind = outputs.Kind("demo folder", True, lambda p: (p / "demo.txt").is_file())
def fill(tmp):
    (tmp / "demo.txt").write_text("new, half")
    print("filling", flush=True)
    time.sleep(60)
outputs.write_dir(sys.argv[1], kind, fill, replace=True)
"""


def test_a_writer_killed_midway_leaves_the_old_output_whole(tmp_path):
    out = outputs.write_dir(tmp_path / "out", DEMO, fill("old"))
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(out)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "filling\n"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "demo.txt").read_text() == "old" and sorted(os.listdir(out)) == ["demo.txt"]


def test_nwn_generate_force_killed_at_any_moment_leaves_one_whole_dataset(tmp_path):
    """``nwn generate --force`` over a previous dataset, killed at nine moments from its start
    to its end: the folder holds one whole dataset each time, the old one or the new one, byte
    for byte, and nothing else; run to its end, the new one."""
    from nwnlib.data.generate import generate

    def snapshot(d: Path) -> dict[str, bytes]:
        return {p.name: p.read_bytes() for p in sorted(d.iterdir())}

    generate("forbidden_zone", 40, seed=1).write(tmp_path / "new")
    new = snapshot(tmp_path / "new")
    old_data = generate("forbidden_zone", 40, seed=0)
    old_data.write(tmp_path / "old")
    old = snapshot(tmp_path / "old")

    def cmd(out: Path) -> list[str]:
        return [sys.executable, "-m", "nwnlib.cli", "generate", "--case", "forbidden_zone",
                "--n", "40", "--seed", "1", "--quiet", "--force", "--out", str(out)]

    old_data.write(tmp_path / "out")
    t0 = time.perf_counter()
    assert subprocess.run(cmd(tmp_path / "out"), capture_output=True).returncode == 0
    whole = time.perf_counter() - t0
    assert snapshot(tmp_path / "out") == new
    for k in range(9):
        out = tmp_path / f"out{k}"
        old_data.write(out)
        proc = subprocess.Popen(cmd(out), stderr=subprocess.DEVNULL)
        time.sleep(whole * k / 8)
        proc.kill()
        proc.wait()
        assert snapshot(out) in (old, new), f"killed after {whole * k / 8:.2f} s: a mixed dataset"


def test_a_file_at_the_old_temporary_name_is_left_alone(tmp_path):
    """The checkpoint writer used ``.NAME.tmp`` beside the output; whatever stands there now is
    someone else's and survives a save."""
    from nwnlib.data.generate import generate
    from nwnlib.detect import detectors, train

    (tmp_path / ".m.pt.tmp").write_text("the user's")
    d = generate("forbidden_zone", 20, seed=0)
    tc = train.TrainConfig(epochs=1)
    result = detectors.fit(d.trajectories, [r["label"] for r in d.labels], "team", tc)
    detectors.save(tmp_path / "m.pt", result, tc)
    assert (tmp_path / ".m.pt.tmp").read_text() == "the user's"
    assert sorted(os.listdir(tmp_path)) == [".m.pt.tmp", "m.pt"]
    assert outputs.CHECKPOINT.holds(tmp_path / "m.pt")
