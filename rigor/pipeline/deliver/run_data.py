"""Read what the exporters need from a finished run directory: its capture and config (``run.json``), the
view poses (``camera_poses.txt``), the fused cloud, and the rendered view images (from the run's artifact store,
re-rendered from the capture when the store is gone)."""
from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.config import RigorConfig
from rigor.errors import RigorError
from rigor.geometry.views import N_VIEWS
from rigor.io.capture import Capture
from rigor.io.images import read_equirect
from rigor.io.ply import read_ply
from rigor.io.readers import open_capture
from rigor.io.store import ArtifactStore
from rigor.method.render import equirect_to_views, view_intrinsics

log = logging.getLogger(__name__)


class ExportError(RigorError):
    """A run directory cannot be exported as asked (missing files, bad name, too little coverage)."""


@dataclass(frozen=True)
class RunData:
    """A finished run: ``T_world_view`` (4P, 4, 4) float64 camera-to-world (OpenCV axes, world = the run's
    frame), ``times_s`` (4P,), ``K`` (3, 3) of every rendered view at ``size`` (w, h) px, the cloud
    ``points`` (M, 3) float64 and ``colors`` (M, 3) uint8, and the run's ``capture`` and ``config``."""

    run_dir: Path
    capture: Capture
    config: RigorConfig
    T_world_view: np.ndarray
    times_s: np.ndarray
    K: np.ndarray
    size: tuple[int, int]
    points: np.ndarray
    colors: np.ndarray
    store_url: str | None

    @property
    def n_panoramas(self) -> int:
        return len(self.T_world_view) // N_VIEWS

    @staticmethod
    def view_name(g: int) -> str:
        """File name of global view ``g`` (views.csv's ``name`` + ``.png``)."""
        p, v = divmod(g, N_VIEWS)
        return f"{p:06d}_v{v:02d}.png"


def _need(path: Path, what: str) -> Path:
    if not path.is_file():
        raise ExportError(f"{path}: {what} not found; is this a finished run directory (rigor run ... --out)?")
    return path


def load_run(run_dir: str | Path) -> RunData:
    """Read a run directory written by ``rigor run`` (raises :class:`ExportError` when parts are missing)."""
    run_dir = Path(run_dir)
    doc = json.loads(_need(run_dir / "run.json", "run.json").read_text())
    rec = run_dir / "reconstruction"
    T_views = np.loadtxt(_need(rec / "camera_poses.txt", "camera_poses.txt"), ndmin=2).reshape(-1, 4, 4)
    pts, cols = read_ply(_need(rec / "reconstruction.ply", "reconstruction.ply"))
    try:
        capture = open_capture(Path(doc["capture"]))
    except RigorError as exc:
        raise ExportError(f"{run_dir}: the run's capture {doc['capture']} cannot be opened ({exc})") from exc
    cfg = RigorConfig.model_validate(doc["config"])
    if len(T_views) != N_VIEWS * capture.n_panoramas:
        raise ExportError(f"{rec / 'camera_poses.txt'}: {len(T_views)} views for {capture.n_panoramas} panoramas; "
                          "the capture changed since the run, rerun it")
    size = (int(cfg.render.width_px), int(cfg.render.height_px))
    colors = np.zeros((len(pts), 3), np.uint8) if cols is None else np.asarray(cols, np.uint8)
    times = np.repeat(capture.timestamps(), N_VIEWS)
    return RunData(run_dir, capture, cfg, T_views, times, view_intrinsics(cfg.render), size,
                   np.asarray(pts, np.float64), colors, doc.get("store"))


def view_images(run: RunData) -> Iterator[tuple[int, np.ndarray, np.ndarray | None]]:
    """Per panorama ``(index, views (4, h, w, 3) uint8, masks (4, h, w) bool or None)`` (mask True = a person
    or the device, not static): the render unit's own artifacts when the store still has them all, else the
    views re-rendered from the capture with the run's render config (then without masks)."""
    store, refs = _render_refs(run)
    if refs:
        for ref in refs:
            arrays, attrs = store.read(ref)
            for j, p in enumerate(attrs["panoramas"]):
                yield int(p), arrays["views"][j], arrays["masks"][j]
        return
    for p, pano in enumerate(run.capture.panoramas):
        yield p, equirect_to_views(read_equirect(run.capture.path_of(pano)), run.config.render), None


def _render_refs(run: RunData) -> tuple[ArtifactStore | None, list]:
    """The store and the render unit's artifact refs in chunk order; no refs when any is missing."""
    if not run.store_url:
        return None, []
    units = json.loads((run.run_dir / "run.json").read_text()).get("units", [])
    renders = sorted((u for u in units if u.get("stage") == "render"), key=lambda u: u["name"])
    try:
        store = ArtifactStore(run.store_url)
        refs = [store.get(u["kind"], u["key"]) for u in renders]
    except (RigorError, OSError) as exc:
        log.warning("render artifacts unreadable (%s): re-rendering the views from the capture", exc)
        return None, []
    if not refs or any(r is None for r in refs):
        log.info("the run's render artifacts are not in %s: re-rendering the views", run.store_url)
        return None, []
    return store, refs
