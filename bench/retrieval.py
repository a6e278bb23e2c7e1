"""Benchmark: blocked cyclic retrieval vs one raw (4P x D) @ (D x 4P) similarity matmul, same sizes, same run.

Usage: ``python bench/retrieval.py [P] [D ...]`` (default P=2000, D=8448 and 256). Prints time, the ratio
(target <= 1.5x) and the peak traced memory (numpy allocations via tracemalloc, the input excluded).

``python bench/retrieval.py --desc FILE.npy [--set key=value ...]``: the cyclic retrieval alone on saved
(P, 4, D) descriptors (e.g. a long walk's), default config plus the overrides: process CPU, wall, the peak
RSS of the process above the loaded descriptors, the candidates and a sha256 of them (compare two versions
of the code with ``PYTHONPATH``); ``--trace`` adds the peak traced memory (tracemalloc slows the NMS loop, so
the times of a traced run are not comparable).
"""
from __future__ import annotations

import sys
import time
import tracemalloc

import numpy as np

from rigor.config.stages import RetrievalConfig
from rigor.method.loops.retrieval import cyclic_candidates


def make_desc(P: int, D: int, seed: int = 0) -> np.ndarray:
    """(P, 4, D) float32 unit rows with some planted revisits (so the candidate path is exercised)."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((P, 4, D), dtype=np.float32)
    for k in range(0, P - 200, 97):
        z[k + 150] = np.roll(z[k], k % 4, axis=0) + 0.3 * rng.standard_normal((4, D), dtype=np.float32)
    return z / np.linalg.norm(z, axis=-1, keepdims=True)


def measure(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, peak


def on_saved(path: str, sets: list[str], trace: bool) -> None:
    import hashlib
    import json
    import resource

    desc = np.load(path)
    cfg = RetrievalConfig(**{k: json.loads(v) for k, v in (x.split("=", 1) for x in sets)})
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    c0, t0 = time.process_time(), time.perf_counter()
    if trace:
        cands, _, peak = measure(lambda: cyclic_candidates(desc, cfg))
    else:
        cands, peak = cyclic_candidates(desc, cfg), None
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    digest = hashlib.sha256(json.dumps([c.to_json() for c in cands]).encode()).hexdigest()[:16]
    print(json.dumps({"desc": path, "panoramas": len(desc), "cpu_s": round(cpu, 2), "wall_s": round(wall, 2),
                      "peak_rss_above_desc_mib": round((rss - rss0) / 1024, 1),
                      "peak_traced_mib": None if peak is None else round(peak / 2**20, 1),
                      "candidates": len(cands), "sha256": digest, "sets": sets}))


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--desc":
        rest = sys.argv[3:]
        return on_saved(sys.argv[2], [x for x in rest if x not in ("--set", "--trace")], "--trace" in rest)
    P = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    dims = [int(d) for d in sys.argv[2:]] or [8448, 256]
    cfg = RetrievalConfig()
    for D in dims:
        desc = make_desc(P, D)
        Z = desc.reshape(-1, D)
        _, t_raw, m_raw = measure(lambda: Z @ Z.T)
        cands, t_cyc, m_cyc = measure(lambda: cyclic_candidates(desc, cfg))
        print(f"P={P} D={D}: raw matmul {t_raw:.2f} s, peak {m_raw / 2**20:.0f} MiB | cyclic_candidates "
              f"{t_cyc:.2f} s, peak {m_cyc / 2**20:.0f} MiB, {len(cands)} candidates | ratio {t_cyc / t_raw:.2f}x "
              f"| input {desc.nbytes / 2**20:.0f} MiB, block_rows={cfg.block_rows}")


if __name__ == "__main__":
    main()
