"""The module map of DESIGN.md §10: who may import whom, checked in fresh interpreters."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def loaded_after(module: str) -> set[str]:
    code = f"import json, sys, {module}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout))


@pytest.mark.parametrize("module", ["nwnlib.ltl", "nwnlib.env", "nwnlib.trajlog", "nwnlib.petri"])
def test_leaf_modules_import_nothing_of_the_project(module):
    ours = {m for m in loaded_after(module) if m.startswith("nwnlib")}
    assert ours <= {"nwnlib", module} | {m for m in ours if m.startswith(module + ".")}, ours


@pytest.mark.parametrize("module", ["nwnlib.ltl", "nwnlib.petri", "nwnlib.nwn", "nwnlib.generate",
                                    "nwnlib.replay", "nwnlib.config", "nwnlib.oracle"])
def test_formal_core_loads_no_simulator_or_learner(module):
    mods = loaded_after(module)
    assert not {"torch", "vmas", "ompl"} & {m.split(".")[0] for m in mods}


@pytest.mark.parametrize("module", ["nwnlib.encoding", "nwnlib.model", "nwnlib.train",
                                    "nwnlib.baselines", "nwnlib.authors", "nwnlib.oracle"])
def test_learner_reads_logs_not_nets(module):
    mods = loaded_after(module)
    assert not {"nwnlib.nwn", "nwnlib.petri", "nwnlib.generate"} & mods
    assert not any(m.startswith("nwnlib.lowlevel") for m in mods)


def test_nothing_imports_the_cli():
    for module in ["nwnlib.generate", "nwnlib.train", "nwnlib.lowlevel.simulate", "nwnlib.config"]:
        assert "nwnlib.cli" not in loaded_after(module)
