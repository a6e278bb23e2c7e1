from pathlib import Path

import re

import numpy as np
import pytest

from rigor.errors import ConfigError
from rigor.io.calib import read_imu_chain, read_kalibr, write_imu_chain, write_kalibr
from tests.bag_helpers import toy_rig

HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti/calibration"


@pytest.mark.skipif(not HILTI.is_dir(), reason="shared Hilti data not found beside the checkout")
def test_reads_the_hilti_camchain_both_models(tmp_path):
    rig = read_kalibr(HILTI / "kalibr_imucam_chain.yaml")
    assert rig.cam0.lens.model == "equidistant" and rig.cam0.lens.size == (1472, 1440)
    assert len(rig.cam0.lens.distortion) == 4 and rig.imu.update_rate_hz == 1000
    assert rig.cam0.timeshift_cam_imu_s == pytest.approx(-0.00658, abs=1e-5)
    # the two lenses look in opposite directions, their centres a few cm apart
    T10 = rig.T_cam1_cam0
    assert T10[:3, 2] @ np.array([0.0, 0.0, 1.0]) < -0.99
    assert 0.01 < np.linalg.norm(T10[:3, 3]) < 0.1
    # the EUCM model of the same file, uncommented
    text = (HILTI / "kalibr_imucam_chain.yaml").read_text()
    eucm = text[text.index("# cam0:"):]
    body = "\n".join(line[2:] if line.startswith("# ") else line for line in eucm.splitlines())
    (tmp_path / "eucm.yaml").write_text(body)
    rig_e = read_kalibr(tmp_path / "eucm.yaml")
    assert rig_e.cam1.lens.model == "eucm" and len(rig_e.cam1.lens.intrinsics) == 6


def test_round_trip_and_scaling(tmp_path):
    rig = toy_rig()
    write_kalibr(tmp_path / "c.yaml", rig)
    write_imu_chain(tmp_path / "kalibr_imu_chain.yaml", rig.imu)
    back = read_kalibr(tmp_path / "c.yaml")
    assert back.imu == read_imu_chain(tmp_path / "kalibr_imu_chain.yaml") == rig.imu
    assert back.digest() == rig.digest()
    np.testing.assert_allclose(back.T_cam1_cam0, rig.T_cam1_cam0, atol=1e-12)
    assert rig.scaled(2.0).cam0.lens.size == (148, 144) and rig.scaled(2.0).digest() != rig.digest()


@pytest.mark.parametrize("text,needle", [
    ("cam0: {camera_model: pinhole, distortion_model: radtan, intrinsics: [1, 1, 1, 1], resolution: [2, 2], "
     "T_cam_imu: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\ncam1: {}", "supported: pinhole + equidistant, eucm"),
    ("cam0: {camera_model: eucm}", "lacks or has an unreadable field"),
    ("[1, 2]", "expected a Kalibr YAML mapping"),
])
def test_bad_calibrations_name_the_file(tmp_path, text, needle):
    p = tmp_path / "bad.yaml"
    p.write_text("%YAML:1.0\n" + text)
    with pytest.raises(ConfigError, match=re.escape(needle)) as err:
        read_kalibr(p)
    assert str(p) in str(err.value) and "\n" not in str(err.value)
