"""The environment and the nets (paper §III-A/B, docs/design.md §2 and §4).

``env`` (places, labels, moves with durations, capacities, the team; YAML files), ``petri``
(place/transition nets as immutable data, firing as a pure function, PNML), ``nwn`` (robot nets,
the specification net, the system net and its Global Enabling Function, the random policy),
``guidance`` (the co-reachable product states that keep the policy out of dead ends).

Layer rule: imports ``nwnlib.ltl`` only; never torch, vmas or ompl.
"""
