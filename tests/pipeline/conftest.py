"""Small synthetic captures shared by the pipeline tests (built once per session)."""
import pytest

from rigor.synthetic.capture_writer import synthesize_capture


@pytest.fixture(scope="session")
def small_capture(tmp_path_factory):
    """24 panoramas of the loop world at 256x128 (6 blocks, no loop candidates)."""
    out = tmp_path_factory.mktemp("cap") / "small"
    synthesize_capture(out, world="loop", n_panoramas=24, size=(256, 128), seed=3, gt_vis_width=256)
    return out
