"""The ground-truth lab: procedural worlds, walks, a ray-casting renderer and ground truth (docs/synthetic.md).

Modules: ``worlds`` (World, world_from_params), ``loopworld`` and ``floorplan`` (the two world kinds),
``textures``, ``people``, ``trajectories`` and ``tours`` (walks; ``tour_space``, ``tour_motion``), ``raycast``
(Renderer), ``gtcloud``, ``capture_writer``
(synthesize_capture). Names below are imported lazily so that ``import rigor.synthetic`` stays cheap
(open3d loads only when a renderer is needed).
"""
from __future__ import annotations

import importlib

_LAZY = {"World": "worlds", "world_from_params": "worlds", "Renderer": "raycast",
         "synthesize_capture": "capture_writer", "loop_walk": "trajectories", "tum_walk": "trajectories",
         "tour_walk": "tours"}
__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"rigor.synthetic.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'rigor.synthetic' has no attribute {name!r}")
