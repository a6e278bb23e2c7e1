"""Image files: strict reading (truncated files are errors, not grey fill), header-only sizes, atomic writes.

Colour order is RGB everywhere in rigor; OpenCV's BGR appears only inside this module. EXIF orientation is
ignored on purpose: an equirect's columns are longitudes and must not be rotated.
"""
from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from rigor.errors import CaptureError

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"
_JPEG_MAGIC = b"\xff\xd8\xff"
_JPEG_EOI = b"\xff\xd9"
_TAIL = 4096  # bytes searched for the end marker (tolerates short trailing padding after it)


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode an image file fully: (H, W, 3) uint8 RGB.

    Grey, palette and alpha images are converted to RGB (alpha dropped); 16-bit images keep their top 8 bits.
    Raises :class:`CaptureError` naming the file if it is missing, empty, not an image, or truncated
    (a PNG without its IEND chunk, a JPEG without its end-of-image marker, or data that stops early).
    """
    path = Path(path)
    data = _read_bytes(path)
    _check_complete(path, data[:len(_PNG_MAGIC)], data[-_TAIL:])
    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            return _to_rgb8(im)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise CaptureError(f"{path}: unreadable or truncated image ({exc}); re-export or remove the file") from exc


def read_equirect(path: str | os.PathLike) -> np.ndarray:
    """:func:`read_image` plus the equirect check: (H, W, 3) uint8 RGB with W = 2 H exactly."""
    img = read_image(path)
    h, w = img.shape[:2]
    if w != 2 * h:
        raise CaptureError(f"{path}: size {w}x{h} is not a 2:1 equirect (width must be exactly 2 x height)")
    return img


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) read from the file header without decoding the pixels."""
    path = Path(path)
    try:
        with Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except FileNotFoundError as exc:
        raise CaptureError(f"{path}: image file not found") from exc
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise CaptureError(f"{path}: unreadable image header ({type(exc).__name__}); "
                           "the file is empty, truncated or not an image") from exc


def checked_image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) from the header, after the cheap completeness check of :func:`read_image` (the file is
    not empty and a PNG / JPEG ends with its end marker), reading only the file's head and tail: the
    capture check runs it on every file before the first unit, so a truncated file fails in seconds."""
    path = Path(path)
    with _reading(path), open(path, "rb") as f:
        head = f.read(len(_PNG_MAGIC))
        f.seek(0, os.SEEK_END)
        n = f.tell()
        f.seek(max(0, n - _TAIL))
        tail = f.read()
    if not n:
        raise CaptureError(f"{path}: image file is empty (0 bytes)")
    _check_complete(path, head, tail)
    return image_size(path)


def write_image(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write (H, W, 3) RGB or (H, W) grey, uint8 or uint16, atomically (temporary file + rename).

    The format follows the suffix (``.png`` lossless, recommended; ``.jpg``/``.jpeg`` quality 95).
    """
    path = Path(path)
    img = np.asarray(rgb)
    if img.dtype not in (np.uint8, np.uint16) or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ValueError(f"write_image needs (H, W) or (H, W, 3) uint8/uint16, got {img.shape} {img.dtype}")
    ext = path.suffix.lower() or ".png"
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext in (".jpg", ".jpeg") else []
    bgr = img[..., ::-1] if img.ndim == 3 else img
    ok, buf = cv2.imencode(ext, np.ascontiguousarray(bgr), params)
    if not ok:
        raise ValueError(f"cannot encode an image as {ext} for {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(buf.tobytes())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def _reading(path: Path):
    """Reading an image file: a missing or unreadable file is a one-line CaptureError naming it."""
    try:
        yield
    except FileNotFoundError as exc:
        raise CaptureError(f"{path}: image file not found") from exc
    except OSError as exc:
        raise CaptureError(f"{path}: cannot read the image file ({exc.strerror})") from exc


def _read_bytes(path: Path) -> bytes:
    with _reading(path):
        data = path.read_bytes()
    if not data:
        raise CaptureError(f"{path}: image file is empty (0 bytes)")
    return data


def _check_complete(path: Path, head: bytes, tail: bytes) -> None:
    """Decoders accept some truncated files silently; the container's end marker must be present in the
    file's last ``_TAIL`` bytes (``tail``; ``head``: its first bytes)."""
    if head.startswith(_PNG_MAGIC) and _PNG_IEND not in tail:
        raise CaptureError(f"{path}: truncated PNG (no IEND chunk at the end); re-export the image")
    if head.startswith(_JPEG_MAGIC) and _JPEG_EOI not in tail:
        raise CaptureError(f"{path}: truncated JPEG (no end-of-image marker); re-export the image")


def _to_rgb8(im: Image.Image) -> np.ndarray:
    if im.mode in ("I;16", "I;16B", "I;16L", "I"):
        a = np.asarray(im).astype(np.int64)
        wide = im.mode.startswith("I;16") or a.max(initial=0) > 255  # "I" may hold 8-bit values
        a = np.clip(a >> 8 if wide else a, 0, 255).astype(np.uint8)
        return np.repeat(a[..., None], 3, axis=2)
    if im.mode == "RGB":
        return np.asarray(im, dtype=np.uint8).copy()
    return np.asarray(im.convert("RGB"), dtype=np.uint8).copy()


def encode_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) RGB or (H, W) grey uint8 image (for inline report images)."""
    img = np.asarray(rgb)
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        raise ValueError(f"encode_png needs (H, W) or (H, W, 3) uint8, got {img.shape} {img.dtype}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1] if img.ndim == 3 else img))
    if not ok:
        raise ValueError("cannot encode the image as PNG")
    return buf.tobytes()


def decode_image_bytes(data: bytes) -> np.ndarray | None:
    """A compressed image message's payload (JPEG, PNG) -> (H, W, 3) RGB uint8, None when it does not decode."""
    try:  # the decoder writes RGB itself (OpenCV >= 4.10): no BGR -> RGB pass over the image
        return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
    except cv2.error:
        return None


def encode_jpeg(rgb: np.ndarray, quality: int = 90) -> np.ndarray:
    """(H, W, 3) RGB uint8 -> JPEG bytes as a (N,) uint8 array (a CompressedImage payload)."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("could not encode a JPEG image")
    return buf.ravel()
