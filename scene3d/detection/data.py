"""Detection datasets: COCO folders read at their own resolution, and the training augmentation.

A dataset is a COCO folder (``coco.json`` beside the images it names), scene3d's or a user's,
or a BOP test split read as one (scene3d.io.bop: no conversion step).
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
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from scene3d.detection.backends import Batch
from scene3d.detection.params import AugmentParams
from scene3d.errors import InputError, excerpt
from scene3d.io.bop import is_bop_folder, read_bop_test
from scene3d.io.files import read_json_object
from scene3d.io.images import read_rgb
from scene3d.masks import tight_box

PAD_GREY = 114
"""Colour of the canvas beyond an image's border in a training crop."""


def load_coco(folder: Path) -> COCO:
    """pycocotools' COCO of ``folder/coco.json`` (quietly), or, for a BOP scene, split or dataset
    folder without one, of the dataset scene3d.io.bop.read_bop_test builds from it (file names
    relative to ``folder``); either way checked by check_coco. InputError if neither is there
    or it is broken."""
    path = Path(folder) / "coco.json"
    if not path.is_file():
        if is_bop_folder(folder):
            return _indexed(check_coco(read_bop_test(folder), Path(folder)))
        if path.is_dir():
            raise InputError(path, "is a folder, not a COCO annotation file")
        raise InputError(folder, "has no coco.json (not a COCO dataset folder) nor a BOP scene_gt_info.json")
    dataset = read_json_object(path)  # bounded in size and nesting, a key given twice refused
    return _indexed(check_coco(dataset, path))


def _indexed(dataset: dict) -> COCO:
    """pycocotools' COCO of a checked dataset dict, its index built quietly."""
    coco = COCO()
    coco.dataset = dataset
    with contextlib.redirect_stdout(io.StringIO()):
        coco.createIndex()
    return coco


_NOTED: set[tuple[str, str]] = set()
"""The notes check_coco has printed in this process (each once, however often a set is read)."""


def _note(where: Path, text: str) -> None:
    if (str(where), text) not in _NOTED:
        _NOTED.add((str(where), text))
        print(f"scene3d: note: {where}: {text}", file=sys.stderr)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _entries(dataset: dict, key: str, where: Path) -> list[dict]:
    entries = dataset.get(key)
    if not isinstance(entries, list):
        raise InputError(
            where,
            f"has no {key!r} list (a COCO file needs 'images', 'annotations' and 'categories' lists)"
            if entries is None
            else f"{key!r} must be a list, got {excerpt(entries)}",
        )
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise InputError(where, f"{key}[{index}] must be an object, got {excerpt(entry)}")
    return entries


def _ids(entries: list[dict], key: str, where: Path) -> set[int]:
    """The integer ``id`` of every entry, each once; InputError naming the first bad one."""
    ids: set[int] = set()
    for index, entry in enumerate(entries):
        value = entry.get("id")
        if not _is_int(value):
            got = "none" if value is None else excerpt(value)
            raise InputError(where, f"{key}[{index}] has no integer 'id' (got {got})")
        if value in ids:
            raise InputError(where, f"{key}[{index}] has the id {value} of an earlier entry")
        ids.add(value)
    return ids


def image_files(coco: COCO, folder: Path) -> dict[int, Path]:
    """The file of every image of a checked COCO dataset of ``folder``, by image id; InputError
    naming the annotation file and the image if one is missing (before any is read)."""
    where = Path(folder) / "coco.json" if (Path(folder) / "coco.json").is_file() else Path(folder)
    files = {}
    for image in coco.loadImgs(sorted(coco.getImgIds())):
        path = Path(folder) / image["file_name"]
        if not path.is_file():
            missing = "is a folder, not an image" if path.is_dir() else "is missing"
            raise InputError(where, f"the image file {image['file_name']} of image {image['id']} {missing}")
        files[image["id"]] = path
    return files


