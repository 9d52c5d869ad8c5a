"""One pipeline stage: a numbered notebook run by papermill (docs/design.md §9, issue 27).

Every stage of ``dvc.yaml`` is one line::

    python -m nwnlib.experiments.notebook NAME [SUFFIX] [-p KEY VALUE ...]

which runs ``notebooks/NAME.ipynb`` with papermill (kernel ``python3``, working directory
``notebooks/``, the cells' output logged, no progress bar) into
``build/notebooks/NAME[_SUFFIX].ipynb`` (the folder made first; never over the source); the
options after NAME and SUFFIX go to papermill as they are (``-p`` parameters, typed as
papermill types them). Its exit status is papermill's.

Which project modules a stage loads (issue 27 §1): with the environment variable
``NWN_MODULES_DIR`` naming a folder, the runner also writes there
``NAME[_SUFFIX].json`` (the executed notebook's stem, one file per stage): every ``nwnlib``
module loaded by the notebook's kernel after its last cell, and by this runner, with its file
relative to the project (:func:`project_modules`). It is taken from the kernel's
``sys.modules`` once the cells ran (a silent request of the kernel, outside the notebook: the
executed notebook is the same), so imports inside functions and in a notebook's last cells count,
and a notebook that writes no metrics (Table I's) is recorded as well. Nothing of it enters
the figures, tables or metrics. ``tests/test_pipeline.py`` records the smoke graph this way
and checks that each stage's ``deps`` in ``dvc.yaml`` hold every recorded file, or a folder
above it. Modules loaded only in worker processes (``nwnlib.experiments.parallel``'s) are
not seen; they run what their stage's kernel loads.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

from ..base.files import write_text_atomic

__all__ = ["MODULES_ENV", "command", "main", "output_path", "project_modules"]

#: names the folder that receives each stage's loaded modules (unset: nothing is recorded)
MODULES_ENV = "NWN_MODULES_DIR"
NOTEBOOKS = Path("notebooks")
EXECUTED = Path("build") / "notebooks"
ENGINE = "nwn"   # papermill's nbclient engine, asking the kernel for its modules at the end
PROJECT = Path(__file__).resolve().parents[2]   # the folder that holds the nwnlib package
USAGE = "usage: python -m nwnlib.experiments.notebook NAME [SUFFIX] [PAPERMILL_OPTIONS ...]"

# what the kernel runs after the last cell (silently: no output, no execution count, nothing
# left in its namespace); {path!r} receives the modules as JSON
_SNAPSHOT = """\
def _nwn_modules(path):
    import json, sys
    mods = {{n: getattr(m, "__file__", None) for n, m in list(sys.modules.items())
             if n == "nwnlib" or n.startswith("nwnlib.")}}
    with open(path, "w") as f:
        json.dump(mods, f)
