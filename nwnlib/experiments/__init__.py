"""What the notebooks run (docs/design.md §9): the reproduction pipeline's stages as functions.

``config`` (``params.yaml`` as typed dataclasses), ``pipeline`` (the stages of Table I, the
ablations, the published data), ``parallel`` (independent fits side by side), ``mining`` (the
mission learner's stages), ``beyond`` (experiments past the paper's §V), ``watching`` (online
detection of Table I's test splits), ``report`` (tables and the README's table blocks),
``plots`` (figures), ``reproduce`` (``make reproduce``: ``dvc repro`` with what runs and how far
it is), ``stages`` (the pipeline's stages as DVC sees them: the plan, threads, expected
seconds), ``jobs`` (the stages side by side), ``restore`` (the committed files a stopped run had
removed, put back), ``check`` (``make check``: the claims regenerated and compared).

Layer rule: may import every layer below (``ltl``, ``core``, ``data``, ``lowlevel``,
``detect``); only ``nwnlib.cli`` sits above it.
"""
