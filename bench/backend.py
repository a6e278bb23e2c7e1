"""Benchmark: the back end per panorama (issue "The RIGOR method", Speed and memory; issue 13 part 4).

The back end is everything except the predictor, rendering and file I/O: align, repair, describe (classical
descriptor) + retrieve, verify (the joint prediction excluded), pose graph, fusion. It runs the real stage
functions on simulated predictions of a synthetic loop capture at 504x336 per view (views rendered and
predicted once, before timing). Target: <= 50 ms per panorama on 2 cores, fusion I/O excluded; issue 13 part 4:
<= 20 ms on one thread.

Usage: ``python bench/backend.py [--panoramas 120] [--work DIR] [--repeat 1] [--cv-threads N] [--profile]
[--json FILE] [--quality]``. ``--quality`` adds ATE and CD against the capture's ground truth
(``bench/backend_quality.py``, untimed).
``--cv-threads 1`` makes OpenCV (the descriptor's resize) single-threaded, as ``OPENBLAS_NUM_THREADS=1`` does
for OpenBLAS: the single-thread CPU numbers (its default pool of one thread per core burns ~50 % more CPU
on the resize for a little less wall time). ``--profile`` prints the cProfile top functions of the (last)
timed run. ``DIR`` keeps the
synthetic capture and the block predictions between runs (default /tmp/rigor-bench-backend). Prints date,
machine, load and, per stage, wall and process-CPU ms per panorama (CPU time is the fairer number on a shared
machine; ``*_io`` rows are excluded from the total, ``fusion_cleanup`` is compute). Run it also with
``OPENBLAS_NUM_THREADS=1``: OpenBLAS's threads make the (M, 3) x (3, 3) products of align/verify several
times slower (and burn CPU spinning) when the cores are oversubscribed.

Every stage's outputs are hashed (:class:`Digests`: sha256 over the exact bytes of every array and float, in
order; printed, and written with the timings by ``--json``), so two versions of the code can be compared for
bit-identical outputs: ``bench/backend_compare.py`` runs this script against a frozen copy of the code.
"""
from __future__ import annotations

import argparse
import cProfile
import datetime
import hashlib
import json
import os
import platform
import pstats
import struct
import tempfile
import time
from dataclasses import fields, is_dataclass
from pathlib import Path

import cv2
import numpy as np

from rigor.backends.classical import ClassicalDescriptor
from rigor.config import load_config
from rigor.core.prediction import ViewInput
from rigor.io.images import read_equirect
from rigor.io.readers import open_capture
from rigor.method.align import align_blocks
from rigor.method.blocks import make_blocks
from rigor.method.fuse.fusion import StreamingFusion, owned_local, owner_points
from rigor.method.graph import LoopEdge, optimize_pose_graph
from rigor.method.loops.jobs import loop_jobs
from rigor.method.loops.retrieval import cyclic_candidates
from rigor.method.loops.verify import verify_loop
from rigor.method.render import equirect_to_views
from rigor.method.repair.rig_fit import repair_block
from rigor.pipeline.arrays import prediction_from_arrays, prediction_to_arrays
from rigor.synthetic.capture_writer import synthesize_capture
from rigor.synthetic.simulator import SimulatedPredictor

W, H = 504, 336


def bench_config():
    """The paper config at 504x336 per view (render and predicted maps), simulated predictor."""
    return load_config("paper", overrides={"render.width_px": W, "render.height_px": H,
                                           "predictor.simulated.process_width_px": W,
                                           "predictor.simulated.process_height_px": H})


