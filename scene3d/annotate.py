"""Per-object annotations from the exclusive instance map and each object's own render.

Boxes are ``(x, y, width, height)`` in pixels, COCO style: the tight box of a mask
spans its leftmost to rightmost pixel, so ``width = x_max - x_min + 1``. Amodal
quantities come from the object rendered alone on a canvas that holds its whole
projection, beyond the image too, so the part cut off by the image border still counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scene3d.masks import Silhouette, image_part, tight_box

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


def visibility_fraction(px_count_visib: int, px_count_all: int) -> float:
    """Visible share of an object's full silhouette (0 for an empty silhouette)."""
    return px_count_visib / px_count_all if px_count_all else 0.0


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
