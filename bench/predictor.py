"""DA3 predictor latency and peak GPU memory per block (random weights: speed does not depend on them).

On CUDA: for each size (small, base, large, giant, and optionally nested) one 32-view block and one 40-view
joint loop window of 768x512 views, processed at 504 (-> 504x336), under the predictor's autocast
(bf16 on sm >= 8, fp16 below). On CPU it runs only da3-small at a tiny size (4 views, 84x126, fp32) and
says so: CPU numbers are a smoke test, not a benchmark.

    .venv/bin/python bench/predictor.py [--sizes small,base,large,giant] [--repeats 3] [--dtype auto]

Prints a markdown table headed by the device name. Timings include DA3's preprocessing (resize, normalise)
and the device->host copy of the outputs, i.e. what ``DA3Predictor.predict`` costs per call.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rigor.backends import device as dev  # noqa: E402
from rigor.backends.da3 import DA3Predictor, build_network  # noqa: E402
from rigor.config.backends import DA3Config  # noqa: E402
from rigor.core.prediction import ViewInput  # noqa: E402

PRESETS = {"small": "da3-small", "base": "da3-base", "large": "da3-large", "giant": "da3-giant",
           "nested": "da3nested-giant-large"}


def make_views(n: int, h: int, w: int, seed: int = 0) -> list[ViewInput]:
    """n random-texture views (smooth noise, so resizing does real work)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 255, (h // 8 + 1, w // 8 + 1, 3), dtype=np.uint8)
    img = np.kron(base, np.ones((8, 8, 1), np.uint8))[:h, :w]
    return [ViewInput(np.roll(img, 5 * i, axis=1).copy(), i // 4, i % 4, float(i)) for i in range(n)]


def build(model_name: str, device):
    """Random-weight network, initialised directly on the target device when possible (giant: ~20 s on CPU)."""
    import torch

    if device.type == "cuda":
        try:
            with torch.device(device):
                return build_network(model_name)
        except Exception:  # some init paths insist on CPU tensors
            pass
    return build_network(model_name)


def time_block(pred: DA3Predictor, views, repeats: int) -> dict:
    """Median latency over ``repeats`` calls after one warm-up, and the peak GPU memory of those calls."""
    import torch

    cuda = pred.device.type == "cuda"
    out = pred.predict(views)  # warm-up (kernels, allocator)
    if cuda:
        torch.cuda.synchronize(pred.device)
        torch.cuda.reset_peak_memory_stats(pred.device)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = pred.predict(views)
        times.append(time.perf_counter() - t0)
    peak = torch.cuda.max_memory_allocated(pred.device) / 2**20 if cuda else float("nan")
    return {"median_s": statistics.median(times), "min_s": min(times), "peak_mib": peak,
            "processed": "x".join(map(str, out.info["processed_hw"][::-1])), "forward_s": out.info["forward_s"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="small,base,large,giant", help="comma list of " + ",".join(PRESETS))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dtype", default="auto", choices=["auto", "float32", "float16", "bfloat16"])
    ap.add_argument("--device", default="auto")
    args = ap.parse_args(argv)
    import torch

    device = dev.select_device(args.device)
    cuda = device.type == "cuda"
    if cuda:
        sizes, windows, (h, w), res = args.sizes.split(","), (32, 40), (512, 768), 504
    else:
        sizes, windows, (h, w), res = ["small"], (4,), (84, 126), 126
        print("CPU only: running da3-small on 4 views of 126x84 as a smoke test (not a benchmark)\n")
    cfg = DA3Config(process_res=res, device=args.device, dtype=args.dtype)
    print(f"device: {dev.describe_device(device)}, torch {torch.__version__}, autocast "
          f"{dev.dtype_name(dev.select_autocast_dtype(device, args.dtype))}\n")
    print("| model | params (M) | views | input -> processed | median s/block | min s | forward s | peak GPU MiB |")
    print("|---|---|---|---|---|---|---|---|")
    for size in sizes:
        name = PRESETS[size]
        net = build(name, device)
        pred = DA3Predictor.from_network(cfg, net, name)
        params = sum(p.numel() for p in net.parameters()) / 1e6
        for n in windows:
            r = time_block(pred, make_views(n, h, w), args.repeats)
            print(f"| {name} | {params:.1f} | {n} | {w}x{h} -> {r['processed']} | {r['median_s']:.3f} | "
                  f"{r['min_s']:.3f} | {r['forward_s']:.3f} | {r['peak_mib']:.0f} |", flush=True)
        del pred, net
        if cuda:
            torch.cuda.empty_cache()
    return 0


if __name__ == "__main__":
    sys.exit(main())
