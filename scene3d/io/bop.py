"""BOP test splits (as the BOP benchmark distributes them) read as COCO detection test sets.

Layout read (any of the three folders may be given)::

    DATASET/                     a dataset root: its test split is read (``test/``, or its
                                 only split folder); ``models/`` and the targets file beside it
      models/obj_NNNNNN.ply      one model per object id (checked when ``models/`` is present)
      test_targets_bop19.json    BOP'19's targets: [{scene_id, im_id, obj_id, inst_count}]
      test/                      a split: one folder per scene
        SSSSSS/                  a scene (its name a number)
          rgb/IIIIII.png         colour images (``.jpg`` also read)
          scene_gt.json          per image id: [{obj_id, cam_R_m2c (3x3 row-major), cam_t_m2c (mm)}]
          scene_gt_info.json     per image id, same order: [{bbox_obj, bbox_visib ([x, y, w, h]
                                 pixels), px_count_*, visib_fract}]
          scene_camera.json      per image id: {cam_K (3x3 row-major, pixels), depth_scale}

The COCO dataset built from it (:func:`read_bop_test`):

- one image per image id of ``scene_gt_info.json``, in (scene, image) order; with a targets
  file (and ``targets``), only the images it names (images it names that the split lacks are
  left out: a split may hold part of a test set). ``id`` = scene number * 1,000,000 + image id;
  ``file_name`` relative to the folder given (``test/000002/rgb/000003.png`` from the root,
  ``rgb/000003.png`` from a scene); ``width`` and ``height`` from the image header;
  ``scene_id`` the scene folder's name (``"000002"``: what evaluation splits match);
  ``bop_scene_id``, ``bop_im_id`` and ``cam_K`` (9 numbers, row-major) kept.
- one annotation per ground-truth object: ``bbox`` = ``bbox_visib``, ``area`` = w * h (pixels),
  ``category_id`` = the BOP ``obj_id``; objects under 10% visible (``visib_fract`` < 0.1, BOP's 2D
  detection rule) or with an empty visible box get ``iscrowd`` 1 and ``ignore`` 1: neither
  required nor penalised (COCOeval takes ``iscrowd``). An empty box (BOP writes [-1, -1, -1, -1])
  becomes [0, 0, 0, 0]. Kept as given: ``bbox_visib``, ``bbox_obj``, ``visib_fract``,
  ``px_count_visib``, ``cam_R_m2c``, ``cam_t_m2c``, and ``gt_index`` (the place in the lists).
- one category per object id annotated: ``{"id": obj_id, "name": "obj_NNNNNN"}``.

Bad input is refused with one line naming the file: no ``scene_gt_info.json``; malformed JSON;
an image whose lists differ in length between ``scene_gt.json`` and ``scene_gt_info.json``, or
missing from either, or from ``scene_camera.json`` (no ``cam_K``); an object id without
``models/obj_NNNNNN.ply`` where ``models/`` exists; a visible box reaching outside its image; a
missing or unreadable colour image; a split with no object at least 10% visible ("has no objects
to score").
"""

from __future__ import annotations

import itertools
import math
import warnings
from pathlib import Path

from PIL import Image, UnidentifiedImageError

from scene3d.annotate import MIN_VISIB_FRACT
from scene3d.errors import InputError, excerpt, key_text
from scene3d.io.files import json_bytes, read_json, read_json_object, read_limited, write_member
from scene3d.io.images import MAX_IMAGE_BYTES, check_pixels

IMAGE_ID_STRIDE = 1_000_000
"""A COCO image id is scene number * IMAGE_ID_STRIDE + BOP image id."""
TARGETS_FILE = "test_targets_bop19.json"
"""The targets file read beside the split, when present."""
GT_INFO = "scene_gt_info.json"
RGB_SUFFIXES = (".png", ".jpg")


def category_name(obj_id: int) -> str:
    """The category name of a BOP object id: ``obj_NNNNNN`` (as its model file is named)."""
    return f"obj_{obj_id:06d}"


def _is_scene(folder: Path) -> bool:
    return (folder / GT_INFO).is_file()


def _subfolders(folder: Path) -> list[Path]:
    try:
        return sorted(child for child in folder.iterdir() if child.is_dir())
    except OSError as error:
        raise InputError(folder, f"cannot be read ({error.strerror})") from None


def _scenes_in(folder: Path) -> list[Path]:
    return [child for child in _subfolders(folder) if _is_scene(child)]


def is_bop_folder(folder: Path) -> bool:
    """Whether ``folder`` is a BOP scene, split or dataset root (a ``scene_gt_info.json`` in it,
    in a subfolder, or two levels down)."""
    folder = Path(folder)
    try:
        if not folder.is_dir():
            return False
        if _is_scene(folder):
            return True
        return any(_is_scene(child) or _scenes_in(child) for child in _subfolders(folder))
    except InputError:
        return False


