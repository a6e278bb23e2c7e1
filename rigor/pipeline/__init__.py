"""The method as a recipe of cached stage units (architecture.md §2, §6).

``recipe.py`` holds one function per stage unit (each: a content key, then compute-or-reuse through the
artifact store); ``direct.py`` runs them in order without Prefect; ``flows/reconstruct.py`` wraps the same
functions as Prefect tasks. Nothing here imports prefect.
"""
