"""The method as a recipe of cached stage units (docs/architecture.md §2, §6).

``units_front.py`` (render, predict), ``units_loops.py`` (describe, retrieve, joint, verify), ``units_back.py``
(align, repair, graph, fuse) and ``units_eval.py`` hold one function per stage unit: a content key from the
stage's declaration (``stage_keys.py``), then compute-or-reuse through the artifact store; each unit's result
is a typed record (``payloads.py``) read back by its ``read_*`` function. ``run.py`` runs them in order and
``export/`` writes the run directory; ``flows/reconstruct.py`` wraps the same functions as Prefect tasks.
Nothing here imports prefect.
"""
