"""Boolean masks and the canvases objects are rendered on: tight boxes, the part of a canvas
inside the image, overlaps, and an object's full silhouette before any occlusion.

Boxes are ``(x, y, width, height)`` in pixels, COCO style (``width = x_max - x_min + 1``); a
canvas's top-left pixel sits at the image's pixel ``origin_xy`` (x, y) and may reach beyond it.
Shared by the stages that render (scene3d.render), compose, match appearance and annotate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def mask_region(mask: np.ndarray) -> tuple[slice, slice] | None:
    """The rows and columns of the tight box of a boolean mask (H, W, ...), None if it is empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def tight_box(mask: np.ndarray, offset_xy: tuple[int, int] = (0, 0)) -> tuple[int, int, int, int]:
    """Tight (x, y, w, h) box of a non-empty boolean mask, shifted by ``-offset_xy``."""
    region = mask_region(mask)
    if region is None:
        raise ValueError("tight_box of an empty mask")
    rows, cols = region
    x0, y0 = cols.start - offset_xy[0], rows.start - offset_xy[1]
    return x0, y0, cols.stop - cols.start, rows.stop - rows.start


def image_part(box_xywh: tuple[int, int, int, int], image_shape: tuple[int, ...]) -> tuple[slice, slice]:
    """The rows and columns of an image of ``image_shape`` (H, W, ...) that a box (x, y, w, h)
    covers (empty slices for a box wholly outside it)."""
    x, y, w, h = box_xywh
    top, left = min(max(y, 0), image_shape[0]), min(max(x, 0), image_shape[1])
    return slice(top, max(top, min(y + h, image_shape[0]))), slice(
        left, max(left, min(x + w, image_shape[1]))
    )


def canvas_part(
    origin_xy: tuple[int, int], canvas_shape: tuple[int, ...], image_shape: tuple[int, ...]
) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """Where a canvas of ``canvas_shape`` (h, w, ...) whose top-left pixel is the image's pixel
    ``origin_xy`` (x, y) overlaps the image: those rows and columns of the image, and of the
    canvas (both empty where it lies wholly outside)."""
    x0, y0 = origin_xy
    rows, cols = image_part((x0, y0, canvas_shape[1], canvas_shape[0]), image_shape)
    return (rows, cols), (slice(rows.start - y0, rows.stop - y0), slice(cols.start - x0, cols.stop - x0))


def overlap_share(a: np.ndarray, b: np.ndarray) -> float:
    """``|a & b| / min(|a|, |b|)`` of two boolean masks (0 when either is empty), as in RSS 2017."""
    smaller = min(int(a.sum()), int(b.sum()))
    return float((a & b).sum()) / smaller if smaller else 0.0


@dataclass(frozen=True, eq=False)
class Silhouette:
    """An object's full projection before any occlusion.

    Attributes:
        mask: boolean (H, W) part of it inside the image.
        px_count_all: its pixels, including those beyond the image border.
        bbox_xywh: tight box of all of it in image coordinates (may extend beyond the image).
    """

    mask: np.ndarray
    px_count_all: int
    bbox_xywh: tuple[int, int, int, int]


def silhouette(
    canvas_mask: np.ndarray, origin_xy: tuple[int, int], image_shape: tuple[int, int]
) -> Silhouette:
    """The Silhouette of a mask rendered on a canvas whose top-left pixel is the image's
    pixel ``origin_xy`` (x, y; the canvas may reach beyond the image of ``image_shape`` (H, W))."""
    x0, y0 = origin_xy
    whole = int(canvas_mask.sum())
    box = tight_box(canvas_mask, (-x0, -y0)) if whole else (0, 0, 0, 0)
    return Silhouette(paste_window(canvas_mask, origin_xy, image_shape), whole, box)


def paste_window(canvas: np.ndarray, origin_xy: tuple[int, int], image_shape: tuple[int, int]) -> np.ndarray:
    """An image-sized array (H, W, ...) of zeros holding the part of ``canvas`` inside the image,
    the canvas's top-left pixel at the image's pixel ``origin_xy`` (x, y)."""
    out = np.zeros((*image_shape, *canvas.shape[2:]), canvas.dtype)
    in_image, in_canvas = canvas_part(origin_xy, canvas.shape, image_shape)
    out[in_image] = canvas[in_canvas]
    return out
