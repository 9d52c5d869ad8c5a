"""The README's Python quick start runs as written (a doctest), from a folder holding a copy of
the first lines of the authors' ``Dataset1_noisy.txt`` (``tests/data/authors``)."""

from __future__ import annotations

import doctest
import os
import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_doctests() -> list[str]:
    """The README's ``pycon`` blocks."""
    return re.findall(r"```pycon\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_readme_quick_start_runs(tmp_path, monkeypatch):
    blocks = readme_doctests()
    assert blocks, "the README has no pycon block"
    shutil.copy(ROOT / "tests" / "data" / "authors" / "Dataset1_noisy_first300.txt",
                tmp_path / "Dataset1_noisy.txt")
    monkeypatch.chdir(tmp_path)
    parser, runner = doctest.DocTestParser(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for i, block in enumerate(blocks):
        test = parser.get_doctest(block, {}, f"README block {i}", "README.md", 0)
        assert test.examples, f"README block {i} holds no example"
        result = runner.run(test, out=lambda s: print(s, end=""))
        assert result.failed == 0, f"README block {i}: {result.failed} failing examples"
    assert (tmp_path / "build" / "sequentiality" / "labels.csv").is_file()


#: smoke sizes for the README's command-line examples (same commands, toy sizes)
SMOKE = {"generate": {"--n": "20"}, "mine": {"--budget": "1"}}
EXTRA = {"simulate": ["--repeats", "1", "--quiet"], "train": ["--epochs", "1", "--quiet"],
         "generate": ["--quiet"]}


def readme_commands() -> list[list[str]]:
    """The ``nwn`` lines of the README's "Command line" block, as argument lists."""
    import shlex

    section = (ROOT / "README.md").read_text().split("## Command line", 1)[1]
    block = re.search(r"```sh\n(.*?)```", section, flags=re.S).group(1).replace("\\\n", " ")
    return [shlex.split(line, comments=True) for line in block.splitlines() if line.strip()]


def smoke(argv: list[str]) -> list[str]:
    out = list(argv)
    for flag, value in SMOKE.get(argv[1], {}).items():
        out[out.index(flag) + 1] = value
    return out + EXTRA.get(argv[1], [])


def test_readme_command_line_examples_run_and_leave_a_clone_clean(tmp_path):
    """Every example of the README's command-line block runs (at toy sizes) from a fresh clone
    of the repository, and afterwards ``git status`` there is clean: they write under build/."""
    import subprocess
    import sys

    commands = readme_commands()
    assert [c[0] for c in commands] == ["nwn"] * len(commands) and len(commands) >= 9
    assert {"generate", "simulate", "train", "evaluate", "detect", "mine", "watch"} <= {
        c[1] for c in commands}
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    for argv in commands:
        # PYTHONSAFEPATH: the code under test, not the clone's copy of the package
        run = subprocess.run([sys.executable, "-m", "nwnlib.cli", *smoke(argv)[1:]], cwd=clone,
                             capture_output=True, text=True, timeout=600,
                             env={**os.environ, "PYTHONSAFEPATH": "1"})
        assert run.returncode == 0, (argv, run.stderr[-2000:])
        assert "Traceback" not in run.stderr, (argv, run.stderr[-2000:])
    status = subprocess.run(["git", "status", "--porcelain", "--ignored=no"], cwd=clone,
                            capture_output=True, text=True, check=True).stdout
    assert status == "", status
    assert (clone / "build" / "fz" / "meta.json").is_file() and (clone / "build" / "fz.pt").is_file()
