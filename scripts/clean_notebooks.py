"""Commit notebooks clean: no outputs and no execution counts, except in the cells marked
``# NBVAL_CHECK_OUTPUT``, whose outputs nbval compares (``--nbval-lax``).

    python scripts/clean_notebooks.py [--execute] notebooks/*.ipynb

``--execute`` first runs each notebook at smoke scale (figures to a temporary folder) so that the
checked cells hold fresh outputs.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import nbformat

CHECK = "NBVAL_CHECK_OUTPUT"


def execute(nb: nbformat.NotebookNode, path: Path) -> None:
    from nbclient import NotebookClient

    NotebookClient(nb, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()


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
    ap.add_argument("notebooks", nargs="+", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="nwn-figures-") as figures:   # removed at the end
        if args.execute:   # smoke scale, figures outside the repository
            os.environ.setdefault("NWN_SCALE", "smoke")
            os.environ.setdefault("NWN_FIGURES", figures)
        for path in args.notebooks:
            nb = nbformat.read(path, as_version=4)
            if args.execute:
                execute(nb, path)
            nbformat.write(clean(nb), path)
            print(f"cleaned {path}")


if __name__ == "__main__":
    main()
