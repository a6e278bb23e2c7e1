"""Stitch stage, regions path (``stitch.levelling_remap`` "regions", the default): the folded path
(``rigor.method.stitch_folded``: one remap per camera straight into the levelled equirect, maps from a coarse
grid) computed only where each camera is needed.

Each fisheye covers only about half of the sphere, and outside the overlap band one camera alone gives the
pixel. So the coarse grid's cells (the ``s x s`` pixels between four coarse samples) are classified per frame
and camera, from the coarse map alone:

- *full*: all four corners trusted and every bilinear tap of every pixel of the cell on a fisheye pixel of
  weight > 0 (inside the field, off the device mask);
- *none*: no corner trusted (the upsampled trust is 0), or every tap on a pixel of weight 0;
- otherwise *partial*.

The test for the taps: a pixel's map value is a bilinear (convex) combination of the cell's four corner
values, so it lies within ``d`` (the diagonal of the corners' bounding box in the fisheye) of every corner,
and its taps within ``d + sqrt(2)``. Two distance images per camera, built once per calibration
(:func:`build_regions`), give each fisheye pixel's distance to the nearest weight-0 pixel (``clear``) and to
the nearest weight > 0 pixel (``absent``), read at the corners' nearest pixels (0 outside the image): full
needs ``clear >= d + MARGIN_PX`` at some corner, none ``absent >= d + MARGIN_PX`` (``MARGIN_PX`` covers the
taps, the nearest-pixel lookup and the maps' 1/32 px fixed point).

Cells where one camera is full and the other none are a plain 3-channel remap of that camera (there the
folded blend returns that camera's pixel); cells where both are none are black; the rest (the overlap band,
the device masks' and the fields' edges) are stitched as the folded path does (image + weight channel,
trust, ``cv2.blendLinear``; the trust only upsampled over cell columns with a corner not at 1, the fields'
rims). Cells are grouped into bands of ``BAND_ROWS`` cell rows and, per band, runs of columns of one class; a
band's column takes a class only when all its cells have it, else it is blended, and a copied or black run of
at most ``MERGE_GAP_CELLS`` columns between two blended runs is blended too (the same pixels: there the other
camera's weights are 0; at the full Hilti size it saves about 100 of 280 runs per frame, each five or six
OpenCV calls, for 1.2 % more blended pixels).
The output equals the folded path's up to rounding (at most 1 / 255: the sub-block upsampling, and both blend
weights divided by their common scale).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rigor.config.capture_in import StitchConfig
from rigor.core.rig import RigCalibration
from rigor.method.stitch_folded import FoldedStitch, build_folded, coarse_maps

BAND_ROWS = 6  # coarse cell rows per band (48 px at the full Hilti size; 4 and 8 measured slower)
MARGIN_PX = 3.0  # taps (sqrt 2) + nearest-pixel lookup (at most sqrt 2) + fixed point (1/32)
MERGE_GAP_CELLS = 4  # a copied or black run this short between two blended runs is blended (fewer calls)
COPY0, COPY1, BLACK, BLEND = 0, 1, 2, 3


@dataclass(frozen=True)
class RegionStitch:
    """Per calibration: the folded path's tables ``fs`` and per camera (h, w, 2) float32 distance images
    (px): channel 0 ``clear`` (to the nearest pixel of weight 0, the image's outside included), channel 1
    ``absent`` (to the nearest pixel of weight > 0)."""

    fs: FoldedStitch
    dists: tuple[np.ndarray, np.ndarray]

    @property
    def size(self) -> tuple[int, int]:
        return self.fs.size


def _distance(src: np.ndarray, outside: int) -> np.ndarray:
    """Exact L2 distance (px) of every pixel to the nearest zero pixel of ``src`` (h, w) uint8, with the
    image's outside counted as ``outside`` (0: zero pixels, 1: not)."""
    padded = cv2.copyMakeBorder(src, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=outside)
    return np.ascontiguousarray(cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1])


def build_regions(calib: RigCalibration, cfg: StitchConfig, masks: tuple = (None, None)) -> RegionStitch:
    """The per-calibration part of the regions path; ``masks`` (h, w) uint8, 255 = not image, or None."""
    fs = build_folded(calib, cfg, masks)
    dists = tuple(cv2.merge([_distance((q > 0).astype(np.uint8), 0), _distance((q == 0).astype(np.uint8), 1)])
                  for q in fs.q)
    return RegionStitch(fs, dists)


