"""The committed notebooks as nbval reads them (``--nbval-lax`` in
``tests/test_pipeline.py::test_nbval_over_the_notebooks_after_the_smoke_graph``): a cell marked
``# NBVAL_CHECK_OUTPUT`` is compared only where it stores an output, since nbval takes a cell with
no stored output for one never run and compares nothing. So every marked cell must store one,
every notebook must have a marked cell, and the stored execution counts are those
``scripts/clean_notebooks.py`` writes (a checked cell its ordinal among the code cells, every
other code cell none and no output). Fast: no notebook is run here."""

from __future__ import annotations

import copy
import importlib.util
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
CHECK = "# NBVAL_CHECK_OUTPUT"


def _clean_notebooks():
    spec = importlib.util.spec_from_file_location("clean_notebooks",
                                                  ROOT / "scripts" / "clean_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _code_cells(path: Path) -> list[tuple[int, nbformat.NotebookNode]]:
    nb = nbformat.read(path, as_version=4)
    return list(enumerate((c for c in nb.cells if c.cell_type == "code"), start=1))


def _checked(cell) -> bool:
    return any(line.strip() == CHECK for line in cell.source.splitlines())


def test_the_notebooks_are_found():
    assert len(NOTEBOOKS) >= 11
    assert [p.name[:2] for p in NOTEBOOKS] == [f"{k:02d}" for k in range(1, len(NOTEBOOKS) + 1)]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_notebook_has_a_checked_cell(path):
    assert [k for k, c in _code_cells(path) if _checked(c)], \
        f"{path.name}: no cell marked {CHECK}: nbval compares nothing in it"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_checked_cell_stores_its_output(path):
    """A marked cell stores a non-empty text output (what nbval compares), from a run that did
    not fail, under its ordinal as execution count."""
    for k, cell in _code_cells(path):
        if not _checked(cell):
            continue
        where = f"{path.name}, code cell {k}"
        assert cell.outputs, f"{where}: marked {CHECK} but stores no output (nbval skips it)"
        assert cell.execution_count == k, f"{where}: execution_count {cell.execution_count}"
        for out in cell.outputs:
            assert out.output_type != "error", f"{where}: stores an error"
            if out.output_type == "stream":
                assert out.name == "stdout" and out.text.strip(), f"{where}: {out}"
            if "execution_count" in out:
                assert out.execution_count == k, f"{where}: output's execution_count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_unchecked_cells_are_committed_clean(path):
    for k, cell in _code_cells(path):
        if not _checked(cell):
            assert (cell.execution_count, cell.outputs) == (None, []), \
                f"{path.name}, code cell {k}: not marked {CHECK} but stores an output or a count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebooks_are_what_clean_notebooks_writes(path):
    """``scripts/clean_notebooks.py`` (without ``--execute``) leaves a committed notebook as it
    is: the same cells, outputs and counts."""
    nb = nbformat.read(path, as_version=4)
    cleaned = _clean_notebooks().clean(copy.deepcopy(nb))
    assert nbformat.writes(cleaned) == nbformat.writes(nb)


def test_clean_notebooks_keeps_only_the_checked_outputs():
    """The script itself, on a notebook with outputs everywhere: the marked cell keeps its output
    under its ordinal, the others lose theirs and their counts; markdown cells do not count."""
    v4 = nbformat.v4
    out = v4.new_output("stream", name="stdout", text="3\n")
    result = v4.new_output("execute_result", data={"text/plain": "7"}, execution_count=9)
    nb = v4.new_notebook(cells=[
        v4.new_code_cell("x = 1", execution_count=4, outputs=[out]),
        v4.new_markdown_cell("text"),
        v4.new_code_cell(f"{CHECK}\nprint(3)\n7", execution_count=9, outputs=[out, result]),
        v4.new_code_cell(f"{CHECK}\nprint(3)", execution_count=11, outputs=[]),
    ])
    cleaned = _clean_notebooks().clean(nb)
    codes = [c for c in cleaned.cells if c.cell_type == "code"]
    assert [(c.execution_count, len(c.outputs)) for c in codes] == [(None, 0), (2, 2), (None, 0)]
    assert codes[1].outputs[1].execution_count == 2


def test_clean_notebooks_runs_beside_a_tree_only_when_executing(tmp_path):
    """``--in TREE`` (run from a smoke graph's copy) wants ``--execute`` and a tree with
    ``notebooks/``; nothing is written otherwise."""
    script = ROOT / "scripts" / "clean_notebooks.py"
    nb = tmp_path / "n.ipynb"
    nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1")]), nb)
    before = nb.read_bytes()
    (tmp_path / "tree" / "notebooks").mkdir(parents=True)
    for argv in (["--in", str(tmp_path / "tree")], ["--execute", "--in", str(tmp_path)]):
        run = subprocess.run([sys.executable, str(script), *argv, str(nb)], capture_output=True,
                             text=True)
        assert run.returncode == 2 and "--in TREE" in run.stderr
        assert nb.read_bytes() == before
