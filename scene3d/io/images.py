"""Image file reading and PNG encoding, with one clear error per bad file.

An image is decoded only after its header's size is checked against MAX_IMAGE_PIXELS, so a
file that declares (or really has) an enormous size is refused before memory is spent on it.
"""

from __future__ import annotations

import io
import struct
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

try:
    import fpng
except ImportError:  # OpenCV writes colour PNGs then
    fpng = None
try:
    from isal import isal_zlib
except ImportError:  # OpenCV writes grey PNGs then
    isal_zlib = None

from scene3d.errors import InputError, one_line
from scene3d.io.files import read_limited

MAX_IMAGE_PIXELS = 1 << 26
"""Largest image decoded (8192 x 8192, 67 million pixels): far above any RGB-D frame or texture."""
MAX_IMAGE_BYTES = 1 << 28
"""Largest image file read (256 MiB)."""


def check_pixels(where: str | Path, width: int, height: int) -> None:
    """InputError about ``where`` if a ``width`` x ``height`` image is over MAX_IMAGE_PIXELS."""
    if width * height > MAX_IMAGE_PIXELS:
        raise InputError(
            where, f"image is {width}x{height}, over the {MAX_IMAGE_PIXELS} pixels scene3d decodes"
        )


def _declared_size(path: Path, data: bytes) -> tuple[int, int] | None:
    """The (width, height) an image file's header declares, read by Pillow without decoding;
    None for a format Pillow does not know (OpenCV's own limit then applies)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        try:
            with Image.open(io.BytesIO(data)) as image:
                return image.size
        except (Image.DecompressionBombWarning, Image.DecompressionBombError):
            raise InputError(
                path,
                f"image header declares over {Image.MAX_IMAGE_PIXELS} pixels (at most {MAX_IMAGE_PIXELS})",
            ) from None
        except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError):
            return None


def read_image(path: Path) -> np.ndarray:
    """Read an image file unchanged (any bit depth), raising InputError if unreadable or larger
    than MAX_IMAGE_BYTES / MAX_IMAGE_PIXELS (checked on the header, before decoding)."""
    path = Path(path)
    data = read_limited(path, MAX_IMAGE_BYTES)
    size = _declared_size(path, data)
    if size is not None:
        check_pixels(path, *size)
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    except cv2.error as error:
        raise InputError(path, f"not a readable image ({one_line(str(error), 100)})") from None
    if image is None:
        raise InputError(path, "not a readable image (corrupt or unsupported format)")
    return image


def read_rgb(path: Path) -> np.ndarray:
    """Read an 8-bit colour image as RGB uint8 (H, W, 3); grey and BGRA are converted."""
    image = read_image(path)
    if image.dtype != np.uint8:
        raise InputError(path, f"colour image must be 8-bit, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


PREVIEW_JPEG_QUALITY = 90


def encode_jpeg(rgb: np.ndarray, quality: int = PREVIEW_JPEG_QUALITY) -> bytes:
    """JPEG bytes of an RGB uint8 image (H, W, 3): for pictures people look at, not data."""
    ok, buffer = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for an array of shape {rgb.shape}")
    return buffer.tobytes()


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8/uint16 image (H, W) or (H, W, C); 3 channels are RGB, 4 RGBA.

    8-bit colour is written by fpng (lossless like any PNG; measured about 7x faster than
    OpenCV on a 640x480 composite, files about 15% larger); grey (depth, instance maps, masks)
    by grey_png (about 2.5x faster than OpenCV on a 640x480 depth map, files about 2% larger);
    the rest and, where fpng or isal are not installed, everything by OpenCV. The pixels
    decoded are the same either way.
    """
    channels = image.shape[2] if image.ndim == 3 else 1
    if image.dtype.kind != "u" or image.dtype.itemsize not in (1, 2) or image.ndim not in (2, 3):
        raise ValueError(
            f"PNG images are uint8 or uint16 (H, W) or (H, W, C), got {image.dtype} {image.shape}"
        )
    if channels not in (1, 3, 4) or not image.size:
        raise ValueError(f"PNG images have 1, 3 or 4 channels and some pixels, got shape {image.shape}")
    colour = channels in (3, 4)
    if fpng is not None and colour and image.dtype.itemsize == 1:
        return fpng.from_ndarray(np.ascontiguousarray(image))
    if isal_zlib is not None and image.ndim == 2:
        return grey_png(image)
    if colour:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR if image.shape[2] == 3 else cv2.COLOR_RGBA2BGRA)
    ok, buffer = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError(f"PNG encoding failed for an array of shape {image.shape}")
    return buffer.tobytes()


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
GREY_PNG_LEVEL = 2
"""ISA-L's deflate level for grey PNGs (0-3): 2 is within 0.2 ms of 0 and 1 on a 640x480 depth map
and its files about 12% smaller than 0's."""


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def grey_png(image: np.ndarray) -> bytes:
    """PNG bytes of a non-empty grey uint8/uint16 image (H, W): every row Sub-filtered (each byte
    less the one a pixel before it, as the PNG standard defines), deflated by ISA-L (the isal
    package), in one IDAT chunk."""
    if image.ndim != 2 or image.dtype.kind != "u" or image.dtype.itemsize not in (1, 2) or not image.size:
        raise ValueError(f"grey PNGs are non-empty uint8/uint16 (H, W), got {image.dtype} {image.shape}")
    height, width = image.shape
    size = image.dtype.itemsize
    rows = np.ascontiguousarray(image, dtype=f">u{size}").view(np.uint8).reshape(height, width * size)
    filtered = np.empty((height, width * size + 1), np.uint8)
    filtered[:, 0] = 1  # the Sub filter
    filtered[:, 1 : size + 1] = rows[:, :size]
    np.subtract(rows[:, size:], rows[:, :-size], out=filtered[:, size + 1 :])
    header = struct.pack(">IIBBBBB", width, height, 8 * size, 0, 0, 0, 0)  # grey, no interlace
    return (
        PNG_SIGNATURE
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", isal_zlib.compress(filtered.tobytes(), GREY_PNG_LEVEL))
        + _png_chunk(b"IEND", b"")
    )