_nwn_modules({path!r})
del _nwn_modules
"""


def output_path(name: str, suffix: str | None = None) -> Path:
    """Where the stage's executed notebook goes: ``build/notebooks/NAME[_SUFFIX].ipynb``.

    >>> output_path("02_generate_datasets", "simultaneity").as_posix()
    'build/notebooks/02_generate_datasets_simultaneity.ipynb'
    >>> output_path("08_report_tables").as_posix()
    'build/notebooks/08_report_tables.ipynb'
    """
    return EXECUTED / f"{name}_{suffix}.ipynb" if suffix else EXECUTED / f"{name}.ipynb"


def command(name: str, suffix: str | None = None, options: Sequence[str] = ()) -> list[str]:
    """papermill's arguments for the stage (the options the pipeline has always run with).

    >>> command("11_report_table1", None, ["-p", "scale", "smoke"])   # doctest: +NORMALIZE_WHITESPACE
    ['-k', 'python3', '--cwd', 'notebooks', '--no-progress-bar', '--log-output', '--engine', 'nwn',
     'notebooks/11_report_table1.ipynb', 'build/notebooks/11_report_table1.ipynb',
     '-p', 'scale', 'smoke']
    """
    return ["-k", "python3", "--cwd", NOTEBOOKS.as_posix(), "--no-progress-bar", "--log-output",
            "--engine", ENGINE, (NOTEBOOKS / f"{name}.ipynb").as_posix(),
            output_path(name, suffix).as_posix(), *options]


def project_modules(modules: Mapping[str, ModuleType | str | None],
                    root: Path = PROJECT) -> dict[str, str]:
    """The ``nwnlib`` modules among ``modules`` (``sys.modules``, or names to files) with their
    files, relative to ``root`` where they lie under it (POSIX), sorted by name; modules without
    a file are left out.

    >>> import nwnlib.experiments
    >>> project_modules({"nwnlib.experiments": nwnlib.experiments, "json": json, "nwnlib.x": None})
    {'nwnlib.experiments': 'nwnlib/experiments/__init__.py'}
    """
    out = {}
    for name in sorted(modules):
        if name != "nwnlib" and not name.startswith("nwnlib."):
            continue
        mod = modules[name]
        file = mod if isinstance(mod, str) or mod is None else getattr(mod, "__file__", None)
        if not file:
            continue
        path = Path(file).resolve()
        out[name] = (path.relative_to(root).as_posix() if path.is_relative_to(root)
                     else path.as_posix())
    return out


def _engine(snapshot: Path | None):
    """papermill's nbclient engine, whose client runs :data:`_SNAPSHOT` into ``snapshot`` in
    the kernel after the notebook's cells (``None``: papermill's engine as it is)."""
    from papermill.clientwrap import PapermillNotebookClient
    from papermill.engines import NBClientEngine, logger
    from papermill.utils import merge_kwargs, remove_args

    class Client(PapermillNotebookClient):
        def papermill_execute_cells(self):
            super().papermill_execute_cells()
            if snapshot is not None:
                reply = self.wait_for_reply(self.kc.execute(
                    _SNAPSHOT.format(path=str(snapshot)), silent=True, store_history=False))
                if reply is None or reply["content"]["status"] != "ok":
                    content = reply["content"] if reply else {}
                    raise RuntimeError(f"the kernel could not list its modules into {snapshot}: "
                                       f"{content.get('ename')}: {content.get('evalue')}")

    class Engine(NBClientEngine):   # NBClientEngine.execute_managed_notebook with Client
        @classmethod
        def execute_managed_notebook(cls, nb_man, kernel_name, log_output=False,
                                     stdout_file=None, stderr_file=None, start_timeout=60,
                                     execution_timeout=None, **kwargs):
            kwargs = remove_args(["input_path"], **kwargs)
            safe_kwargs = remove_args(["timeout", "startup_timeout"], **kwargs)
            final_kwargs = merge_kwargs(
                safe_kwargs, timeout=execution_timeout if execution_timeout else
                kwargs.get("timeout"), startup_timeout=start_timeout, kernel_name=kernel_name,
                log=logger, log_output=log_output, stdout_file=stdout_file,
                stderr_file=stderr_file)
            return Client(nb_man, **final_kwargs).execute()

    return Engine


def _record(folder: Path, name: str, suffix: str | None, snapshot: Path) -> Path:
    """The kernel's modules (``snapshot``) and this process's, as ``folder/STEM.json`` (the
    executed notebook's stem)."""
    kernel = json.loads(snapshot.read_text())
    # run as __main__, this module is not in sys.modules under its name
    here = {**sys.modules, "nwnlib.experiments.notebook": __file__}
    modules = dict(sorted({**project_modules(kernel), **project_modules(here)}.items()))
    executed = output_path(name, suffix)
    out = folder / f"{executed.stem}.json"
    write_text_atomic(out, json.dumps({"notebook": (NOTEBOOKS / f"{name}.ipynb").as_posix(),
                                       "executed": executed.as_posix(), "modules": modules},
                                      indent=1) + "\n")
    return out


def _fail(message: str) -> int:
    print(f"{USAGE}\nnwnlib.experiments.notebook: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the stage ``argv`` names (``NAME [SUFFIX] [PAPERMILL_OPTIONS ...]``): papermill's
    exit status; 2 with one error line for a missing or unknown notebook.

    >>> main(["no_such_notebook"])
    2
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0].startswith("-"):
        return _fail("the notebook's NAME comes first (a file notebooks/NAME.ipynb)")
    name, args = args[0], args[1:]
    suffix = args.pop(0) if args and not args[0].startswith("-") else None
    if not (NOTEBOOKS / f"{name}.ipynb").is_file():
        return _fail(f"{NOTEBOOKS / f'{name}.ipynb'}: no such notebook (run it from the "
                     "repository's root)")
    folder = os.environ.get(MODULES_ENV)
    if folder and not Path(folder).is_dir():
        return _fail(f"{MODULES_ENV}={folder}: not a folder")
    snapshot = None
    if folder:
        fd, tmp = tempfile.mkstemp(prefix=".kernel-", suffix=".tmp", dir=folder)
        os.close(fd)
        snapshot = Path(tmp)
    from papermill.cli import papermill
    from papermill.engines import papermill_engines

    papermill_engines.register(ENGINE, _engine(snapshot))
    EXECUTED.mkdir(parents=True, exist_ok=True)
    code = 1
    try:   # papermill's command line as it is: usage errors 2, a failing cell its traceback
        papermill.main(args=command(name, suffix, args), prog_name="papermill")
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 1
        if code == 0 and snapshot is not None:
            _record(Path(folder), name, suffix, snapshot)
    finally:
        if snapshot is not None:
            snapshot.unlink(missing_ok=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
