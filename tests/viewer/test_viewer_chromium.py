"""`rigor view` as a person uses it: the page loads in headless Chromium and connects, and the scene the
server holds (queried from Python) has the cloud, the cameras and the loop edges; Ctrl-C stops it cleanly."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from chromium_helpers import FLAGS, chromium
from viewer_fixtures import N_PANOS, free_port, make_run

from rigor.viewer.scene import load_scene
from rigor.viewer.server import serve

ROOT = Path(__file__).resolve().parents[2]


def test_the_page_loads_and_the_scene_holds_cloud_and_cameras(tmp_path):
    scene = load_scene(make_run(tmp_path / "run"), max_points=2000)
    server = serve(scene, port=free_port())
    try:
        url = f"http://127.0.0.1:{server.get_port()}/"
        browser = subprocess.Popen([chromium(), *FLAGS, "--enable-unsafe-swiftshader", "--window-size=800,600",
                                    f"--user-data-dir={tmp_path / 'chrome'}", "--virtual-time-budget=20000",
                                    "--dump-dom", url], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline, seen = time.monotonic() + 90, 0
        while time.monotonic() < deadline and not seen:
            seen = len(server.get_clients())
            time.sleep(0.2)
        browser.kill()
        browser.wait()
        assert seen >= 1, "the page never loaded far enough to connect to the viewer"
        cloud = server.scene.get_handle_by_name("/cloud")
        assert cloud is not None and cloud.points.shape == (2000, 3)
        cams = [server.scene.get_handle_by_name(f"/cameras/{i:05d}") for i in range(N_PANOS)]
        assert all(c is not None for c in cams)
        assert server.scene.get_handle_by_name("/loops/accepted") is not None
        assert server.scene.get_handle_by_name("/loops/rejected") is not None
    finally:
        server.stop()


def test_rigor_view_prints_the_url_and_stops_on_ctrl_c(tmp_path):
    run = make_run(tmp_path / "run")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "rigor", "view", str(run), "--port", str(free_port())],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        line = ""
        while "rigor view:" not in line and proc.poll() is None:  # (viser prints its own banner first)
            line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line and "cameras" in line
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "stopped" in out
