"""Logs and datasets (paper §III-B/C, docs/design.md §3 and §5).

``trajlog`` (the authors' trajectory log format and the dataset directory), ``cases`` (the
paper's seven cases), ``durations`` (duration tables), ``generate`` (random-policy simulation of
the NWN with exact labels), ``replay`` (checking a log against the nets), ``authors`` (the
authors' published files and their recovered missions), ``mine`` (the mission learner on logs),
``outputs`` (where a file or folder may be written, and writing it atomically),
``benchmark_traces`` (the LTLf-learning benchmark suite's JSON trace files), ``stream`` (the run
streams ``nwn watch`` reads: a log or JSON lines, followed while written).

Layer rule: imports ``nwnlib.ltl`` and ``nwnlib.core``; never torch, vmas or ompl. ``trajlog``,
``cases``, ``durations``, ``authors``, ``outputs`` and ``stream`` do not import the nets, so the detectors can
read logs without loading them.
"""
