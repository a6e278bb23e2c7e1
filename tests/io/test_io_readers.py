"""rigor.io.readers / rigor.io.video: every capture source and every bad-input rule (docs/architecture.md §9)."""

import numpy as np
import pytest

from rigor.errors import CaptureError
from rigor.io.capture import Capture, Panorama
from rigor.io.images import write_image
from rigor.io.readers import natural_key, open_capture, timestamp_from_name

W, H = 16, 8


def _img(value=0, w=W, h=H):
    return np.full((h, w, 3), value, np.uint8)


def _folder(tmp_path, names, sizes=None):
    d = tmp_path / "caps"
    d.mkdir(exist_ok=True)
    for i, n in enumerate(names):
        w, h = sizes[i] if sizes else (W, H)
        write_image(d / n, _img(10 * i, w, h))
    return d


def _one_line(exc):
    assert "\n" not in str(exc.value)
    return str(exc.value)


# ---- file names -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("name,t", [
    ("000000_10000.000000.png", 10000.0),
    ("frame_10003.203206.jpg", 10003.203206),
    ("frame_00042_10014014007000.jpg", 10014.014007),
    ("00042_v01_frame_00042_10014014007000_yaw090.jpg", 10014.014007),
    ("pano_0001.png", None),
    ("img.png", None),
])
def test_timestamp_from_name(name, t):
    got = timestamp_from_name(name)
    assert got == (pytest.approx(t, abs=1e-9) if t is not None else None)


def test_natural_sort():
    assert sorted(["p10.png", "p2.png", "P1.png"], key=natural_key) == ["P1.png", "p2.png", "p10.png"]


# ---- folders of images ----------------------------------------------------------------------------------

def test_folder_with_float_names(tmp_path):
    d = _folder(tmp_path, ["b_10000.500000.png", "a_10000.000000.jpg", "c_10001.000000.jpeg"])
    (d / "notes.txt").write_text("ignored")
    cap = open_capture(d)
    assert cap.source == "folder" and cap.equirect_size == (W, H) and cap.n_panoramas == 3
    # natural order of names: a, b, c
    assert [p.file for p in cap.panoramas] == ["a_10000.000000.jpg", "b_10000.500000.png", "c_10001.000000.jpeg"]
    np.testing.assert_allclose(cap.timestamps(), [10000.0, 10000.5, 10001.0])
    assert [p.index for p in cap.panoramas] == [0, 1, 2]
    assert cap.path_of(cap.panoramas[0]).is_file()


def test_folder_with_nanosecond_names(tmp_path):
    d = _folder(tmp_path, ["frame_00000_10000000000000.png", "frame_00001_10000333333333.png"])
    np.testing.assert_allclose(open_capture(d).timestamps(), [10000.0, 10000.333333333], atol=1e-9)


def test_csv_in_folder_and_natural_order(tmp_path):
    d = _folder(tmp_path, ["img1.png", "img2.png", "img10.png"])
    (d / "timestamps.csv").write_text("file,timestamp_s\nimg10.png,3.0\nimg1.png,1.0\nimg2.png,2.0\n")
    cap = open_capture(d)
    assert [p.file for p in cap.panoramas] == ["img1.png", "img2.png", "img10.png"]
    np.testing.assert_allclose(cap.timestamps(), [1.0, 2.0, 3.0])


def test_explicit_csv(tmp_path):
    d = _folder(tmp_path, ["x.png", "y.png"])
    table = tmp_path / "times.csv"
    table.write_text("timestamp_s,file\n5.25,x.png\n5.5,y.png\n")
    np.testing.assert_allclose(open_capture(d, timestamps_csv=table).timestamps(), [5.25, 5.5])


def test_csv_missing_row(tmp_path):
    d = _folder(tmp_path, ["x.png", "y.png"])
    (d / "timestamps.csv").write_text("file,timestamp_s\nx.png,1.0\n")
    with pytest.raises(CaptureError, match=r"y.png: missing timestamp") as e:
        open_capture(d)
    _one_line(e)


def test_csv_bad_header_and_bad_number(tmp_path):
    d = _folder(tmp_path, ["x.png", "y.png"])
    (d / "timestamps.csv").write_text("name,time\nx.png,1.0\n")
    with pytest.raises(CaptureError, match="timestamps.csv.*file,timestamp_s"):
        open_capture(d)
    (d / "timestamps.csv").write_text("file,timestamp_s\nx.png,soon\ny.png,2\n")
    with pytest.raises(CaptureError, match="line 2.*'soon'"):
        open_capture(d)


def test_names_without_timestamps(tmp_path):
    d = _folder(tmp_path, ["pano_1.png", "pano_2.png"])
    with pytest.raises(CaptureError, match=r"pano_1.png: missing timestamp") as e:
        open_capture(d)
    assert "timestamps.csv" in _one_line(e)


def test_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(CaptureError, match="empty.*no panoramas") as e:
        open_capture(tmp_path / "empty")
    _one_line(e)


def test_single_panorama(tmp_path):
    d = _folder(tmp_path, ["a_1.5.png"])
    with pytest.raises(CaptureError, match=r"only one panorama \(a_1.5.png\)"):
        open_capture(d)


