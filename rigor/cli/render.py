"""`rigor render PANO --out DIR`: the four perspective views of one equirect panorama, with their cameras.

Writes ``DIR/view_{v}_yaw{yaw:03d}.png`` for v = 0..3 and ``DIR/views.json``::

    {"panorama": "/abs/pano.png", "fov_deg": 95.0, "size": [768, 512],
     "views": [{"file": "view_0_yaw000.png", "view_index": 0, "yaw_deg": 0.0,
                "K": [[...3x3...]], "R_pano_cam": [[...3x3...]]}, ...]}

Every file is written atomically; views.json is written last, so it only exists for a complete set.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

from pydantic import ValidationError

from rigor.errors import ConfigError, OutputDirError


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render the four perspective views of an equirect panorama",
                       description="Render the four virtual views (yaw 0/90/180/270) of one equirect panorama.")
    p.add_argument("pano", metavar="PANO", help="equirect image (PNG/JPEG, width = 2 x height)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument("--fov-deg", type=float, default=95.0, help="horizontal field of view of each view (default 95)")
    p.add_argument("--size", default="768x512", metavar="WxH", help="view size in pixels (default 768x512)")
    p.set_defaults(func=run)


def parse_size(text: str) -> tuple[int, int]:
    """``"768x512"`` -> (768, 512); raises ConfigError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise ConfigError(f"--size {text!r} is not WIDTHxHEIGHT, e.g. 768x512")
    return int(m.group(1)), int(m.group(2))


def run(args) -> int:
    from rigor.config.stages import RenderConfig
    from rigor.geometry.views import N_VIEWS, VIEW_YAWS_DEG, view_rotation
    from rigor.io.images import read_equirect, write_image
    from rigor.method.render import equirect_to_views, view_intrinsics

    w, h = parse_size(args.size)
    try:
        cfg = RenderConfig(fov_deg=args.fov_deg, width_px=w, height_px=h)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(f"invalid render option {err['loc'][0]}={err['input']!r}: {err['msg']}") from None
    pano_path = Path(args.pano).resolve()
    pano = read_equirect(pano_path)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"{out}: exists and is not a directory; choose another --out")
    views = equirect_to_views(pano, cfg)
    K = view_intrinsics(cfg)
    entries = []
    for v in range(N_VIEWS):
        yaw = VIEW_YAWS_DEG[v]
        name = f"view_{v}_yaw{int(round(yaw)):03d}.png"
        try:
            write_image(out / name, views[v])
        except OSError as exc:
            raise OutputDirError(f"{out / name}: cannot write ({exc.strerror})") from exc
        entries.append({"file": name, "view_index": v, "yaw_deg": float(yaw), "K": K.tolist(),
                        "R_pano_cam": view_rotation(v).tolist()})
    doc = {"panorama": str(pano_path), "fov_deg": cfg.fov_deg, "size": [cfg.width_px, cfg.height_px],
           "views": entries}
    _write_json_atomic(out / "views.json", doc)
    print(out / "views.json")
    return 0


def _write_json_atomic(path: Path, doc: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)
