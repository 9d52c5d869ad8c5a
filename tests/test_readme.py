"""The README's Python quick start runs as written (a doctest), from a folder holding a copy of
the first lines of the authors' ``Dataset1_noisy.txt`` (``tests/data/authors``)."""

from __future__ import annotations

import doctest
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
    assert (tmp_path / "data" / "sequentiality" / "labels.csv").is_file()
