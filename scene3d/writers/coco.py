"""COCO detection/instance-segmentation JSON with scene3d's extra ground truth.

Standard fields: ``bbox`` is the tight box of the VISIBLE mask, ``segmentation``
its RLE (pycocotools' compressed counts), ``area`` its pixel count. Extra fields
per annotation: ``amodal_bbox`` (tight box of the full silhouette, may extend
beyond the image), ``visib_fract``, ``truncation`` (share of the silhouette outside
the image), ``ignore`` (visib_fract below 0.1; such objects also get ``iscrowd`` 1,
as bop_toolkit's COCO export does), ``px_count_visib``, ``px_count_all``,
``instance_id`` (its value in the instance PNG), ``asset``, and ``pose`` =
``{"R": 3x3 row-major camera-from-object rotation, "t_m": [x, y, z] metres}`` in
the OpenCV camera frame. Images carry ``scene_id``, ``seed``, ``instances_file``
and ``depth_file``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator

import numpy as np
from pycocotools import mask as mask_utils

from scene3d.annotate import Annotation
from scene3d.masks import image_part


def coco_image(index: int, width: int, height: int, scene_id: str, seed: list[int]) -> dict:
    """The COCO image entry of dataset image ``index`` (its files are named by the index)."""
    stem = f"{index:06d}.png"
    return {
        "id": index,
        "file_name": f"images/{stem}",
        "width": width,
        "height": height,
        "scene_id": scene_id,
        "seed": seed,
        "instances_file": f"instances/{stem}",
        "depth_file": f"depth/{stem}",
    }


def encode_rle(mask: np.ndarray, box_xywh: tuple[int, int, int, int] | None = None) -> dict:
    """COCO compressed RLE ``{"size": [H, W], "counts": str}`` of a boolean (H, W) mask, all of
    whose pixels lie in ``box_xywh`` if given (only that part is copied into the column-major
    array pycocotools reads)."""
    if box_xywh is None:
        columns = np.asfortranarray(mask.astype(np.uint8))
    else:
        box = image_part(box_xywh, mask.shape)
        columns = np.zeros(mask.shape, np.uint8, order="F")
        columns[box] = mask[box]
    rle = mask_utils.encode(columns)
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


def coco_annotation(
    annotation: Annotation, annotation_id: int, image_id: int, category_id: int, min_visib_fract: float
) -> dict:
    """The COCO dict of one annotation (see the module docstring for the fields)."""
    ignore = annotation.visib_fract < min_visib_fract
    return {
        "id": annotation_id,
        "image_id": image_id,
        "category_id": category_id,
        "bbox": list(annotation.bbox_xywh),
        "area": annotation.px_count_visib,
        "segmentation": encode_rle(annotation.mask, annotation.bbox_xywh),
        "iscrowd": int(ignore),
        "ignore": ignore,
        "amodal_bbox": list(annotation.amodal_bbox_xywh),
        "visib_fract": round(annotation.visib_fract, 6),
        "truncation": round(annotation.truncation, 6),
        "px_count_visib": annotation.px_count_visib,
        "px_count_all": annotation.px_count_all,
        "instance_id": annotation.instance_id,
        "asset": annotation.asset_name,
        "pose": {
            "R": [round(float(v), 9) for v in annotation.rotation.ravel()],
            "t_m": [round(float(v), 9) for v in annotation.translation_m],
        },
    }


def coco_categories(categories: list[str]) -> list[dict]:
    """COCO category entries, ids from 1 in the order given."""
    return [
        {"id": index + 1, "name": name, "supercategory": "object"} for index, name in enumerate(categories)
    ]


def coco_json_chunks(
    images: Iterable[dict], annotations: Iterable[list[dict]], categories: list[str], description: str
) -> Iterator[bytes]:
    """A whole COCO dataset as JSON bytes (indented as scene3d.io.files.json_bytes would),
    a piece at a time, so a dataset of any size is written without holding it all.

    ``images`` and ``annotations`` are iterated once each; ``annotations`` yields, in the order
    of the images, each image's annotations (from coco_annotation, any ``id``): they are
    numbered from 1 in that order. ``categories`` are names, ids from 1.
    """
    yield b'{\n "info": ' + _json_at({"description": description}, 1) + b',\n "images": '
    yield from _json_list((image for image in images), 1)
    yield b',\n "annotations": '
    numbered = (
        {**annotation, "id": number}
        for number, annotation in enumerate((a for group in annotations for a in group), start=1)
    )
    yield from _json_list(numbered, 1)
    yield b',\n "categories": ' + _json_at(coco_categories(categories), 1) + b"\n}\n"


def _json_at(value: object, depth: int) -> bytes:
    """``value`` as json.dumps(indent=1) writes it ``depth`` levels deep in a document."""
    return json.dumps(value, indent=1).replace("\n", "\n" + " " * depth).encode()


def _json_list(values: Iterable[object], depth: int) -> Iterator[bytes]:
    """A JSON list ``depth`` levels deep, as json.dumps(indent=1) writes it, item by item."""
    inner = " " * (depth + 1)
    first = True
    for value in values:
        yield (b"[\n" if first else b",\n") + inner.encode() + _json_at(value, depth + 1)
        first = False
    yield b"[]" if first else b"\n" + b" " * depth + b"]"
