"""Procedural drawing for the built-in object library's textures (RGB uint8 images, drawn
upright with OpenCV): colours, canvases, sensor-like grain, fitted text and starbursts."""

from __future__ import annotations

import cv2
import numpy as np

from scene3d.store.cache import cache_key, cached_arrays

RGB = tuple[int, int, int]
WHITE: RGB = (255, 255, 255)
INK: RGB = (28, 28, 34)


def mix_colours(a: RGB, b: RGB, t: float) -> RGB:
    """The colour a fraction ``t`` of the way from ``a`` to ``b``."""
    return tuple(round(x + (y - x) * t) for x, y in zip(a, b, strict=True))


def canvas(height_px: int, width_px: int, colour: RGB) -> np.ndarray:
    """An RGB uint8 (height, width, 3) image filled with ``colour``."""
    return np.full((height_px, width_px, 3), colour, dtype=np.uint8)


def add_grain(image: np.ndarray, seed: int, sigma: float) -> np.ndarray:
    """``image`` (H, W, 3) uint8 with Gaussian per-pixel luminance noise of ``sigma`` levels drawn
    by ``numpy.random.default_rng(seed)``. Kept in the cache (scene3d.store.cache, by the image's
    bytes, the seed, sigma and numpy's version): drawing a million normals per texture was most
    of the time the library objects took to make."""

    def grained() -> dict[str, np.ndarray]:
        noisy = image.astype(np.float64)
        noisy += np.random.default_rng(seed).normal(0.0, sigma, image.shape[:2])[..., None]
        return {"texture": np.clip(noisy, 0, 255, out=noisy).astype(np.uint8)}

    key = cache_key(
        "grain",
        np.ascontiguousarray(image).tobytes(),
        str(image.shape),
        str(seed),
        repr(sigma),
        np.__version__,
    )
    found = cached_arrays(
        "textures",
        key,
        ("texture",),
        grained,
        lambda arrays: arrays["texture"].shape == image.shape and arrays["texture"].dtype == np.uint8,
    )
    return found["texture"]


def put_text(
    image: np.ndarray,
    text: str,
    centre_px: tuple[float, float],
    box_px: tuple[float, float],
    colour: RGB,
    outline: RGB | None = None,
    weight: float = 2.0,
) -> None:
    """Draw ``text`` centred on ``centre_px`` (x, y), as large as fits ``box_px`` (width, height).

    ``weight`` is the stroke thickness per unit of font scale; ``outline`` draws a border.
    """
    font = cv2.FONT_HERSHEY_DUPLEX
    (width, height), _ = cv2.getTextSize(text, font, 1.0, 1)
    scale = min(box_px[0] / width, box_px[1] / height)
    thickness = max(1, round(weight * scale))
    origin = (round(centre_px[0] - scale * width / 2), round(centre_px[1] + scale * height / 2))
    if outline is not None:
        cv2.putText(image, text, origin, font, scale, outline, thickness + max(2, thickness), cv2.LINE_AA)
    cv2.putText(image, text, origin, font, scale, colour, thickness, cv2.LINE_AA)


def text_lines(image: np.ndarray, lines: list[str], box_px: tuple[int, int, int, int], colour: RGB) -> None:
    """Left-aligned small print: ``lines`` spread down the rectangle ``box_px`` = (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = box_px
    pitch = (y1 - y0) / len(lines)
    widest = max(cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)[0][0] for line in lines)
    scale = min(0.6 * pitch / 22.0, (x1 - x0) / widest)
    for row, line in enumerate(lines):
        origin = (x0, round(y0 + (row + 0.75) * pitch))
        cv2.putText(image, line, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def starburst(image: np.ndarray, centre_px: tuple[float, float], radius_px: float, colour: RGB) -> None:
    """A filled 14-point starburst."""
    angle = np.linspace(0.0, 2.0 * np.pi, 28, endpoint=False)
    radius = np.where(np.arange(28) % 2 == 0, radius_px, 0.78 * radius_px)
    points = np.stack([centre_px[0] + radius * np.cos(angle), centre_px[1] + radius * np.sin(angle)], axis=1)
    cv2.fillPoly(image, [np.round(points).astype(np.int32)], colour, cv2.LINE_AA)


def sunburst(image: np.ndarray, centre_px: tuple[float, float], colour: RGB, rays: int = 16) -> None:
    """Alternate wedges of ``colour`` radiating from ``centre_px`` to beyond the image's edges."""
    reach = 2.0 * max(image.shape[:2])
    edges = np.linspace(0.0, 2.0 * np.pi, 2 * rays + 1)
    for start, stop in zip(edges[:-1:2], edges[1::2], strict=True):
        points = [centre_px] + [
            (centre_px[0] + reach * np.cos(a), centre_px[1] + reach * np.sin(a)) for a in (start, stop)
        ]
        cv2.fillPoly(image, [np.round(points).astype(np.int32)], colour, cv2.LINE_AA)
