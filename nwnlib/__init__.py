"""nwnlib — Nets-within-Nets multi-robot missions and spurious-behaviour detection.

The system of Salanova et al., "High-Level Multi-Robot Trajectory Planning And Spurious Behavior
Detection" (arXiv 2510.17261): environments and missions modelled as Nets-within-Nets, trajectory
generation with exact ground truth, low-level timing from a physics simulator, and a Transformer
detector.

The package is built in layers; each folder is one, and a module imports only from its own
layer and the layers below it (``tests/test_imports.py`` checks this):

====================  ==================================================================
``nwnlib.base``       the floor every layer shares: ``order``, ``errors``, ``files``
``nwnlib.ltl``        missions: LTLf syntax, semantics, minimal DFAs, the exact monitor
``nwnlib.core``       the environment and the nets: ``env``, ``petri``, ``nwn``
``nwnlib.data``       logs and datasets: ``trajlog``, ``cases``, ``generate``, ``replay``, ...
``nwnlib.lowlevel``   the physics timing: VMAS + OMPL RRT* + potential fields
``nwnlib.detect``     detectors and what explains them: ``encoding``, ``model``, ``train``, ...
``nwnlib.experiments``  what the notebooks run: ``config``, ``pipeline``, ``beyond``, ...
``nwnlib.cli``        the ``nwn`` command, on top
====================  ==================================================================

Every module of ``core``, ``data``, ``detect`` and ``experiments`` is also reachable by its short
name, imported on first use so that ``import nwnlib`` stays light:

>>> from nwnlib import env, ltl, trajlog, generate
>>> trajlog.__name__, generate.__name__
('nwnlib.data.trajlog', 'nwnlib.data.generate')
"""

from importlib import import_module

__version__ = "0.1.0"

#: short name -> the layer that holds the module (``from nwnlib import trajlog``).
MODULES: dict[str, str] = {
    "env": "core", "petri": "core", "nwn": "core", "guidance": "core",
    "trajlog": "data", "cases": "data", "generate": "data", "replay": "data",
    "durations": "data", "authors": "data", "mine": "data", "outputs": "data",
    "benchmark_traces": "data", "stream": "data",
    "encoding": "detect", "model": "detect", "train": "detect", "detector_params": "detect",
    "baselines": "detect", "attribution": "detect", "localise": "detect", "oracle": "detect",
    "conditioned": "detect", "state": "detect", "team": "detect", "detectors": "detect",
    "progress": "detect", "families": "detect", "online": "detect", "watch": "detect",
    "delays": "detect",
    "config": "experiments", "pipeline": "experiments", "beyond": "experiments",
    "report": "experiments", "plots": "experiments", "mining": "experiments",
    "parallel": "experiments", "reproduce": "experiments", "runtime": "experiments",
    "notebook": "experiments", "watching": "experiments", "jobs": "experiments",
    "restore": "experiments", "check": "experiments", "stages": "experiments",
}

__all__ = ["MODULES", "__version__", *MODULES]


def __getattr__(name: str):
    layer = MODULES.get(name)
    if layer is None:
        raise AttributeError(f"module 'nwnlib' has no attribute {name!r}")
    module = import_module(f"{__name__}.{layer}.{name}")
    globals()[name] = module
    return module


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(MODULES))
