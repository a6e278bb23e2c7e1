"""Small synthetic captures shared by the pipeline tests (built once per session)."""
import pytest

from rigor.synthetic.capture_writer import synthesize_capture


@pytest.fixture(scope="session")
def small_capture(tmp_path_factory):
    """24 panoramas of the loop world at 256x128 (6 blocks, no loop candidates)."""
    out = tmp_path_factory.mktemp("cap") / "small"
    synthesize_capture(out, world="loop", n_panoramas=24, size=(256, 128), seed=3, gt_vis_width=256)
    return out


@pytest.fixture(scope="session")
def dense_walk_run(tmp_path_factory):
    """A finished run of 16 panoramas (3 Hz, 256x128) along a 30 Hz TUM walk of the loop world, so the capture
    lists 30 Hz frame_timestamps_s: returns (run dir, the 30 Hz TUM)."""
    from pipeline_fixtures import TINY

    from rigor.cli import main
    from rigor.io.tum import Trajectory, write_tum
    from rigor.synthetic.loopworld import loop_world_params
    from rigor.synthetic.trajectories import loop_walk

    root = tmp_path_factory.mktemp("dense")
    walk = loop_walk(loop_world_params(16, 3.0, 0, 3), 360, 30.0, seed=3, t0_s=10000.0)
    tum = root / "walk30.tum"
    write_tum(tum, Trajectory(walk.timestamps_s, walk.T_world_pano))
    cap = root / "cap"
    synthesize_capture(cap, world="loop", n_panoramas=16, size=(256, 128), trajectory_tum=tum, seed=3,
                       gt_vis_width=256)
    assert main(["run", str(cap), "--out", str(root / "run"), "--no-flow", *TINY]) == 0
    return root / "run", tum
