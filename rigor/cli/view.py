"""`rigor view RUN [--port 8080]`: an interactive 3D view of a run in the browser (viser): the cloud
(subsampled to --max-points), the cameras along the trajectory, loop edges and, with --plan, the floor plan.
Prints the URL; Ctrl-C stops the server cleanly."""
from __future__ import annotations

import signal
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open a run in an interactive 3D viewer (browser)")
    p.add_argument("run_dir", type=Path, help="run directory holding reconstruction/")
    p.add_argument("--port", type=int, default=8080, help="local port of the viewer (default 8080)")
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1: this machine)")
    p.add_argument("--max-points", type=int, default=200_000, help="cloud points sent to the browser")
    p.add_argument("--max-cameras", type=int, default=300, help="camera frustums drawn (evenly spaced)")
    p.add_argument("--plan", type=Path, help="floor-plan PNG under the cloud (needs the run's eval/metrics.json)")
    p.add_argument("--plan-resolution-m", type=float, default=0.01, help="metres per floor-plan pixel")
    p.set_defaults(func=run)


def run(args) -> int:
    from rigor.viewer.scene import load_scene
    from rigor.viewer.server import serve

    # Ctrl-C must stop the server even when the parent started us with SIGINT ignored (a background job of a
    # non-interactive shell does): Python then installs no KeyboardInterrupt handler of its own.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    scene = load_scene(args.run_dir, args.max_points, args.plan, args.plan_resolution_m)
    server = serve(scene, args.host, args.port, max_cameras=args.max_cameras)
    try:
        print(f"rigor view: {len(scene.points)} points, {len(scene.T_world_cam)} cameras, {len(scene.loops)} loop "
              f"edges ({scene.frame} frame) at http://{args.host}:{server.get_port()}  (Ctrl-C stops)", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("rigor view: stopped", flush=True)
    finally:
        server.stop()
    return 0