def check_coco(dataset: dict, where: Path) -> dict:
    """The detection dataset ``dataset`` (read from ``where``) checked,
    with the boxes that cannot be scored or trained on left out and counted in a note.

    One-line InputError naming ``where``: a missing or non-list ``images``, ``annotations`` or
    ``categories``; an entry without an integer ``id`` (or with one taken); a category without
    a name; an image without ``file_name`` (image_files checks the files); an annotation without
    ``image_id``, ``category_id`` or ``bbox``, naming an image or category not in the file, or
    whose bbox is not 4 finite numbers. Left out, with a note on stderr saying how many: boxes
    with a negative width or height, and objects (not ignore regions) with a zero one (ignore
    regions of no size match nothing and are kept, as scene3d.io.bop writes them). An
    annotation without ``area`` gets its box's (a note says how many)."""
    images = _entries(dataset, "images", where)
    annotations = _entries(dataset, "annotations", where)
    categories = _entries(dataset, "categories", where)
    category_ids = _ids(categories, "categories", where)
    for index, category in enumerate(categories):
        if not isinstance(category.get("name"), str) or not category["name"]:
            raise InputError(where, f"categories[{index}] has no 'name'")
    image_ids = _ids(images, "images", where)
    for index, image in enumerate(images):
        name = image.get("file_name")
        if not isinstance(name, str) or not name or "\0" in name:
            raise InputError(where, f"images[{index}] (id {image['id']}) has no 'file_name'")
    _ids(annotations, "annotations", where)
    kept, negative, flat, no_area = [], 0, 0, 0
    for index, annotation in enumerate(annotations):
        named = f"annotations[{index}] (id {annotation['id']})"
        for key, known in (("image_id", image_ids), ("category_id", category_ids)):
            value = annotation.get(key)
            if value is None:
                raise InputError(where, f"{named} has no {key!r}")
            if value not in known or not _is_int(value):
                raise InputError(
                    where, f"{named}: {key} {excerpt(value)} is not among the file's {key[:-3]}s"
                )
        box = annotation.get("bbox")
        if box is None:
            raise InputError(where, f"{named} has no 'bbox'")
        if (
            not isinstance(box, list)
            or len(box) != 4
            or not all(_is_number(v) and math.isfinite(v) for v in box)
        ):
            raise InputError(
                where, f"{named}: bbox must be 4 finite numbers [x, y, w, h], got {excerpt(box)}"
            )
        ignore = bool(annotation.get("iscrowd") or annotation.get("ignore"))
        if box[2] < 0 or box[3] < 0:
            negative += 1
            continue
        if not ignore and (box[2] == 0 or box[3] == 0):
            flat += 1
            continue
        if not _is_number(annotation.get("area")):
            annotation = {**annotation, "area": float(box[2] * box[3])}
            no_area += 1
        kept.append(annotation)
    if negative:
        _note(where, f"{negative} box(es) with a negative width or height left out")
    if flat:
        _note(where, f"{flat} object box(es) of zero width or height left out")
    if no_area:
        _note(where, f"{no_area} annotation(s) without an 'area' given their box's")
    return {**dataset, "annotations": kept} if len(kept) < len(annotations) or no_area else dataset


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
    files = image_files(coco, folder)
    for image in coco.loadImgs(sorted(coco.getImgIds())):
        rgb = read_rgb(files[image["id"]])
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
    scale = params.resolution * float(rng.uniform(*params.scale))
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
    """float32 (H, W, 3) in [0, 1]: uint8 ``rgb`` with brightness, contrast, saturation and noise
    jitter, then (where the params ask for them) a hue turn and a blur."""
    brightness = float(rng.uniform(1 - params.brightness, 1 + params.brightness))
    contrast = float(rng.uniform(1 - params.contrast, 1 + params.contrast))
    saturation = float(rng.uniform(1 - params.saturation, 1 + params.saturation))
    sigma = float(rng.uniform(0.0, params.noise_sigma))
    image = rgb.astype(np.float32) * (brightness / 255.0)
    image = image * contrast + (1 - contrast) * float(image.mean())
    grey = image.mean(axis=2, keepdims=True)
    image = image * saturation + grey * (1 - saturation)
    if params.hue > 0:
        image = image @ hue_rotation(float(rng.uniform(-params.hue, params.hue))).T
    if params.blur_sigma > 0:
        blur = float(rng.uniform(0.0, params.blur_sigma))
        if blur > 0.1:
            image = cv2.GaussianBlur(image, (0, 0), blur)
    image += rng.standard_normal(image.shape, dtype=np.float32) * sigma
    return np.clip(image, 0.0, 1.0, out=image)


def hue_rotation(degrees: float) -> np.ndarray:
    """The float32 (3, 3) matrix turning RGB colours by ``degrees`` about the grey axis (greys
    and each colour's mean stay as they are)."""
    axis = np.full(3, 1 / np.sqrt(3))
    cos, sin = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return (cos * np.eye(3) + sin * cross + (1 - cos) * np.outer(axis, axis)).astype(np.float32)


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
