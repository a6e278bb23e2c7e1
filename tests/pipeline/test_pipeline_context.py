"""RunContext.unit: freed memory goes back to the OS after a whole-sequence unit it computed, not after a
per-block unit (thousands a run) nor after a reused one."""
from __future__ import annotations

import numpy as np

from rigor.config import preset_config
from rigor.io.runlog import RunLog
from rigor.io.store import ArtifactStore, make_key
from rigor.pipeline import context
from rigor.pipeline.context import RunContext


def test_memory_is_released_after_computed_whole_sequence_units_only(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(context, "release_free_memory", lambda: calls.append(1) or True)
    ctx = RunContext(capture=None, cfg=preset_config("fast"), store=ArtifactStore(str(tmp_path / "store")),
                     out_dir=tmp_path, runlog=RunLog(tmp_path, write_interval_s=0), capture_key="c" * 64)

    def compute():
        return {"x": np.zeros(3, np.float32)}, {"n": 3}, None

    def key(i: int) -> str:
        return make_key("t", "1", {"i": i}, None, [])

    ctx.unit("retrieve", "retrieve", "retrieve", key(0), compute)
    assert len(calls) == 1
    ctx.unit("retrieve", "retrieve", "retrieve", key(0), compute)  # reused: nothing was allocated
    ctx.unit("predict/block-0000", "predict", "predict", key(1), compute)
    assert len(calls) == 1
    ctx.unit("graph", "graph", "graph", key(2), compute)
    assert len(calls) == 2
