"""Low-level simulation: VMAS + OMPL RRT* + potential fields (paper §III-C, docs/design.md §8).

``planner`` (OMPL RRT* paths), ``world`` (the VMAS scenario and the potential-field controller),
``simulate`` (executing high-level steps with the barrier, duration tables), ``render`` (GIF
animations), ``params`` (the parameters, importable without torch). The simulators are imported
only when used: ``import nwnlib.lowlevel`` stays light.

Layer rule: imports ``nwnlib.ltl``, ``nwnlib.core`` and ``nwnlib.data`` (the environment, logs and
duration tables); vmas and ompl live in this layer only.

>>> from nwnlib.lowlevel import SimulationParams, PROFILES
>>> SimulationParams().max_speed, sorted(PROFILES)
(0.1, ['fast', 'nominal', 'slow'])
"""

from .params import PROFILES, SimulationParams, profile

__all__ = ["PROFILES", "SimulationParams", "Simulator", "SimulationFailure", "duration_table",
           "profile", "render_gif"]


def __getattr__(name: str):
    if name in ("Simulator", "SimulationFailure", "duration_table"):
        from . import simulate

        return getattr(simulate, name)
    if name == "render_gif":
        from .render import render_gif

        return render_gif
    raise AttributeError(f"module 'nwnlib.lowlevel' has no attribute {name!r}")
