"""Image file reading and PNG encoding, with one clear error per bad file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from scene3d.errors import InputError


def read_image(path: Path) -> np.ndarray:
    """Read an image file unchanged (any bit depth), raising InputError if unreadable."""
    if not path.is_file():
        raise InputError(path, "file not found")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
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
    """PNG bytes of a uint8/uint16 image; 3-channel input is taken as RGB."""
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError(f"PNG encoding failed for an array of shape {image.shape}")
    return buffer.tobytes()
