"""Detection datasets: COCO folders read at their own resolution, and the training augmentation.

A dataset is a COCO folder (``coco.json`` beside the images it names), scene3d's or a user's.
Categories are matched by name. Annotations with ``iscrowd`` or ``ignore`` (scene3d flags
objects under 10% visible so) are kept as ignore regions: neither objects nor background.

Training samples are drawn from full-resolution images: a random scale (``AugmentParams.scale``,
about 0.7-1.4), a crop of the network's input size (centred, most of the time, so that it holds
a random object's centre), a horizontal flip, colour and noise jitter. Boxes stay tight: an
object's box after the transform is the tight box of its warped mask (from the COCO
segmentation; boxes are transformed directly only where there is none), and an object cut by
the crop to less than ``min_kept`` of itself becomes an ignore region.

Conventions: pixel centres at integer coordinates; boxes (x, y, w, h) COCO style; a
:class:`Transform` maps input pixel (x, y) to output pixel (s (x - x0), s (y - y0)), mirrored
as u -> W - 1 - u when flipped.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from scene3d.annotate import tight_box
from scene3d.detection.backends import Batch
from scene3d.detection.params import AugmentParams
from scene3d.errors import InputError
from scene3d.io.images import read_rgb

PAD_GREY = 114
"""Colour of the canvas beyond an image's border in a training crop."""


def load_coco(folder: Path) -> COCO:
    """pycocotools' COCO of ``folder/coco.json`` (quietly); InputError if it is missing or broken."""
    path = Path(folder) / "coco.json"
    if not path.is_file():
        raise InputError(folder, "has no coco.json (not a COCO dataset folder)")
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            return COCO(str(path))
    except (ValueError, KeyError, TypeError, json.JSONDecodeError) as error:
        raise InputError(path, f"is not a COCO annotation file ({error})") from None


@dataclass(frozen=True, eq=False)
class LabelledObject:
    """One annotation of a training image.

    Attributes:
        label: index into the dataset's categories.
        box_xywh: (4,) float64 box in image pixels.
        rle: its mask as COCO compressed RLE (image-sized), or None without segmentation.
        ignore: an ignore region (crowd, or too hidden to count), not an object to detect.
    """

    label: int
    box_xywh: np.ndarray
    rle: dict | None
    ignore: bool


@dataclass(frozen=True, eq=False)
class DetectionImage:
    """A training image at its own resolution, uint8 (H, W, 3) RGB, and its annotations."""

    rgb: np.ndarray
    objects: tuple[LabelledObject, ...]


@dataclass(frozen=True, eq=False)
class DetectionSet:
    """Training images and the category names their labels index."""

    images: tuple[DetectionImage, ...]
    categories: tuple[str, ...]


def _rle(coco: COCO, annotation: dict) -> dict | None:
    if not annotation.get("segmentation"):
        return None
    try:
        return coco.annToRLE(annotation)
    except (KeyError, TypeError, ValueError, IndexError):
        raise InputError(
            f"annotation {annotation.get('id')}", "has a segmentation pycocotools cannot read"
        ) from None


def read_detection_set(folder: Path, categories: tuple[str, ...]) -> DetectionSet:
    """The images of a COCO folder and their annotations of ``categories`` (others are left out)."""
    coco = load_coco(folder)
    by_name = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    index = {by_name[name]: i for i, name in enumerate(categories) if name in by_name}
    images = []
    for image in coco.loadImgs(sorted(coco.getImgIds())):
        rgb = read_rgb(Path(folder) / image["file_name"])
        objects = tuple(
            LabelledObject(
                index[a["category_id"]],
                np.asarray(a["bbox"], np.float64),
                _rle(coco, a),
                bool(a.get("iscrowd") or a.get("ignore")),
            )
            for a in coco.loadAnns(coco.getAnnIds(imgIds=image["id"]))
            if a["category_id"] in index
        )
        images.append(DetectionImage(rgb, objects))
    return DetectionSet(tuple(images), categories)


def dataset_categories(folders: list[Path]) -> tuple[str, ...]:
    """The sorted union of the category names of COCO folders."""
    names: set[str] = set()
    for folder in folders:
        coco = load_coco(folder)
        names.update(c["name"] for c in coco.loadCats(coco.getCatIds()))
    return tuple(sorted(names))


def concatenate(sets: list[DetectionSet]) -> DetectionSet:
    """One DetectionSet of several with the same categories."""
    return DetectionSet(tuple(image for s in sets for image in s.images), sets[0].categories)


def subset(data: DetectionSet, percent: float, seed: int) -> DetectionSet:
    """``percent``% of the images (at least one), drawn without replacement with ``seed``."""
    count = max(1, int(np.ceil(len(data.images) * percent / 100.0)))
    picks = np.sort(np.random.default_rng(seed).permutation(len(data.images))[:count])
    return DetectionSet(tuple(data.images[i] for i in picks), data.categories)


@dataclass(frozen=True)
class Transform:
    """A scale, crop and flip: input pixel (x, y) -> output (s (x - x0), s (y - y0)) on an output
    of ``size`` (width, height), mirrored (u -> width - 1 - u) if ``flip``."""

    scale: float
    x0: float
    y0: float
    flip: bool
    size: tuple[int, int]

    @property
    def matrix(self) -> np.ndarray:
        """The 2x3 affine matrix from input to output pixel coordinates (cv2.warpAffine's)."""
        s = self.scale
        matrix = np.array([[s, 0.0, -s * self.x0], [0.0, s, -s * self.y0]])
        if self.flip:
            matrix[0] = [-s, 0.0, self.size[0] - 1 + s * self.x0]
        return matrix

    def warp(self, image: np.ndarray, nearest: bool = False, border: int = 0) -> np.ndarray:
        """``image`` (H, W[, C]) seen through the transform."""
        flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.warpAffine(
            image, self.matrix, self.size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=border
        )


