"""`rigor doctor`: which backends can run here, whether their weights are configured/present/verified, the
device and the library versions, with one line saying what to install or download for each thing missing.

Informational: always exits 0. ``--json`` prints the same report as JSON. Hashing a 6.8 GB checkpoint takes
~15 s; ``--no-verify`` skips the sha256 checks.
"""
from __future__ import annotations

import importlib.util
import json
from importlib import metadata
from pathlib import Path

from rigor.backends import weights as W


def add_parser(sub) -> None:
    p = sub.add_parser("doctor", help="check backends, weights, device and versions")
    p.add_argument("--da3-weights", metavar="DIR", help="DA3 checkpoint dir (config.json + model.safetensors)")
    p.add_argument("--salad-weights", metavar="CKPT", help="path of dino_salad.ckpt")
    p.add_argument("--detector-weights", metavar="DIR", help="Grounding DINO dir (transformers format)")
    p.add_argument("--segmenter-weights", metavar="DIR", help="SAM 2 dir (transformers format)")
    p.add_argument("--no-verify", action="store_true", help="skip sha256 verification of present weights")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def device_report() -> dict:
    """torch/torchvision/transformers/DA3 versions and the CUDA device, if any."""
    out = {"versions": {d: _version(d) for d in ("torch", "torchvision", "transformers", "depth-anything-3",
                                                 "safetensors", "opencv-python-headless", "numpy")}}
    try:
        import torch

        out["cuda_available"] = bool(torch.cuda.is_available())
        out["cuda_build"] = torch.version.cuda
        if out["cuda_available"]:
            major, minor = torch.cuda.get_device_capability(0)
            out["device"] = f"{torch.cuda.get_device_name(0)} (sm_{major}{minor}, {torch.cuda.device_count()} visible)"
            out["autocast"] = "bfloat16" if major >= 8 else "float16"
        else:
            out["device"], out["autocast"] = "cpu", "float32"
    except Exception as exc:  # a broken torch install is exactly what doctor must report
        out.update(cuda_available=False, device=f"torch unusable: {type(exc).__name__}: {exc}", autocast=None)
    return out


def _weights(known: W.KnownWeights, path: str | None, names: list[str], single_file: bool, verify: bool) -> dict:
    """{configured, present, verified, sha256, todo} for one checkpoint."""
    rep = {"configured": path is not None, "present": False, "verified": None, "sha256": {}, "todo": None}
    if path is None:
        rep["todo"] = W.missing_weights_message(known, None)
        return rep
    p = Path(path).expanduser()
    files = {p.name: p} if single_file else {n: p / n for n in names}
    missing = [n for n, f in files.items() if not f.is_file()]
    if missing:
        rep["todo"] = W.missing_weights_message(known, str(p), missing)
        return rep
    rep["present"] = True
    if verify:
        checks = {n: W.hash_and_verify(known, {n: f})[n] for n, f in files.items() if n.endswith(
            (".safetensors", ".ckpt", ".json"))}
        rep["sha256"] = {n: c["sha256"] for n, c in checks.items()}
        states = {c["status"] for c in checks.values()}
        rep["verified"] = "mismatch" if "mismatch" in states else "unknown" if "unknown" in states else "verified"
        if rep["verified"] == "mismatch":
            rep["todo"] = f"sha256 differs from the published {known.name} ({known.source}); re-download if unintended"
    return rep


def _da3_name(path: str | None) -> str | None:
    try:
        return json.loads((Path(path).expanduser() / "config.json").read_text()).get("model_name")
    except (TypeError, OSError, ValueError, AttributeError):
        return None


