"""Detectors and what explains them (paper §III-D/E, §IV; docs/design.md §6 and §7).

``encoding`` (one token per action), ``model`` (the Transformer), ``detector_params`` (its
configurations), ``train`` (fitting, early stopping, evaluation, checkpoints), ``baselines``
(the exact monitor and a bag of transitions), ``attribution`` and ``localise`` (which step
a flag comes from), ``oracle`` (the likelihood-ratio reference of the generator's timing),
``conditioned`` (a detector conditioned on the mission), ``state`` and ``team`` (the team detector:
step tokens of the team's state and timing, a GRU), ``families`` (the registry of detector
families: what each plugs into ``train``'s one recipe, ``prepare`` / ``run``), ``detectors``
(every family behind one interface), ``progress`` (a fit's epochs as lines or a bar),
``online`` (``nwn watch``'s detectors: alarms while a run happens, at the earliest step, with a
witness), ``watch`` (its engine: a stream's events in, alarm lines out) and
``delays`` (online detection's ground truth, the earliest detectable step, and its delays).

Layer rule: imports ``nwnlib.ltl``, ``nwnlib.core.env`` and the log side of ``nwnlib.data``
(``trajlog``, ``cases``, ``durations``, ``authors``, ``stream``; ``mine``'s start labels); the
detectors work on logs, never on nets or the simulators (not ``core.nwn``, ``core.petri``,
``data.generate``, ``data.replay`` or ``nwnlib.lowlevel``). torch lives in this layer.
"""