def _window_start(centre: float, window: float, extent: float, rng: np.random.Generator) -> float:
    """A crop start (input pixels) holding ``centre`` in the middle 80% of a ``window`` wide crop,
    kept inside an image ``extent`` wide where it can be."""
    low, high = centre - 0.9 * window, centre - 0.1 * window
    inside_low, inside_high = min(0.0, extent - window), max(0.0, extent - window)
    low, high = (
        (max(low, inside_low), min(high, inside_high))
        if max(low, inside_low) <= min(high, inside_high)
        else (low, high)
    )
    return float(rng.uniform(low, high))


def draw_transform(
    image_hw: tuple[int, int],
    objects: tuple[LabelledObject, ...],
    rng: np.random.Generator,
    params: AugmentParams,
) -> Transform:
    """A random training Transform of an image of ``image_hw`` (see the module docstring)."""
    scale = float(rng.uniform(*params.scale))
    window_w, window_h = params.input_size[0] / scale, params.input_size[1] / scale
    height, width = image_hw
    targets = [o for o in objects if not o.ignore]
    if targets and rng.random() < params.object_centred:
        x, y, w, h = targets[int(rng.integers(len(targets)))].box_xywh
        x0 = _window_start(x + w / 2, window_w, width, rng)
        y0 = _window_start(y + h / 2, window_h, height, rng)
    else:
        x0 = float(rng.uniform(min(0.0, width - window_w), max(0.0, width - window_w)))
        y0 = float(rng.uniform(min(0.0, height - window_h), max(0.0, height - window_h)))
    flip = params.flip and bool(rng.random() < 0.5)
    return Transform(scale, x0, y0, flip, params.input_size)


def transform_objects(
    objects: tuple[LabelledObject, ...], transform: Transform, min_kept: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Boxes (K, 4) and labels (K,) of the objects in the transformed image, and the ignore
    regions (M, 4) with their labels (M,): ignore annotations, and objects cut to less than
    ``min_kept`` of their scaled area. Boxes are the tight boxes of the warped masks."""
    boxes, labels, ignore_boxes, ignore_labels = [], [], [], []
    out_w, out_h = transform.size
    for item in objects:
        if item.rle is not None:
            mask = mask_utils.decode(item.rle)
            warped = transform.warp(mask, nearest=True)
            if not warped.any():
                continue
            box = np.array(tight_box(warped > 0), np.float64)
            kept = np.count_nonzero(warped) / max(transform.scale**2 * np.count_nonzero(mask), 1e-9)
        else:
            x, y, w, h = item.box_xywh
            corners = np.array([[x, y, 1.0], [x + w, y + h, 1.0]]) @ transform.matrix.T
            low = np.clip(corners.min(axis=0), 0, [out_w, out_h])
            high = np.clip(corners.max(axis=0), 0, [out_w, out_h])
            if np.any(high - low <= 0):
                continue
            box = np.array([*low, *(high - low)])
            kept = box[2] * box[3] / max(transform.scale**2 * w * h, 1e-9)
        if item.ignore or kept < min_kept:
            ignore_boxes.append(box)
            ignore_labels.append(item.label)
        else:
            boxes.append(box)
            labels.append(item.label)

    def stacked(values: list[np.ndarray]) -> np.ndarray:
        return np.array(values, np.float64).reshape(-1, 4)

    return (
        stacked(boxes),
        np.array(labels, np.int64),
        stacked(ignore_boxes),
        np.array(ignore_labels, np.int64),
    )


def jitter_colour(rgb: np.ndarray, rng: np.random.Generator, params: AugmentParams) -> np.ndarray:
    """float32 (H, W, 3) in [0, 1]: uint8 ``rgb`` with brightness, contrast, saturation and noise jitter."""
    brightness = float(rng.uniform(1 - params.brightness, 1 + params.brightness))
    contrast = float(rng.uniform(1 - params.contrast, 1 + params.contrast))
    saturation = float(rng.uniform(1 - params.saturation, 1 + params.saturation))
    sigma = float(rng.uniform(0.0, params.noise_sigma))
    image = rgb.astype(np.float32) * (brightness / 255.0)
    image = image * contrast + (1 - contrast) * float(image.mean())
    grey = image.mean(axis=2, keepdims=True)
    image = image * saturation + grey * (1 - saturation)
    image += rng.standard_normal(image.shape, dtype=np.float32) * sigma
    return np.clip(image, 0.0, 1.0, out=image)


def training_batch(
    data: DetectionSet, picks: np.ndarray, rng: np.random.Generator, params: AugmentParams
) -> Batch:
    """The augmented training Batch of images ``picks`` of ``data``."""
    images, boxes, labels, ignore_boxes, ignore_labels = [], [], [], [], []
    for pick in picks:
        image = data.images[int(pick)]
        transform = draw_transform(image.rgb.shape[:2], image.objects, rng, params)
        images.append(jitter_colour(transform.warp(image.rgb, border=(PAD_GREY,) * 3), rng, params))
        b, lab, ib, il = transform_objects(image.objects, transform, params.min_kept)
        boxes.append(b)
        labels.append(lab)
        ignore_boxes.append(ib)
        ignore_labels.append(il)
    tensor = torch.from_numpy(np.ascontiguousarray(np.stack(images))).permute(0, 3, 1, 2)
    return Batch(tensor, boxes, labels, ignore_boxes, ignore_labels)
