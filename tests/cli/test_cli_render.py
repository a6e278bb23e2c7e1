"""`rigor render`: the four view images and views.json against rigor.method.render, one-line errors with exit
code 2 and nothing written on bad input, and the console script's exit code."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rigor.cli import main
from rigor.config.stages import RenderConfig
from rigor.geometry.equirect import equirect_dirs
from rigor.geometry.views import view_rotation
from rigor.io.images import read_image, write_image
from rigor.method.render import equirect_to_views, view_intrinsics


def _write_pano(path, w=256):
    """A panorama whose colour is the unit direction of each pixel centre (uint8)."""
    pano = np.rint((equirect_dirs(w, w // 2) + 1.0) * 127.5).astype(np.uint8)
    write_image(path, pano)
    return pano


def test_cli_render_writes_views_and_json(tmp_path):
    pano = _write_pano(tmp_path / "pano.png")
    out = tmp_path / "views"
    assert main(["render", str(tmp_path / "pano.png"), "--out", str(out), "--fov-deg", "90", "--size", "40x30"]) == 0
    doc = json.loads((out / "views.json").read_text())
    assert doc["panorama"] == str((tmp_path / "pano.png").resolve())
    assert doc["fov_deg"] == 90.0 and doc["size"] == [40, 30]
    cfg = RenderConfig(fov_deg=90.0, width_px=40, height_px=30)
    expect = equirect_to_views(pano, cfg)
    names = ["view_0_yaw000.png", "view_1_yaw090.png", "view_2_yaw180.png", "view_3_yaw270.png"]
    assert [e["file"] for e in doc["views"]] == names
    for v, e in enumerate(doc["views"]):
        assert e["view_index"] == v and e["yaw_deg"] == 90.0 * v
        np.testing.assert_allclose(e["K"], view_intrinsics(cfg))
        np.testing.assert_allclose(e["R_pano_cam"], view_rotation(v))
        np.testing.assert_array_equal(read_image(out / e["file"]), expect[v])
    assert sorted(p.name for p in out.iterdir()) == sorted(names + ["views.json"])


@pytest.mark.parametrize("problem", ["aspect", "missing", "truncated", "size", "fov"])
def test_cli_render_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, problem):
    pano = tmp_path / "pano.png"
    args = []
    if problem == "aspect":
        write_image(pano, np.zeros((100, 150, 3), np.uint8))
    elif problem == "truncated":
        _write_pano(pano)
        pano.write_bytes(pano.read_bytes()[:-40])
    elif problem in ("size", "fov"):
        _write_pano(pano)
        args = ["--size", "big"] if problem == "size" else ["--fov-deg", "200"]
    out = tmp_path / "views"
    assert main(["render", str(pano), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rigor: error:") and "\n" not in err
    if problem in ("aspect", "missing", "truncated"):
        assert "pano.png" in err
    assert not out.exists()


def test_cli_render_subprocess_exit_code(tmp_path):
    write_image(tmp_path / "sq.png", np.zeros((64, 64, 3), np.uint8))
    exe = Path(sys.executable).parent / "rigor"
    if not exe.exists():
        pytest.skip(f"console script {exe} not installed (pip install -e .)")
    r = subprocess.run([str(exe), "render", str(tmp_path / "sq.png"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "sq.png" in lines[0] and "2:1" in lines[0]
    assert not (tmp_path / "o").exists()
