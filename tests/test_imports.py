"""The package's layers (docs/design.md §10, the layout issue): who may import whom.

Two checks: a static one over every module's import statements (each folder of ``nwnlib`` is a
layer, and a module imports only its own layer and the layers below it, plus the finer rules of
the detectors; each layer's "Layer rule:" says the same; no module uses another's private
names), and a dynamic one in fresh interpreters (what importing a module really loads).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import nwnlib

PACKAGE = Path(nwnlib.__file__).parent

#: the floor: shared helpers (natural order, located errors, atomic writes) below every layer;
#: it imports nothing of the project, and every other layer may import it.
FLOOR = "base"
#: layer -> the layers its modules may import (besides their own and the package root).
ALLOWED: dict[str, set[str]] = {
    "base": set(),
    "ltl": {"base"},
    "core": {"base", "ltl"},
    "data": {"base", "ltl", "core"},
    "lowlevel": {"base", "ltl", "core", "data"},
    "detect": {"base", "ltl", "core", "data"},
    "experiments": {"base", "ltl", "core", "data", "lowlevel", "detect"},
    "cli": {"base", "ltl", "core", "data", "lowlevel", "detect", "experiments"},
}
#: the detectors read logs, never nets or simulators: modules of allowed layers they must not use.
DETECT_FORBIDDEN = {"nwnlib.core.nwn", "nwnlib.core.petri", "nwnlib.core.guidance",
                    "nwnlib.data.generate", "nwnlib.data.replay"}
#: inside data, the log side (what the detectors import) does not import the nets.
LOG_SIDE = {"nwnlib.data.trajlog", "nwnlib.data.cases", "nwnlib.data.durations", "nwnlib.data.stream",
            "nwnlib.data.authors", "nwnlib.data.outputs"}


def modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = list(f.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def layer_of(module: str) -> str | None:
    """``nwnlib.data.trajlog`` -> ``data``; ``nwnlib.cli`` -> ``cli``; the package root -> None."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def source(node: ast.ImportFrom, package: str) -> str:
    """The dotted module a ``from ... import`` statement in ``package`` reads from (relative
    imports resolved: ``from ..ltl import x`` in ``nwnlib.data`` is ``nwnlib.ltl``)."""
    if not node.level:
        return node.module or ""
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imported(module: str, path: Path) -> set[str]:
    """The project modules named by ``path``'s import statements (resolved to dotted names,
    ``from x import y`` giving ``x.y`` when ``y`` is a module of the package)."""
    known = modules()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "nwnlib"}
        elif isinstance(node, ast.ImportFrom):
            src = source(node, package)
            if src.split(".")[0] != "nwnlib":
                continue
            subs = {f"{src}.{a.name}" for a in node.names} & set(known)
            out |= subs or {src}
    return out


MODULES = modules()


def test_every_module_lives_in_a_layer():
    layers = {layer_of(m) for m in MODULES} - {None}
    assert layers == set(ALLOWED), layers
    top = sorted(m for m in MODULES if m.count(".") == 1 and not (PACKAGE / m.split(".")[1]).is_dir())
    assert top == ["nwnlib.cli"], top  # only the command line sits beside the layer folders


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_only_its_layer_and_those_below(module):
    own = layer_of(module)
    if own is None:  # the package root re-exports short names lazily, by import_module
        return
    for target in imported(module, MODULES[module]):
        other = layer_of(target)
        assert other is None or other == own or other in ALLOWED[own], (module, target)
        if own == "detect":
            assert target not in DETECT_FORBIDDEN, (module, target)
        if module in LOG_SIDE:
            assert target not in DETECT_FORBIDDEN, (module, target)


def test_the_layer_check_sees_relative_and_lazy_imports(tmp_path):
    """The static check resolves ``from ..x import y`` and imports inside functions."""
    f = tmp_path / "m.py"
    f.write_text("from ..core import nwn\nfrom .. import ltl\n"
                 "def g():\n    from ..data.generate import generate\n")
    assert imported("nwnlib.detect.m", f) == {"nwnlib.core.nwn", "nwnlib.ltl",
                                             "nwnlib.data.generate"}