def prepare(work: Path, n_panoramas: int, cfg):
    """Capture (synthesised once), rendered views, block and joint predictions: the untimed inputs."""
    cap_dir = work / f"loop-{n_panoramas}"
    if not (cap_dir / "capture.json").exists():
        synthesize_capture(cap_dir, world="loop", n_panoramas=n_panoramas, size=(256, 128), seed=0)
    capture = open_capture(cap_dir)
    views = np.stack([equirect_to_views(read_equirect(capture.path_of(p)), cfg.render) for p in capture.panoramas])
    sim = SimulatedPredictor(cfg.predictor.simulated, capture, cfg.render)

    def predict(ids):
        return sim.predict([ViewInput(views[g // 4, g % 4], g // 4, g % 4, capture.panoramas[g // 4].timestamp_s)
                            for g in ids])

    blocks = make_blocks(4 * capture.n_panoramas, cfg.blocks.size_views, cfg.blocks.overlap_views)
    sim_key = hashlib.sha256(json.dumps(cfg.predictor.simulated.model_dump(mode="json"), sort_keys=True).encode())
    cache = work / f"predictions-{n_panoramas}-{W}x{H}-{sim_key.hexdigest()[:10]}"  # new simulator -> new cache
    cache.mkdir(exist_ok=True)
    preds = []
    for b in blocks:
        f = cache / f"block-{b.index:04d}.npz"
        if not f.exists():
            arrays, _ = prediction_to_arrays(predict(list(b.view_ids)))
            np.savez(f, **arrays)
        with np.load(f) as z:
            preds.append(prediction_from_arrays(dict(z), {}))
    return capture, views, blocks, preds, predict


class Timer:
    """Wall and process CPU seconds per stage (CPU time is the fairer number on an oversubscribed machine)."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    def __call__(self, name, fn, *a, **kw):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(*a, **kw)
        self.s[name] = self.s.get(name, 0.0) + time.perf_counter() - t0
        self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
        return out


class Digests:
    """sha256 per stage over the exact bytes of its outputs: arrays (dtype, shape, bytes), floats as IEEE
    doubles, dataclasses field by field, in the order fed (so equal digests = bit-identical outputs)."""

    def __init__(self):
        self.h: dict[str, "hashlib._Hash"] = {}

    def __call__(self, stage: str, obj):
        self._feed(self.h.setdefault(stage, hashlib.sha256()), obj)
        return obj

    def _feed(self, h, obj) -> None:
        if isinstance(obj, np.ndarray):
            h.update(f"{obj.dtype.str}{obj.shape}".encode())
            h.update(np.ascontiguousarray(obj).tobytes())
        elif isinstance(obj, (float, np.floating)):
            h.update(struct.pack("<d", float(obj)))
        elif isinstance(obj, (bool, int, str, type(None), np.integer, np.bool_)):
            h.update(repr(obj).encode())
        elif isinstance(obj, dict):
            for k in sorted(obj):
                h.update(repr(k).encode())
                self._feed(h, obj[k])
        elif isinstance(obj, (list, tuple, range)):
            h.update(f"[{len(obj)}".encode())
            for x in obj:
                self._feed(h, x)
        elif is_dataclass(obj):
            for f in fields(obj):
                self._feed(h, getattr(obj, f.name))
        elif all(hasattr(obj, a) for a in ("s", "R", "t")):  # Sim3
            self._feed(h, [float(obj.s), np.asarray(obj.R), np.asarray(obj.t)])
        else:
            raise TypeError(f"cannot digest {type(obj)}")

    def hex(self) -> dict[str, str]:
        return {k: v.hexdigest()[:16] for k, v in self.h.items()}


def run_back_end(cfg, views, blocks, preds, predict, tm: Timer, dg: Digests | None = None) -> dict:
    """Every back-end stage once, timed per stage into ``tm`` (joint predictions are made but not timed);
    with ``dg``, every stage's outputs are digested (outside the timed calls)."""
    dg = dg or (lambda stage, obj: obj)
    seq = [dg("align", tm("align", lambda k: align_blocks(preds[k - 1], blocks[k - 1], preds[k], blocks[k],
                                                           cfg.align), k)).S for k in range(1, len(blocks))]
    reps = [dg("repair", tm("repair", repair_block, p, list(b.view_ids), cfg.repair)) for b, p in zip(blocks, preds)]
    desc_fn = ClassicalDescriptor(cfg.descriptor.classical).describe
    desc = tm("describe", lambda: desc_fn(views.reshape((-1,) + views.shape[2:])).reshape(len(views), 4, -1))
    dg("describe", desc)
    cands = dg("retrieve", tm("retrieve", cyclic_candidates, desc, cfg.retrieval))
    jobs = dg("retrieve", tm("retrieve", loop_jobs, cands, blocks, cfg.verify))
    loops = []
    for j in jobs:
        joint = predict(j.view_ids)  # the predictor: not timed
        v = dg("verify", tm("verify", verify_loop, j, joint, preds[j.block_a.index], preds[j.block_b.index], cfg))
        if v.accepted and v.Z is not None:
            loops.append(LoopEdge(v.block_a, v.block_b, v.Z, 1.0, {}))
    G = dg("graph", tm("graph", optimize_pose_graph, seq, loops, cfg.graph).G)
    with tempfile.TemporaryDirectory() as tmp:
        fusion = StreamingFusion(tmp)
        for b, p, r in zip(blocks, preds, reps):
            pts, cols = dg("fusion", tm("fusion", owner_points, p.depth, p.conf, p.K, r.T_block_cam, p.images,
                                        owned_local(b), G[b.index], b.index, cfg.fusion))
            tm("fusion_stream_io", fusion.add, pts, cols)
        pts, _, stats = dg("fusion_cleanup", tm("fusion_cleanup", fusion.finalize, cfg.fusion))
    return {"candidates": len(cands), "jobs": len(jobs), "accepted": len(loops), "points": stats.n_kept,
            "outputs": (reps, G, pts)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--panoramas", type=int, default=120)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "rigor-bench-backend")
    ap.add_argument("--repeat", type=int, default=1, help="timed repetitions (the best is reported)")
    ap.add_argument("--cv-threads", type=int, default=None, help="cv2.setNumThreads (default: OpenCV's)")
    ap.add_argument("--profile", action="store_true", help="print the cProfile top functions")
    ap.add_argument("--json", type=Path, default=None, help="also write timings, load and digests to this file")
    ap.add_argument("--quality", action="store_true", help="also ATE and CD against the ground truth (untimed)")
    args = ap.parse_args()
    if args.cv_threads is not None:
        cv2.setNumThreads(args.cv_threads)
    cfg = bench_config()
    t0 = time.perf_counter()
    capture, views, blocks, preds, predict = prepare(args.work, args.panoramas, cfg)
    print(f"{datetime.datetime.now().isoformat(timespec='seconds')} | {platform.node()} {platform.machine()} "
          f"{platform.processor() or ''} | {os.cpu_count()} cpus, load {os.getloadavg()[0]:.2f} | "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"cv2 threads {cv2.getNumThreads()}")
    print(f"{capture.n_panoramas} panoramas, {len(blocks)} blocks, views {W}x{H}; inputs prepared in "
          f"{time.perf_counter() - t0:.0f} s (untimed)")
    best = cpu = None
    prof = cProfile.Profile() if args.profile else None
    load0 = os.getloadavg()[0]
    for _ in range(args.repeat):
        tm, dg = Timer(), Digests()
        if prof is not None:
            prof.enable()
        info = run_back_end(cfg, views, blocks, preds, predict, tm, dg)
        if prof is not None:
            prof.disable()
        best = tm.s if best is None else {k: min(best[k], tm.s[k]) for k in best}
        cpu = tm.cpu if cpu is None else {k: min(cpu[k], tm.cpu[k]) for k in cpu}
    P = capture.n_panoramas
    outputs = info.pop("outputs")
    if args.quality:
        from backend_quality import quality  # bench/, beside this script
        info.update(quality(capture, blocks, *outputs))
        print("quality: " + ", ".join(f"{k} {info[k]:.4f}" for k in ("ate_m", "ate_sim3_m", "cd_m", "f25")))
    print(f"loops: {info['candidates']} candidates, {info['jobs']} verified, {info['accepted']} accepted; "
          f"{info['points']} fused points; load after {os.getloadavg()[0]:.2f}")
    print(f"  {'stage':20s} {'wall ms/pano':>12s} {'cpu ms/pano':>12s}   wall s total")
    for k in best:
        print(f"  {k:20s} {1e3 * best[k] / P:12.2f} {1e3 * cpu[k] / P:12.2f}   {best[k]:.2f}")
    compute = [k for k in best if not k.endswith("_io")]
    wall, cpu_t = (sum(d[k] for k in compute) for d in (best, cpu))
    print(f"  {'TOTAL (compute)':20s} {1e3 * wall / P:12.2f} {1e3 * cpu_t / P:12.2f}   "
          f"(target <= 20 ms/panorama on one thread; *_io rows excluded)")
    print("  digests: " + " ".join(f"{k}={v}" for k, v in dg.hex().items()))
    if args.json is not None:
        args.json.write_text(json.dumps({"panoramas": P, "load_before": load0, "load_after": os.getloadavg()[0],
                                         "wall_s": best, "cpu_s": cpu, "info": info, "digests": dg.hex()}))
    if prof is not None:  # includes the untimed joint predictions of verify (rigor/synthetic/*)
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