def test_wrong_aspect_ratio(tmp_path):
    d = _folder(tmp_path, ["a_1.0.png", "b_2.0.png"], sizes=[(W, W), (W, W)])
    with pytest.raises(CaptureError, match=r"a_1.0.png: size 16x16 is not a 2:1") as e:
        open_capture(d)
    _one_line(e)


def test_almost_two_to_one_is_rejected(tmp_path):
    d = _folder(tmp_path, ["a_1.0.png", "b_2.0.png"], sizes=[(17, 8), (17, 8)])
    with pytest.raises(CaptureError, match="17x8"):
        open_capture(d)


def test_mixed_sizes(tmp_path):
    d = _folder(tmp_path, ["a_1.0.png", "b_2.0.png"], sizes=[(W, H), (2 * W, 2 * H)])
    with pytest.raises(CaptureError, match=r"b_2.0.png: size 32x16 differs from a_1.0.png \(16x8\)"):
        open_capture(d)


def test_unreadable_header(tmp_path):
    d = _folder(tmp_path, ["a_1.0.png"])
    (d / "b_2.0.png").write_bytes(b"garbage")
    with pytest.raises(CaptureError, match=r"b_2.0.png: unreadable image header") as e:
        open_capture(d)
    _one_line(e)


@pytest.mark.parametrize("suffix,kind", [(".png", "PNG"), (".jpg", "JPEG")])
def test_a_truncated_last_image_fails_the_capture_check(tmp_path, suffix, kind):
    """Its header is intact (sizes read fine): only the missing end marker tells, before any unit runs."""
    d = _folder(tmp_path, [f"a_1.0{suffix}", f"b_2.0{suffix}", f"c_3.0{suffix}"])
    last = d / f"c_3.0{suffix}"
    last.write_bytes(last.read_bytes()[:-20])
    with pytest.raises(CaptureError, match=rf"c_3.0{suffix}: truncated {kind}") as e:
        open_capture(d)
    _one_line(e)


@pytest.mark.parametrize("times,msg", [
    ("2.0,1.0", r"b.png: timestamp 1.0 s is earlier than a.png"),
    ("1.0,1.0", r"b.png: duplicate timestamp 1.0 s"),
    ("1.0,nan", r"b.png: timestamp is nan"),
    ("inf,2.0", r"a.png: timestamp is inf"),
])
def test_bad_timestamps(tmp_path, times, msg):
    d = _folder(tmp_path, ["a.png", "b.png"])
    t0, t1 = times.split(",")
    (d / "timestamps.csv").write_text(f"file,timestamp_s\na.png,{t0}\nb.png,{t1}\n")
    with pytest.raises(CaptureError, match=msg) as e:
        open_capture(d)
    _one_line(e)


def test_missing_path(tmp_path):
    with pytest.raises(CaptureError, match="not found"):
        open_capture(tmp_path / "nothing")


def test_unknown_file_type(tmp_path):
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(CaptureError, match="not a capture"):
        open_capture(tmp_path / "a.txt")


# ---- capture.json -----------------------------------------------------------------------------------------

def _manifest(tmp_path, n=3, size=(W, H)):
    d = tmp_path / "synth"
    (d / "panoramas").mkdir(parents=True)
    panos = []
    for i in range(n):
        f = f"panoramas/{i:06d}_{10000 + i / 3:.6f}.png"
        write_image(d / f, _img(i))
        panos.append(Panorama(index=i, timestamp_s=10000 + i / 3, file=f))
    cap = Capture(root=str(d), source="synthetic", equirect_size=size, panoramas=tuple(panos))
    cap.save(d / "capture.json")
    return d, cap


def test_capture_json_round_trip(tmp_path):
    d, cap = _manifest(tmp_path)
    got = open_capture(d)
    assert got.panoramas == cap.panoramas and got.source == "synthetic"
    assert got.root == str(d.resolve())
    assert open_capture(d / "capture.json").panoramas == cap.panoramas


def test_capture_json_wrong_format(tmp_path):
    d, _ = _manifest(tmp_path)
    text = (d / "capture.json").read_text().replace("rigor.capture/1", "rigor.capture/9")
    (d / "capture.json").write_text(text)
    with pytest.raises(CaptureError, match=r"capture.json: format is 'rigor.capture/9'"):
        open_capture(d)


def test_capture_json_invalid_field(tmp_path):
    d, _ = _manifest(tmp_path)
    (d / "capture.json").write_text('{"format": "rigor.capture/1", "equirect_size": [16, 8], "panoramas": 3}')
    with pytest.raises(CaptureError, match="invalid capture manifest at panoramas") as e:
        open_capture(d)
    _one_line(e)


def test_capture_json_size_mismatch(tmp_path):
    d, _ = _manifest(tmp_path, size=(32, 16))
    with pytest.raises(CaptureError, match=r"equirect_size \[32, 16\] does not match"):
        open_capture(d)


def test_capture_json_missing_image(tmp_path):
    d, cap = _manifest(tmp_path)
    cap.path_of(cap.panoramas[1]).unlink()
    with pytest.raises(CaptureError, match="000001_.*not found"):
        open_capture(d)


def test_capture_json_broken(tmp_path):
    d, _ = _manifest(tmp_path)
    (d / "capture.json").write_text("{not json")
    with pytest.raises(CaptureError, match="unreadable capture manifest"):
        open_capture(d)
