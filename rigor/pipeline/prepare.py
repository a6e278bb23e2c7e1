"""Set up a run: open the capture, validate the output directory, open the store and the run log."""
from __future__ import annotations

import json
import logging
import platform
from pathlib import Path

from rigor.config import RigorConfig
from rigor.errors import OutputDirError
from rigor.io.capture import Capture
from rigor.io.readers import VIDEO_SUFFIXES, open_capture
from rigor.io.runlog import RunLog
from rigor.io.store import ArtifactStore
from rigor.io.store_fs import StoreFS
from rigor.io.video import open_video_in_store
from rigor.pipeline.context import RunContext, mask_projection

log = logging.getLogger(__name__)


def versions() -> dict:
    """Python's and the installed key packages' versions, for run.json."""
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("rigor", "numpy", "torch", "opencv-python-headless", "open3d-cpu", "gtsam", "zarr", "pydantic", "prefect"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    return out


def check_out_dir(out_dir: Path, capture_key: str, force: bool) -> None:
    """Refuse an output directory that holds a run of another capture (its results are never overwritten)."""
    run_json = out_dir / "run.json"
    if not run_json.exists() or force:
        return
    try:
        other = json.loads(run_json.read_text()).get("input_digest")
    except (OSError, ValueError):
        raise OutputDirError(f"{run_json} is unreadable; choose another --out or pass --force") from None
    if other and other != capture_key:
        raise OutputDirError(f"{out_dir} holds a run of another capture (digest {other[:12]}, this one "
                             f"{capture_key[:12]}); choose another --out or pass --force")


_PROGRESS_HOOK = None  # the command's progress display (rigor.cli.progress), used when a caller passes none


def set_progress_hook(hook):
    """Make ``hook(stage, i, n)`` the progress of runs prepared without one (e.g. inside the Prefect flow);
    returns the previous hook (None clears it)."""
    global _PROGRESS_HOOK
    previous, _PROGRESS_HOOK = _PROGRESS_HOOK, hook
    return previous


def prepare_run(capture_path: str | Path, out_dir: str | Path, cfg: RigorConfig, store_url: str | None = None,
                force: bool = False, progress=None) -> RunContext:
    """Open the capture, check ``out_dir`` (see :func:`check_out_dir`), build the backends (missing weights
    fail here), open the store (default ``out_dir/artifacts``) and the run log; ``progress(stage, i, n)``
    is called after each unit when given (else the hook of :func:`set_progress_hook`, if any)."""
    out_dir = Path(out_dir)
    store_url = store_url or str((out_dir / "artifacts").resolve())
    capture = open_run_capture(Path(capture_path), out_dir, store_url)
    capture_key = capture.digest()
    check_out_dir(out_dir, capture_key, force)
    backends = make_backends(cfg, capture)  # missing weights fail here, before anything is written
    out_dir.mkdir(parents=True, exist_ok=True)
    store = ArtifactStore(store_url)
    store.fs.check_reachable()  # a missing bucket or bad credentials fail now, not in the first unit
    runlog = RunLog(out_dir / "run.json", capture=str(Path(capture_path).resolve()), input_digest=capture_key,
                    config=cfg.model_dump(mode="json"), versions=versions(), store=store.url)
    ctx = RunContext(capture=capture, cfg=cfg, store=store, out_dir=out_dir, runlog=runlog,
                     capture_key=capture_key, progress=progress or _PROGRESS_HOOK)
    ctx.__dict__.update(backends)  # RunContext's cached backend properties
    return ctx


def open_run_capture(path: Path, out_dir: Path, store_url: str) -> Capture:
    """The run's capture: a video's frames are decoded once, into the run's artifact store (reused by every
    run on that store; ``OUT/artifacts`` when the store is not a local folder), never beside the video."""
    if not (path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES):
        return open_capture(path)
    root = StoreFS(store_url).local_path() or (out_dir / "artifacts").resolve()
    return open_video_in_store(path, root)


def make_backends(cfg: RigorConfig, capture) -> dict:
    """Construct every backend the run needs (a missing checkpoint raises a clear error now)."""
    from rigor.backends.registry import make_descriptor, make_masker, make_predictor

    out = {"masker": make_masker(cfg.masker, mask_projection(cfg)), "predictor": make_predictor(cfg, capture)}
    if cfg.retrieval.mode != "none":
        out["descriptor"] = make_descriptor(cfg.descriptor)
    return out


def record_backends(ctx: RunContext) -> None:
    """Write the backends' identities (kind, weights sha256, ...) into run.json."""
    backends = {"predictor": ctx.predictor.identity, "masker": ctx.masker.identity}
    if ctx.cfg.retrieval.mode != "none":
        backends["descriptor"] = ctx.descriptor.identity
    ctx.runlog.set_backends(backends)
