"""rigor.io.images: strict decoding (truncated files are errors), header sizes, atomic RGB writes."""
import cv2
import numpy as np
import pytest
from PIL import Image

from rigor.errors import CaptureError
from rigor.io.images import decode_image_bytes, image_size, read_equirect, read_image, write_image


@pytest.fixture
def rgb():
    return np.random.default_rng(0).integers(0, 256, (16, 32, 3), dtype=np.uint8)


def test_png_round_trip_is_exact_and_rgb(tmp_path, rgb):
    p = tmp_path / "a.png"
    write_image(p, rgb)
    np.testing.assert_array_equal(read_image(p), rgb)
    np.testing.assert_array_equal(cv2.imread(str(p))[..., ::-1], rgb)  # on disk: a normal PNG, red is red
    assert [f.name for f in tmp_path.iterdir()] == ["a.png"]  # no temporary left behind


def test_write_overwrites_atomically(tmp_path, rgb):
    p = tmp_path / "sub" / "a.png"
    write_image(p, rgb)
    write_image(p, rgb[::-1].copy())
    np.testing.assert_array_equal(read_image(p), rgb[::-1])
    assert sorted(f.name for f in p.parent.iterdir()) == ["a.png"]


def test_write_rejects_bad_arrays(tmp_path):
    with pytest.raises(ValueError):
        write_image(tmp_path / "x.png", np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError):
        write_image(tmp_path / "x.png", np.zeros((4, 4, 2), np.uint8))
    assert not list(tmp_path.iterdir())


def test_jpeg_round_trip_close(tmp_path):
    img = np.full((16, 32, 3), (200, 30, 90), np.uint8)
    write_image(tmp_path / "a.jpg", img)
    assert np.abs(read_image(tmp_path / "a.jpg").astype(int) - img).max() <= 4


@pytest.mark.parametrize("mode", ["L", "RGBA", "P", "I;16"])
def test_other_modes_become_rgb8(tmp_path, mode):
    base = Image.fromarray(np.full((8, 16, 3), 120, np.uint8))
    if mode == "I;16":
        im = Image.fromarray(np.full((8, 16), 120 * 256, np.uint16))
    elif mode == "P":
        im = base.convert("P", palette=Image.Palette.ADAPTIVE)
    else:
        im = base.convert(mode)
    im.save(tmp_path / "m.png")
    out = read_image(tmp_path / "m.png")
    assert out.shape == (8, 16, 3) and out.dtype == np.uint8
    assert abs(int(out[0, 0, 0]) - 120) <= 1


def _encoded(ext, rgb):
    ok, buf = cv2.imencode(ext, rgb)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("ext", [".png", ".jpg"])
@pytest.mark.parametrize("keep", ["minus2", "minus20", "half"])
def test_truncated_files_are_errors(tmp_path, rgb, ext, keep):
    data = _encoded(ext, rgb)
    n = {"minus2": len(data) - 2, "minus20": len(data) - 20, "half": len(data) // 2}[keep]
    p = tmp_path / f"cut{ext}"
    p.write_bytes(data[:n])
    with pytest.raises(CaptureError, match="cut") as info:
        read_image(p)
    assert "\n" not in str(info.value)


def test_truncated_but_header_intact_still_has_a_size(tmp_path, rgb):
    p = tmp_path / "cut.png"
    p.write_bytes(_encoded(".png", rgb)[:-30])
    assert image_size(p) == (32, 16)  # header only, no decoding
    with pytest.raises(CaptureError):
        read_image(p)


@pytest.mark.parametrize("content", [b"", b"not an image at all", b"\x89PNG\r\n\x1a\n"])
def test_empty_or_garbage(tmp_path, content):
    p = tmp_path / "bad.png"
    p.write_bytes(content)
    with pytest.raises(CaptureError, match="bad.png"):
        read_image(p)
    with pytest.raises(CaptureError, match="bad.png"):
        image_size(p)


def test_missing_file(tmp_path):
    with pytest.raises(CaptureError, match="nope.png"):
        read_image(tmp_path / "nope.png")
    with pytest.raises(CaptureError, match="nope.png"):
        image_size(tmp_path / "nope.png")


def test_image_size_and_equirect_check(tmp_path, rgb):
    write_image(tmp_path / "eq.png", rgb)
    write_image(tmp_path / "sq.png", rgb[:, :16].copy())
    assert image_size(tmp_path / "eq.png") == (32, 16)
    assert read_equirect(tmp_path / "eq.png").shape == (16, 32, 3)
    with pytest.raises(CaptureError, match=r"sq.png.*16x16.*2:1"):
        read_equirect(tmp_path / "sq.png")


def test_png_with_trailing_padding_is_accepted(tmp_path, rgb):
    p = tmp_path / "pad.png"
    p.write_bytes(_encoded(".png", rgb) + b"\x00" * 16)
    np.testing.assert_array_equal(read_image(p)[..., ::-1], rgb)  # imencode took rgb as BGR


def test_decode_image_bytes_gives_rgb_in_one_pass(rgb):
    # a bag's CompressedImage payload: RGB as the decoder writes it, the same pixels as decode-BGR-then-swap
    red = np.zeros((16, 32, 3), np.uint8)
    red[..., 0] = 250  # RGB red
    ok, png = cv2.imencode(".png", red[..., ::-1])
    got = decode_image_bytes(png.tobytes())
    np.testing.assert_array_equal(got, red)
    ok, jpg = cv2.imencode(".jpg", rgb[..., ::-1].copy(), [cv2.IMWRITE_JPEG_QUALITY, 90])
    want = cv2.cvtColor(cv2.imdecode(jpg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(decode_image_bytes(jpg.tobytes()), want)
    ok, grey = cv2.imencode(".jpg", rgb[..., 0].copy())
    assert decode_image_bytes(grey.tobytes()).shape == (16, 32, 3)
    assert decode_image_bytes(b"not an image") is None