def bop_scenes(folder: Path) -> tuple[list[Path], Path]:
    """The scene folders a BOP folder holds, and its dataset root (where ``models/`` and the
    targets file are looked for): a scene's root is two levels up, a split's its parent.
    InputError if ``folder`` holds no ``scene_gt_info.json`` or a root holds several splits."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such folder" if not folder.exists() else "is not a folder")
    if _is_scene(folder):
        return [folder], folder.parent.parent
    scenes = _scenes_in(folder)
    if scenes:
        return scenes, folder.parent
    splits = {child.name: _scenes_in(child) for child in _subfolders(folder)}
    splits = {name: found for name, found in splits.items() if found}
    if not splits:
        raise InputError(folder, f"has no {GT_INFO} (not a BOP scene, split or dataset folder)")
    if "test" in splits:
        return splits["test"], folder
    if len(splits) == 1:
        return next(iter(splits.values())), folder
    raise InputError(folder, f"holds several BOP splits ({', '.join(splits)}); name one of them")


def _numbers(value: object, count: int) -> list[float] | None:
    """``value`` if it is a list of ``count`` finite numbers, else None."""
    if not isinstance(value, list) or len(value) != count:
        return None
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        return None
    return value


def _image_id(path: Path, key: object) -> int:
    if not (isinstance(key, str) and key.isascii() and key.isdigit() and int(key) < IMAGE_ID_STRIDE):
        raise InputError(path, f"key {key_text(key)} is not an image id (a number below {IMAGE_ID_STRIDE})")
    return int(key)


def _rgb_path(scene: Path, im_id: int) -> Path:
    for suffix in RGB_SUFFIXES:
        path = scene / "rgb" / f"{im_id:06d}{suffix}"
        if path.is_file():
            return path
    raise InputError(
        scene / "rgb" / f"{im_id:06d}.png", f"file not found (the colour image of image {im_id})"
    )


def _image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image file from its header, its chunks checked; InputError if unreadable."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        try:
            with Image.open(path) as image:
                size = image.size
                image.verify()
        except (Image.DecompressionBombWarning, Image.DecompressionBombError):
            raise InputError(path, "image header declares too many pixels") from None
        except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError):
            raise InputError(path, "not a readable image (corrupt or unsupported format)") from None
    check_pixels(path, *size)
    return size


def _targets(root: Path) -> tuple[Path, dict[int, set[int]]] | None:
    """The targets file beside the split and the image ids it names per scene number, if present."""
    path = root / TARGETS_FILE
    if not path.is_file():
        return None
    value = read_json(path)
    wanted: dict[int, set[int]] = {}
    for entry in value if isinstance(value, list) else [None]:
        if not isinstance(entry, dict) or not all(
            isinstance(entry.get(k), int) and not isinstance(entry.get(k), bool)
            for k in ("scene_id", "im_id")
        ):
            raise InputError(path, f"entry {excerpt(entry)} is not a {{scene_id, im_id, ...}} object")
        wanted.setdefault(entry["scene_id"], set()).add(entry["im_id"])
    return path, wanted


def _annotation(where: str, gt: object, info: object, image: dict) -> dict:
    """The COCO annotation (without ids) of one object of an image (``where`` names it)."""
    if not isinstance(gt, dict) or not isinstance(info, dict):
        raise InputError(where, "is not a JSON object in scene_gt.json and scene_gt_info.json")
    obj_id = gt.get("obj_id")
    if not isinstance(obj_id, int) or isinstance(obj_id, bool) or obj_id < 1:
        raise InputError(where, f"obj_id {excerpt(obj_id)} in scene_gt.json is not a positive whole number")
    rotation, translation = _numbers(gt.get("cam_R_m2c"), 9), _numbers(gt.get("cam_t_m2c"), 3)
    if rotation is None or translation is None:
        raise InputError(where, "needs cam_R_m2c (9 numbers) and cam_t_m2c (3 numbers) in scene_gt.json")
    box = _numbers(info.get("bbox_visib"), 4)
    if box is None:
        raise InputError(where, f"bbox_visib {excerpt(info.get('bbox_visib'))} is not 4 numbers [x, y, w, h]")
    visib = info.get("visib_fract")
    if not isinstance(visib, int | float) or isinstance(visib, bool) or not math.isfinite(visib):
        raise InputError(where, f"visib_fract {excerpt(visib)} is not a number")
    x, y, w, h = box
    empty = w <= 0 or h <= 0
    if not empty and (x < 0 or y < 0 or x + w > image["width"] or y + h > image["height"]):
        raise InputError(
            where, f"bbox_visib {box} reaches outside the {image['width']}x{image['height']} image"
        )
    ignored = empty or visib < MIN_VISIB_FRACT
    annotation = {
        "image_id": image["id"],
        "category_id": obj_id,
        "bbox": [0, 0, 0, 0] if empty else box,
        "area": 0.0 if empty else float(w * h),
        "iscrowd": int(ignored),
        "ignore": int(ignored),
        "bbox_visib": box,
        "visib_fract": visib,
        "cam_R_m2c": rotation,
        "cam_t_m2c": translation,
    }
    for key in ("bbox_obj", "px_count_visib"):
        if key in info:
            annotation[key] = info[key]
    return annotation


def _read_scene(
    scene: Path, number: int, base: Path, wanted: set[int] | None
) -> tuple[list[dict], list[dict]]:
    """The COCO images and annotations (without annotation ids) of scene folder ``scene``
    (scene number ``number``), file names relative to ``base``; only images ``wanted`` if given."""
    info_path, gt_path, camera_path = scene / GT_INFO, scene / "scene_gt.json", scene / "scene_camera.json"
    infos, gts, cameras = (read_json_object(p) for p in (info_path, gt_path, camera_path))
    entries = sorted((_image_id(info_path, key), key) for key in infos)
    for (first, earlier), (second, key) in itertools.pairwise(entries):
        if first == second:
            raise InputError(info_path, f"keys {earlier!r} and {key!r} name the same image {first}")
    images, annotations = [], []
    for im_id, key in entries:
        if wanted is not None and im_id not in wanted:
            continue
        info, gt = infos[key], gts.get(key)
        if gt is None:
            raise InputError(gt_path, f"has no entry for image {key} (scene_gt_info.json has)")
        if not isinstance(info, list) or not isinstance(gt, list):
            raise InputError(info_path, f"image {key}: the objects are not a list here and in scene_gt.json")
        if len(info) != len(gt):
            raise InputError(
                info_path, f"image {key} lists {len(info)} objects, but scene_gt.json lists {len(gt)}"
            )
        camera = cameras.get(key)
        cam_k = _numbers(camera.get("cam_K"), 9) if isinstance(camera, dict) else None
        if cam_k is None:
            raise InputError(camera_path, f"image {key} has no cam_K (9 numbers)")
        rgb = _rgb_path(scene, im_id)
        width, height = _image_size(rgb)
        image = {
            "id": number * IMAGE_ID_STRIDE + im_id,
            "file_name": rgb.relative_to(base).as_posix(),
            "width": width,
            "height": height,
            "scene_id": scene.name,
            "bop_scene_id": number,
            "bop_im_id": im_id,
            "cam_K": cam_k,
        }
        images.append(image)
        for index, (g, i) in enumerate(zip(gt, info, strict=True)):
            annotation = _annotation(f"{info_path}: image {key} object {index}", g, i, image)
            annotations.append({**annotation, "gt_index": index})
    return images, annotations


def read_bop_test(folder: Path, targets: bool = True) -> dict:
    """The COCO dataset dict of a BOP scene, split or dataset folder (see the module docstring);
    with ``targets``, only the images the targets file names when there is one. InputError
    (one line naming the file) for bad input."""
    folder = Path(folder)
    scenes, root = bop_scenes(folder)
    found = _targets(root) if targets else None
    images: list[dict] = []
    annotations: list[dict] = []
    seen: dict[int, Path] = {}
    for scene in scenes:
        if not (scene.name.isascii() and scene.name.isdigit()):
            raise InputError(scene, "is not a BOP scene folder name (a number, e.g. 000002)")
        number = int(scene.name)
        if number in seen:
            raise InputError(scene, f"has the scene number of {seen[number]}")
        seen[number] = scene
        wanted = None if found is None else found[1].get(number, set())
        scene_images, scene_annotations = _read_scene(scene, number, folder, wanted)
        images += scene_images
        annotations += scene_annotations
    if not images:
        if found is not None:
            raise InputError(found[0], f"names none of the images of {folder} (pass all images to read them)")
        raise InputError(folder, f"has no images (its {GT_INFO} lists none)")
    for number, annotation in enumerate(annotations, start=1):
        annotation["id"] = number
    obj_ids = sorted({a["category_id"] for a in annotations})
    models = root / "models"
    if models.is_dir():
        for obj_id in obj_ids:
            model = models / f"{category_name(obj_id)}.ply"
            if not model.is_file():
                raise InputError(model, f"file not found: object {obj_id} is annotated but has no model")
    if not any(not a["iscrowd"] for a in annotations):
        raise InputError(
            folder,
            f"has no objects to score (no ground-truth object is at least {MIN_VISIB_FRACT:.0%} visible)",
        )
    return {
        "info": {"description": f"BOP test split {folder.resolve().name}", "bop_targets": found is not None},
        "images": images,
        "annotations": annotations,
        "categories": [{"id": i, "name": category_name(i), "supercategory": "bop"} for i in obj_ids],
    }


def write_bop_coco(folder: Path, out: Path, targets: bool = True) -> dict:
    """Write the BOP folder ``folder`` as a COCO folder into the (new, empty) folder ``out``:
    ``out/coco.json`` and each colour image copied byte for byte to ``out/images/<file_name>``
    (``file_name`` relative to ``out``). Returns the dataset dict written."""
    dataset = read_bop_test(folder, targets)
    for image in dataset["images"]:
        data = read_limited(Path(folder) / image["file_name"], MAX_IMAGE_BYTES)
        image["file_name"] = f"images/{image['file_name']}"
        write_member(out, image["file_name"], data)
    write_member(out, "coco.json", json_bytes(dataset))
    return dataset