def stated_layers(doc: str) -> set[str]:
    """The layers a layer's docstring says it may import: the layer names (``nwnlib.X``,
    ``nwnlib.X.module`` or plain ``X`` in double backquotes) in its "Layer rule:" up to the first
    ``;`` (what follows are the finer rules and what it never imports)."""
    rule = doc.split("Layer rule:", 1)[1].split(";", 1)[0]
    names = re.findall(r"``(?:nwnlib\.)?([a-z_]+)[a-z_.]*``", rule)
    return {n for n in names if n in ALLOWED}


def test_each_layer_says_what_it_may_import():
    """Each layer's "Layer rule:" names exactly the layers below it that :data:`ALLOWED` (what
    the import check enforces) lets it import; the floor may go unnamed (every layer may)."""
    for layer in ALLOWED:
        if layer == "cli":
            continue
        doc = ast.get_docstring(ast.parse((PACKAGE / layer / "__init__.py").read_text()))
        assert doc and "Layer rule: " in doc, layer
        assert stated_layers(doc) - {FLOOR} == ALLOWED[layer] - {FLOOR}, (layer, stated_layers(doc))
    assert all(FLOOR in below for layer, below in ALLOWED.items() if layer != FLOOR)
    assert ALLOWED[FLOOR] == set()
    listed = re.findall(r"^``nwnlib\.([a-z_]+)``", nwnlib.__doc__, re.M)   # the package's table
    assert listed == ["base", "ltl", "core", "data", "lowlevel", "detect", "experiments", "cli"]
    assert set(listed) == set(ALLOWED)


def test_the_rule_check_sees_a_wrong_docstring():
    """A docstring naming a layer it may not import, or leaving one out, does not pass."""
    right = "Data.\n\nLayer rule: imports ``nwnlib.ltl`` and ``nwnlib.core``; never ``nwnlib.detect``."
    assert stated_layers(right) == ALLOWED["data"] - {FLOOR}
    for wrong in ["Layer rule: imports ``nwnlib.ltl`` only; never torch.",
                  "Layer rule: imports ``nwnlib.ltl``, ``nwnlib.core`` and ``nwnlib.detect.model``."]:
        assert stated_layers(wrong) != ALLOWED["data"] - {FLOOR}, wrong