def _lookups(dists: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``dists`` (h, w, 2) float32 at the nearest pixel of the coarse map ``uv`` (..., 2) float32: (..., 2)
    (clear, absent), 0 outside the image (no claim made there; an untrusted sample is at -10, outside)."""
    return cv2.remap(dists, uv, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


_K2 = np.ones((2, 2), np.uint8)


def _cell_min4(a: np.ndarray) -> np.ndarray:
    """Per cell (h - 1, w - 1): the least of its four corners of ``a`` (h, w) (a 2x2 erosion, cropped)."""
    return cv2.erode(a, _K2, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[:-1, :-1]


def _cell_max4(a: np.ndarray) -> np.ndarray:
    """Per cell (h - 1, w - 1): the greatest of its four corners of ``a`` (h, w) (a 2x2 dilation, cropped)."""
    return cv2.dilate(a, _K2, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)[:-1, :-1]


def classify_cells(rs: RegionStitch, coarse) -> np.ndarray:
    """Per coarse cell (hc+1, wc+1) int8: COPY0, COPY1, BLACK or BLEND (module docstring), from
    :func:`rigor.method.stitch_folded.coarse_maps`' output ``coarse``."""
    full, none = [], []
    for (uv, trust), dists in zip(coarse, rs.dists):
        t = (trust > 0).astype(np.uint8)
        all4, any4 = _cell_min4(t) > 0, _cell_max4(t) > 0
        span = _cell_max4(uv) - _cell_min4(uv)  # (du, dv) per cell: its corners' bounding box
        d = cv2.magnitude(span[..., 0], span[..., 1]) + np.float32(MARGIN_PX)
        ca = _cell_max4(_lookups(dists, uv))
        c, a = ca[..., 0], ca[..., 1]
        full.append(all4 & (c >= d))
        none.append(~any4 | (all4 & (a >= d)))
    cls = np.full(full[0].shape, BLEND, np.int8)
    cls[full[0] & none[1]] = COPY0
    cls[none[0] & full[1]] = COPY1
    cls[none[0] & none[1]] = BLACK
    return cls


def _edges(n_cells: int, step: int, size: int) -> np.ndarray:
    """Pixel index where each cell starts (n_cells + 1,): cell k holds the pixels x with
    floor((x + 0.5) / step + 0.5) = k (the bilinear upsampling's pair of samples k, k + 1)."""
    k = np.arange(n_cells + 1)
    return np.clip(np.ceil((k - 0.5) * step - 0.5), 0, size).astype(int)


def _runs(mask_or_cls: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal values of a 1-D array: (value, start, stop)."""
    cuts = (np.flatnonzero(mask_or_cls[1:] != mask_or_cls[:-1]) + 1).tolist()
    values = mask_or_cls.tolist()
    return [(int(values[a]), a, b) for a, b in zip([0] + cuts, cuts + [len(values)])]


def band_columns(cls: np.ndarray, i0: int) -> np.ndarray:
    """The class of each cell column of the band of cell rows i0 .. i0 + BAND_ROWS: BLEND where its cells
    disagree, and over a copied or black run of at most MERGE_GAP_CELLS columns between two blended runs
    (there the blend gives the same pixels: the other camera's weights are 0, both in a black cell)."""
    band = cls[i0:i0 + BAND_ROWS]
    col = np.where((band == band[0]).all(axis=0), band[0], BLEND)
    runs = _runs(col)
    for (before, _, _), (kind, a, b), (after, _, _) in zip(runs, runs[1:], runs[2:]):
        if kind != BLEND and before == BLEND and after == BLEND and b - a <= MERGE_GAP_CELLS:
            col[a:b] = BLEND
    return col


def _sub_upsample(a: np.ndarray, step: int, I0: int, I1: int, J0: int, J1: int, rows: slice, cols: slice):
    """The folded path's upsampled ``a`` (coarse, padded) over pixel rows ``rows`` x cols ``cols`` (slices),
    computed from the coarse samples I0..I1, J0..J1 only (the same bilinear weights as the whole resize)."""
    sub = a[I0:I1 + 1, J0:J1 + 1]
    big = cv2.resize(sub, (sub.shape[1] * step, sub.shape[0] * step), interpolation=cv2.INTER_LINEAR)
    y0, x0 = step - I0 * step, step - J0 * step
    return big[rows.start + y0:rows.stop + y0, cols.start + x0:cols.stop + x0]


class _Band:
    """One band of cell rows I0..I1 (pixel rows ``rows``) of one frame: each camera's fixed-point maps over
    the columns it is needed in, then the runs of cells written into ``out``."""

    def __init__(self, rs: RegionStitch, coarse, trust, edges, I0: int, I1: int, bufs):
        self.rs, self.coarse, self.edges, self.I0, self.I1 = rs, coarse, edges, I0, I1
        self.rows = slice(edges[0][I0], edges[0][I1])
        n = self.rows.stop - self.rows.start
        self.maps = [(m1[:n], m2[:n]) for m1, m2 in bufs]
        self.trust = trust
        corner = [(t[I0:I1 + 1] != 1).any(axis=0) for t in trust]  # per corner column: a trust not 1
        self.off = [c[:-1] | c[1:] for c in corner]  # per cell column (its corner columns j, j + 1)

    def cols(self, J0: int, J1: int) -> slice:
        return slice(self.edges[1][J0], self.edges[1][J1])

    def fill_maps(self, k: int, need: np.ndarray) -> None:
        """Camera k's maps over the runs of cell columns where ``need`` (wc+1,) bool."""
        step, (m1, m2) = self.rs.fs.step, self.maps[k]
        for on, J0, J1 in _runs(need):
            cols = self.cols(J0, J1)
            if on and cols.stop > cols.start:
                uv = _sub_upsample(self.coarse[k][0], step, self.I0, self.I1, J0, J1, self.rows, cols)
                cv2.convertMaps(uv, None, cv2.CV_16SC2, dstmap1=m1[:, cols], dstmap2=m2[:, cols])

    def remap(self, k: int, src: np.ndarray, cols: slice, dst=None) -> np.ndarray:
        m1, m2 = self.maps[k]
        return cv2.remap(src, m1[:, cols], m2[:, cols], cv2.INTER_LINEAR, dst=dst, borderMode=cv2.BORDER_CONSTANT)

    def weight(self, k: int, r: np.ndarray, J0: int, J1: int, cols: slice) -> np.ndarray:
        """Camera k's blend weight over a run: its remapped weight channel times the upsampled trust, both
        cameras' weights over the folded path's common scale c (the blend is scale-free). The trust is
        upsampled only over the cell columns with a corner not at 1 (the fields' rims; elsewhere it is 1)."""
        w = r[..., 3].astype(np.float32)
        off = self.off[k][J0:J1]
        if off.any():
            x0 = cols.start
            for on, a, b in _runs(off):
                if on:
                    c = self.cols(J0 + a, J0 + b)
                    t = _sub_upsample(self.trust[k], self.rs.fs.step, self.I0, self.I1, J0 + a, J0 + b, self.rows, c)
                    w[:, c.start - x0:c.stop - x0] *= t
        return w


def stitch_regions(rs: RegionStitch, img0: np.ndarray, img1: np.ndarray, R_S_P: np.ndarray,
                   out: np.ndarray | None = None) -> np.ndarray:
    """The levelled equirect (H, W, 3) uint8 in frame P from raw cam0 / cam1 images (h, w, 3) uint8, for
    ``R_S_P`` (3, 3) (P -> S), as :func:`rigor.method.stitch_folded.stitch_levelled` but only where each camera
    is needed; written into ``out`` (H, W, 3) uint8 contiguous when given."""
    fs = rs.fs
    W, H = fs.size
    out = np.empty((H, W, 3), np.uint8) if out is None else out
    coarse = coarse_maps(fs, R_S_P)
    cls = classify_cells(rs, coarse)
    edges = (_edges(cls.shape[0], fs.step, H), _edges(cls.shape[1], fs.step, W))
    n = BAND_ROWS * fs.step + fs.step
    bufs = [(np.empty((n, W, 2), np.int16), np.empty((n, W), np.uint16)) for _ in (0, 1)]
    trust = [t / np.float32(fs.c[0]) for _, t in coarse]  # both cameras' trust x c over one common scale
    imgs, src4 = (img0, img1), [None, None]
    for I0 in range(0, cls.shape[0], BAND_ROWS):
        band = _Band(rs, coarse, trust, edges, I0, min(I0 + BAND_ROWS, cls.shape[0]), bufs)
        col = band_columns(cls, I0)
        for k, copy in ((0, COPY0), (1, COPY1)):
            band.fill_maps(k, (col == copy) | (col == BLEND))
        for kind, J0, J1 in _runs(col):
            cols = band.cols(J0, J1)
            dst = out[band.rows, cols]
            if dst.size == 0:
                continue
            if kind == BLACK:
                dst[:] = 0
            elif kind in (COPY0, COPY1):
                band.remap(kind, imgs[kind], cols, dst=dst)
            else:
                for k in (0, 1):
                    if src4[k] is None:
                        src4[k] = cv2.insertChannel(fs.q[k], cv2.cvtColor(imgs[k], cv2.COLOR_BGR2BGRA), 3)
                r0, r1 = band.remap(0, src4[0], cols), band.remap(1, src4[1], cols)
                w0, w1 = band.weight(0, r0, J0, J1, cols), band.weight(1, r1, J0, J1, cols)
                cv2.cvtColor(cv2.blendLinear(r0, r1, w0, w1), cv2.COLOR_BGRA2BGR, dst=dst)
    return out
