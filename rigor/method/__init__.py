"""The RIGOR method's pure stages, one place per stage key (docs/architecture.md).

| stage key | module |
|---|---|
| ``render`` | :mod:`rigor.method.render` |
| ``predict`` | (a backend: :mod:`rigor.backends`) over :mod:`rigor.method.blocks` |
| ``align`` | :mod:`rigor.method.align` (+ :mod:`rigor.method.sim3_fit`) |
| ``repair`` | :mod:`rigor.method.repair` |
| ``describe`` | (a backend) |
| ``retrieve`` | :mod:`rigor.method.loops.retrieval` |
| ``joint`` / ``verify`` | :mod:`rigor.method.loops.jobs`, :mod:`rigor.method.loops.verify` |
| ``graph`` | :mod:`rigor.method.graph` |
| ``fuse`` | :mod:`rigor.method.fuse` |

This layer imports only ``rigor.core``, ``rigor.geometry``, ``rigor.config`` and ``rigor.errors``
(``tests/test_layering.py``).
"""
