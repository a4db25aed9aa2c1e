"""Per-object annotations from the exclusive instance map and each object's own render.

Boxes are ``(x, y, width, height)`` in pixels, COCO style: the tight box of a mask
spans its leftmost to rightmost pixel, so ``width = x_max - x_min + 1``. Amodal
quantities come from the object rendered alone on a canvas that holds its whole
projection, beyond the image too, so the part cut off by the image border still counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_VISIB_FRACT = 0.1
"""The one visibility rule: an object less visible than this share is neither required nor
penalised when scored (BOP's 2D detection rule; written as ``ignore`` and ``iscrowd`` in COCO,
read so from BOP test sets), and the compositor re-draws such objects by default
(CompositeParams.min_visible)."""


@dataclass(frozen=True, eq=False)
class Annotation:
    """Ground truth for one placed object in one composite.

    Attributes:
        instance_id: value of this object in the instance map (1-based).
        asset_name, category: what the object is.
        mask: boolean (H, W) visible pixels.
        amodal_mask: boolean (H, W) pixels of the full silhouette inside the image.
        bbox_xywh: tight box of ``mask``.
        amodal_bbox_xywh: tight box of the full silhouette, in image coordinates
            (may extend beyond the image when the object is truncated).
        px_count_visib: visible pixels.
        px_count_all: pixels of the full silhouette, including any off-image part.
        visib_fract: ``px_count_visib / px_count_all``.
        truncation: share of the full silhouette outside the image (0 = wholly in view).
        rotation: 3x3 camera-from-object rotation.
        translation_m: (3,) camera-frame position of the object origin (base centre), metres.
    """

    instance_id: int
    asset_name: str
    category: str
    mask: np.ndarray
    amodal_mask: np.ndarray
    bbox_xywh: tuple[int, int, int, int]
    amodal_bbox_xywh: tuple[int, int, int, int]
    px_count_visib: int
    px_count_all: int
    visib_fract: float
    truncation: float
    rotation: np.ndarray
    translation_m: np.ndarray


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


def visibility_fraction(px_count_visib: int, px_count_all: int) -> float:
    """Visible share of an object's full silhouette (0 for an empty silhouette)."""
    return px_count_visib / px_count_all if px_count_all else 0.0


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


def annotate(
    instances: np.ndarray,
    silhouettes: list[Silhouette],
    names: list[tuple[str, str]],
    poses: list[np.ndarray],
) -> list[Annotation]:
    """Annotations for every object with at least one visible pixel.

    Args:
        instances: exclusive instance map (H, W), object k at value k + 1.
        silhouettes: each object's full projection.
        names: (asset name, category) per object.
        poses: 4x4 camera-from-object pose per object.
    """
    annotations = []
    for index, (whole, (name, category), pose) in enumerate(zip(silhouettes, names, poses, strict=True)):
        box = image_part(whole.bbox_xywh, instances.shape)  # all the object's pixels in the image
        mine = instances[box] == index + 1
        visible = int(np.count_nonzero(mine))
        if visible == 0:
            continue
        mask = np.zeros(instances.shape, bool)
        mask[box] = mine
        annotations.append(
            Annotation(
                instance_id=index + 1,
                asset_name=name,
                category=category,
                mask=mask,
                amodal_mask=whole.mask,
                bbox_xywh=tight_box(mine, (-box[1].start, -box[0].start)),
                amodal_bbox_xywh=whole.bbox_xywh,
                px_count_visib=visible,
                px_count_all=whole.px_count_all,
                visib_fract=visibility_fraction(visible, whole.px_count_all),
                truncation=1.0
                - visibility_fraction(int(np.count_nonzero(whole.mask[box])), whole.px_count_all),
                rotation=pose[:3, :3].copy(),
                translation_m=pose[:3, 3].copy(),
            )
        )
    return annotations