def dotted(node: ast.expr) -> str | None:
    """``a.b.c`` of a chain of names and attributes; None for anything else."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = dotted(node.value)
        return f"{base}.{node.attr}" if base else None
    return None


def private_uses(module: str, path: Path) -> set[str]:
    """The private names of other project modules that ``path`` uses, as ``module._name``:
    ``from X import _y`` and ``X._y`` on a project module it imported (dunders are public)."""
    known = modules()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    names: dict[str, str] = {}   # local name -> the project module it is
    out = set()

    def private(name: str) -> bool:
        return name.startswith("_") and not name.endswith("__")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "nwnlib":   # ``import nwnlib.x.y [as z]``
                    names.update({a.asname: a.name} if a.asname else {"nwnlib": "nwnlib"})
        elif isinstance(node, ast.ImportFrom):
            src = source(node, package)
            if src.split(".")[0] != "nwnlib":
                continue
            for a in node.names:
                if f"{src}.{a.name}" in known:
                    names[a.asname or a.name] = f"{src}.{a.name}"
                elif private(a.name) and src != module:
                    out.add(f"{src}.{a.name}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr):
            chain = dotted(node.value)
            if chain is None or chain.split(".")[0] not in names:
                continue
            head, _, rest = chain.partition(".")
            target = names[head] + (f".{rest}" if rest else "")
            if target in known and target != module:
                out.add(f"{target}.{node.attr}")
    return out


def test_no_module_uses_another_modules_private_names():
    """A name another module needs is public (and documented), not reached for by its
    underscore: ``from nwnlib.ltl.automaton import _natural_key`` was the pattern."""
    found = {m: uses for m in MODULES if (uses := private_uses(m, MODULES[m]))}
    assert not {m: u for m, u in found.items() if u}, "private names used across modules"


def test_the_private_name_check_sees_imports_and_attributes(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from ..ltl.automaton import _natural_key, to_dfa\nfrom . import trajlog\n"
                 "import nwnlib.core.env as envmod\nfrom ..data import outputs as o\n"
                 "import nwnlib.core.petri\n"
                 "def g():\n    return trajlog._x, envmod._PLACE_RE, o.__name__, o.check, _own\n"
                 "def h():\n    return nwnlib.core.petri._y, nwnlib.core.petri.fire\n"
                 "_own = 1\n")
    assert private_uses("nwnlib.data.m", f) == {"nwnlib.ltl.automaton._natural_key",
                                                "nwnlib.data.trajlog._x",
                                                "nwnlib.core.env._PLACE_RE",
                                                "nwnlib.core.petri._y"}


def test_short_names_reach_every_module_of_the_layers():
    """``from nwnlib import trajlog``: the registry of short names is complete and exact."""
    layered = {m.rsplit(".", 1)[1]: layer_of(m) for m in MODULES
               if m.count(".") == 2 and layer_of(m) in ("core", "data", "detect", "experiments")
               and not m.endswith("__init__")}
    assert nwnlib.MODULES == layered
    from nwnlib import env, generate, ltl, trajlog

    assert (env.__name__, generate.__name__, trajlog.__name__, ltl.__name__) == (
        "nwnlib.core.env", "nwnlib.data.generate", "nwnlib.data.trajlog", "nwnlib.ltl")
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        nwnlib.nonsense  # noqa: B018


def loaded_after(module: str) -> set[str]:
    code = f"import json, sys, {module}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout))


def test_import_nwnlib_loads_nothing_else_of_the_project():
    assert {m for m in loaded_after("nwnlib") if m.startswith("nwnlib")} == {"nwnlib"}


@pytest.mark.parametrize("module", ["nwnlib.ltl", "nwnlib.core.env", "nwnlib.data.outputs",
                                    "nwnlib.core.petri", "nwnlib.base.order",
                                    "nwnlib.base.errors", "nwnlib.base.files"])
def test_leaf_modules_import_nothing_of_the_project(module):
    """... but the floor (and the floor's modules nothing at all)."""
    ours = {m for m in loaded_after(module) if m.startswith("nwnlib")}
    parents = {".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 1)}
    floor = {m for m in ours if m.split(".")[:2] == ["nwnlib", FLOOR]} \
        if layer_of(module) != FLOOR else set()
    assert ours <= {module} | parents | floor | {m for m in ours if m.startswith(module + ".")}, ours


def test_the_log_reader_loads_only_the_output_rule_of_the_project():
    """``trajlog`` (what every detector imports to read a log) brings in ``outputs`` and the
    floor's natural order and atomic writer only."""
    ours = {m for m in loaded_after("nwnlib.data.trajlog") if m.startswith("nwnlib")}
    assert ours == {"nwnlib", "nwnlib.data", "nwnlib.data.trajlog", "nwnlib.data.outputs",
                    "nwnlib.base", "nwnlib.base.order", "nwnlib.base.files"}


@pytest.mark.parametrize("module", ["nwnlib.ltl", "nwnlib.core.petri", "nwnlib.core.nwn",
                                    "nwnlib.data.generate", "nwnlib.data.replay",
                                    "nwnlib.experiments.config", "nwnlib.detect.oracle",
                                    "nwnlib.ltl.learn", "nwnlib.data.mine"])
def test_formal_core_loads_no_simulator_or_learner(module):
    mods = loaded_after(module)
    assert not {"torch", "vmas", "ompl"} & {m.split(".")[0] for m in mods}


@pytest.mark.parametrize("module", ["nwnlib.detect.encoding", "nwnlib.detect.model",
                                    "nwnlib.detect.train", "nwnlib.detect.baselines",
                                    "nwnlib.data.authors", "nwnlib.detect.oracle",
                                    "nwnlib.detect.conditioned", "nwnlib.detect.attribution",
                                    "nwnlib.detect.state", "nwnlib.detect.team",
                                    "nwnlib.detect.detectors", "nwnlib.data.mine"])
def test_learner_reads_logs_not_nets(module):
    mods = loaded_after(module)
    assert not DETECT_FORBIDDEN & mods
    assert not any(m.startswith("nwnlib.lowlevel") for m in mods)


def test_nothing_imports_the_cli():
    for module in ["nwnlib.data.generate", "nwnlib.detect.train", "nwnlib.lowlevel.simulate",
                   "nwnlib.experiments.config", "nwnlib.experiments.pipeline"]:
        assert "nwnlib.cli" not in loaded_after(module)