def backend_report(args) -> list[dict]:
    """One entry per backend kind, grouped by stage."""
    verify = not args.no_verify
    has = {m: importlib.util.find_spec(m) is not None for m in ("depth_anything_3", "transformers", "cv2")}
    da3_known = W.DA3_NESTED if _da3_name(args.da3_weights) in (None, "da3nested-giant-large") else \
        W.KnownWeights(_da3_name(args.da3_weights), {"config.json": None, "model.safetensors": None},
                       W.DA3_NESTED.source, config_key=W.DA3_NESTED.config_key)
    rows = [
        {"stage": "predictor", "kind": "simulated", "needs": "nothing (synthetic captures only)"},
        {"stage": "predictor", "kind": "da3", "package": has["depth_anything_3"],
         "package_todo": "pip install --no-deps depth-anything-3==0.1.1 && pip install -e '.[da3]'",
         "weights": _weights(da3_known, args.da3_weights, ["config.json", "model.safetensors"], False, verify),
         "model_name": _da3_name(args.da3_weights)},
        {"stage": "descriptor", "kind": "classical", "needs": "nothing (weight-free)"},
        {"stage": "descriptor", "kind": "salad", "package": has["transformers"],
         "package_todo": "pip install transformers==5.27.1",
         "weights": _weights(W.SALAD, args.salad_weights, [], True, verify)},
        {"stage": "masker", "kind": "oracle", "needs": "nothing (synthetic captures only)"},
        {"stage": "masker", "kind": "none", "needs": "nothing"},
        _hog_row(has["cv2"]),
        {"stage": "masker", "kind": "grounded-sam", "package": has["transformers"],
         "package_todo": "pip install transformers==5.27.1",
         "weights": _merge(_weights(W.GROUNDING_DINO, args.detector_weights, ["config.json", "model.safetensors"],
                                    False, verify),
                           _weights(W.SAM2, args.segmenter_weights, ["config.json", "model.safetensors"], False, verify))},
    ]
    for r in rows:
        r["ready"] = r.get("package", True) and (r.get("weights") is None or r["weights"]["present"])
    return rows


def _hog_row(has_cv2: bool) -> dict:
    ok = False
    if has_cv2:
        try:
            from rigor.backends.maskers import hog_available
        except ImportError:
            import cv2

            def hog_available() -> bool:
                return hasattr(cv2, "HOGDescriptor")
        ok = hog_available()
    row = {"stage": "masker", "kind": "hog", "package": ok,
           "needs": "nothing (OpenCV's built-in HOG people detector, weight-free)",
           "package_todo": "this OpenCV has no HOG people detector (OpenCV 5 moved it to contrib): install the "
                           "pinned opencv-python-headless 4.14 (`make env`), or use masker kind grounded-sam / none"}
    return row


def _merge(a: dict, b: dict) -> dict:
    todo = "; ".join(t for t in (a["todo"], b["todo"]) if t) or None
    ver = [v for v in (a["verified"], b["verified"]) if v]
    return {"configured": a["configured"] and b["configured"], "present": a["present"] and b["present"],
            "verified": ("mismatch" if "mismatch" in ver else "unknown" if "unknown" in ver else "verified") if ver
            else None, "sha256": {**{f"detector/{k}": v for k, v in a["sha256"].items()},
                                  **{f"segmenter/{k}": v for k, v in b["sha256"].items()}}, "todo": todo}


def _line(r: dict) -> str:
    w = r.get("weights")
    if not r.get("package", True):
        return f"  {r['kind']:<13} UNAVAILABLE  -> {r['package_todo']}"
    if w is None:
        return f"  {r['kind']:<13} ready        ({r['needs']})"
    state = "ready      " if w["present"] else "NO WEIGHTS "
    ver = f", sha256 {w['verified']}" if w["verified"] else ""
    extra = f" [{r['model_name']}]" if r.get("model_name") else ""
    head = f"  {r['kind']:<13} {state}  weights configured={w['configured']} present={w['present']}{ver}{extra}"
    return head + (f"\n  {'':<13} -> {w['todo']}" if w["todo"] else "")


def format_report(report: dict) -> str:
    """The human-readable report: device, versions, then each stage's backends with one todo line each."""
    d = report["device"]
    lines = [f"device: {d['device']} (CUDA available: {d.get('cuda_available')}, torch CUDA build "
             f"{d.get('cuda_build')}, autocast {d.get('autocast')})",
             "versions: " + ", ".join(f"{k} {v or 'NOT INSTALLED'}" for k, v in d["versions"].items())]
    for stage in ("predictor", "descriptor", "masker"):
        lines.append(f"{stage}:")
        lines += [_line(r) for r in report["backends"] if r["stage"] == stage]
    return "\n".join(lines)


RECORDED = {"da3_weights": "predictor.da3.weights", "salad_weights": "descriptor.salad.weights",
            "detector_weights": "masker.grounded_sam.detector_weights",
            "segmenter_weights": "masker.grounded_sam.segmenter_weights"}


def with_recorded_weights(args):
    """Flags left unset take what `rigor weights fetch` recorded (rigor.config.user_weights)."""
    from rigor.config.user_weights import read_weights_file

    recorded = read_weights_file()
    for attr, key in RECORDED.items():
        if getattr(args, attr) is None and key in recorded:
            setattr(args, attr, recorded[key])
    return args


def run(args) -> int:
    args = with_recorded_weights(args)
    report = {"device": device_report(), "backends": backend_report(args)}
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    return 0
