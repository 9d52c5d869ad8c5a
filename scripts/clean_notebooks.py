"""Commit notebooks clean: no outputs and no execution counts, except in the cells marked
``# NBVAL_CHECK_OUTPUT``, whose outputs nbval compares (``--nbval-lax``).

    python scripts/clean_notebooks.py [--execute [--in TREE]] notebooks/*.ipynb

``--execute`` first runs each notebook at smoke scale (figures to a temporary folder) so that the
checked cells hold fresh outputs. nbval compares them in a copy of the working tree after the
smoke graph (``tests/test_pipeline.py``), so a notebook that reads the pipeline's outputs
(``../build``, ``../figures``: 09, 10, 11) must run beside the smoke graph's outputs, not the
working tree's full-scale ones: ``--in TREE`` runs it from ``TREE/notebooks`` (its relative paths
then read ``TREE``'s outputs), TREE a copy where the smoke graph ran (``nwn reproduce`` with
``scale: smoke``). The notebook's source is the one named; it is written back there.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import nbformat

CHECK = "NBVAL_CHECK_OUTPUT"


def execute(nb: nbformat.NotebookNode, path: Path, tree: Path | None = None) -> None:
    """Run ``nb`` in ``path``'s folder, or in ``tree/notebooks`` when a tree is given."""
    from nbclient import NotebookClient

    where = path.parent if tree is None else tree / "notebooks"
    NotebookClient(nb, kernel_name="python3", resources={"metadata": {"path": str(where)}}).execute()


def clean(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """Checked cells keep their outputs and get their ordinal among code cells as execution count
    (nbval refuses outputs on a cell without one); every other cell is cleared."""
    ordinal = 0
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
        if cell.cell_type != "code":
            continue
        ordinal += 1
        if CHECK in cell.source and cell.outputs:
            cell.execution_count = ordinal
            for out in cell.outputs:
                if "execution_count" in out:
                    out["execution_count"] = ordinal
        else:
            cell.execution_count = None
            cell.outputs = []
    return nb


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--execute", action="store_true")
    ap.add_argument("--in", dest="tree", type=Path, default=None,
                    help="with --execute: run from TREE/notebooks (a copy after the smoke graph)")
    ap.add_argument("notebooks", nargs="+", type=Path)
    args = ap.parse_args()
    if args.tree is not None and not (args.execute and (args.tree / "notebooks").is_dir()):
        ap.error("--in TREE: with --execute, TREE a working-tree copy (it has notebooks/)")
    with tempfile.TemporaryDirectory(prefix="nwn-figures-") as figures:   # removed at the end
        if args.execute:   # smoke scale, figures outside the repository
            os.environ.setdefault("NWN_SCALE", "smoke")
            os.environ.setdefault("NWN_FIGURES", figures)
        for path in args.notebooks:
            nb = nbformat.read(path, as_version=4)
            if args.execute:
                execute(nb, path, args.tree)
            nbformat.write(clean(nb), path)
            print(f"cleaned {path}")


if __name__ == "__main__":
    main()
