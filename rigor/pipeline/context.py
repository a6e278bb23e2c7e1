"""Everything a stage unit needs: capture, effective config, artifact store, run log, lazily made backends."""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path
from typing import Callable

from rigor.config import RigorConfig
from rigor.core.memory import release_free_memory
from rigor.io.capture import Capture
from rigor.io.runlog import RunLog
from rigor.io.store import ArtifactRef, ArtifactStore
from rigor.pipeline.schedule import BATCH_STAGES

log = logging.getLogger(__name__)


def mask_projection(cfg: RigorConfig) -> Callable:
    """The render stage's equirect-mask projection under ``cfg.render``, handed to the masker backends
    (which never import the method)."""
    from rigor.method.render import equirect_mask_to_views

    return partial(equirect_mask_to_views, cfg=cfg.render)


@dataclass
class RunContext:
    """State shared by the units of one run. Backends are built on first use (and built early by
    :meth:`check_backends` so that missing weights fail before any work)."""

    capture: Capture
    cfg: RigorConfig
    store: ArtifactStore
    out_dir: Path
    runlog: RunLog
    capture_key: str
    progress: Callable[[str, int, int], None] | None = None
    # One predictor call at a time: a GPU serialises them anyway, and ray casting shares one scene.
    predict_lock: threading.Lock = field(default_factory=threading.Lock)

    @cached_property
    def predictor(self):
        """The run's predictor backend (``cfg.predictor``)."""
        from rigor.backends.registry import make_predictor

        return make_predictor(self.cfg, self.capture)

    @cached_property
    def descriptor(self):
        """The run's descriptor backend (``cfg.descriptor``)."""
        from rigor.backends.registry import make_descriptor

        return make_descriptor(self.cfg.descriptor)

    @cached_property
    def masker(self):
        """The run's masker backend (``cfg.masker``), projecting static masks like the render stage."""
        from rigor.backends.registry import make_masker

        return make_masker(self.cfg.masker, mask_projection(self.cfg))

    def check_backends(self) -> None:
        """Construct every backend the run needs now (fail fast on missing weights)."""
        _ = self.masker, self.predictor
        if self.cfg.retrieval.mode != "none":
            _ = self.descriptor

    def unit(self, name: str, stage: str, kind: str, key: str,
             compute: Callable[[], tuple[dict, dict, dict]]) -> ArtifactRef:
        """Compute-or-reuse one unit through the store and record it in run.json."""
        self.runlog.start_unit(name, key, kind)
        t0 = time.perf_counter()
        try:
            ref, executed = self.store.compute_or_reuse(kind, key, compute)
        except Exception:
            self.runlog.finish_unit(name, "failed", time.perf_counter() - t0)
            raise
        self.runlog.finish_unit(name, "executed" if executed else "reused", time.perf_counter() - t0)
        if executed and stage not in BATCH_STAGES:  # a whole-sequence unit's working set, freed: back to the OS
            release_free_memory()
        return ref
