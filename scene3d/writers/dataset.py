"""The output dataset folder, written one image at a time and then finished.

Layout::

    OUT/images/000000.png      composite colour (8-bit RGB PNG)
    OUT/instances/000000.png   instance map (16-bit PNG; 0 = background, k = instance_id k)
    OUT/depth/000000.png       composite depth (16-bit PNG, millimetres, 0 = no reading)
    OUT/distractors/000000.png with distractors: their visible pixels (8-bit, 255), instances 1..n
    OUT/previews/000000.jpg    composite with boxes, for people (JPEG; unless turned off)
    OUT/records/000000.json    everything the finished files need of image 0 (written last)
    OUT/coco.json              annotations (see scene3d.writers.coco)
    OUT/labels/000000.txt      with "yolo": YOLO labels, and OUT/data.yaml (see scene3d.writers.yolo)
    OUT/voc/000000.xml         with "voc": Pascal VOC annotations (see scene3d.writers.voc)
    OUT/bop/...                with "bop": BOP ground truth (see scene3d.writers.bop)

Every file is written atomically, inside the dataset folder (scene3d.io.files.write_member),
and an image's record only after its other files, so an image is complete when its record
exists; the record names each of its files with its size and SHA-256, so a later check
(RecordFiles.checked) finds an image whose files were deleted or damaged since.
``finish_dataset`` writes the whole-dataset files from the records.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scene3d.annotate import MIN_VISIB_FRACT
from scene3d.composite import Composite
from scene3d.errors import InputError
from scene3d.io.files import file_sha256, json_bytes, member_path, read_json, sha256_hex, write_member
from scene3d.io.images import encode_jpeg, encode_png
from scene3d.objects import ObjectAsset
from scene3d.reports.preview import draw_preview
from scene3d.writers import bop
from scene3d.writers.coco import coco_annotation, coco_image, coco_json_chunks
from scene3d.writers.voc import voc_xml
from scene3d.writers.yolo import yolo_data_yaml, yolo_labels

FORMATS = ("coco", "yolo", "voc", "bop")
"""Annotation formats a dataset can be written in (COCO always is)."""


@dataclass(frozen=True)
class DatasetSpec:
    """What every image of a dataset shares.

    Attributes:
        categories: category names; COCO ids and YOLO classes follow this order.
        assets: asset names; BOP obj_ids follow this order (from 1).
        scenes: scene ids; BOP scene folders follow this order (from 0).
        formats: annotation formats (see FORMATS).
        previews: whether to write ``previews/``.
    """

    categories: tuple[str, ...]
    assets: tuple[str, ...]
    scenes: tuple[str, ...]
    formats: tuple[str, ...] = ("coco",)
    previews: bool = True

    @classmethod
    def for_assets(
        cls,
        assets: list[ObjectAsset],
        scenes: tuple[str, ...],
        formats: tuple[str, ...] = ("coco",),
        previews: bool = True,
    ) -> DatasetSpec:
        """The spec of a dataset of ``assets`` (categories sorted, assets in the order given)."""
        categories = tuple(sorted({a.category for a in assets}))
        return cls(categories, tuple(a.name for a in assets), tuple(scenes), tuple(formats), previews)


def depth_to_mm_png(depth_m: np.ndarray) -> bytes:
    """16-bit PNG bytes of depth in millimetres (0 stays 0; beyond 65.535 m clips)."""
    millimetres = np.asarray(depth_m, dtype=np.float32) * np.float32(1000.0)
    np.rint(millimetres, out=millimetres)
    return encode_png(np.clip(millimetres, 0, 65535, out=millimetres).astype(np.uint16))


def _mask_png(mask: np.ndarray) -> bytes:
    return encode_png(mask.astype(np.uint8) * 255)


def record_name(index: int) -> str:
    """Image ``index``'s record, relative to the dataset folder."""
    return f"records/{index:06d}.json"


def record_path(folder: Path, index: int) -> Path:
    """Where image ``index``'s record lives."""
    return Path(folder) / record_name(index)


RECORD_KEYS = (
    "index",
    "scene_id",
    "seed",
    "objects_placed",
    "shortfall_reason",
    "placement_refusals",
    "coco_image",
    "coco_annotations",
)
"""What every record holds, besides ``files`` (and ``bop`` when the dataset has BOP)."""


@dataclass(frozen=True, eq=False)
class EncodedImage:
    """One image of a dataset, encoded and not yet written.

    Attributes:
        index: the image's number in the dataset.
        files: file contents by path relative to the dataset folder (the record excluded).
        record: what the whole-dataset files need of this image (see finish_dataset).
    """

    index: int
    files: dict[str, bytes]
    record: dict


def encode_image(index: int, composite: Composite, seed: list[int], spec: DatasetSpec) -> EncodedImage:
    """Image ``index`` of a dataset as file contents and its record (nothing is written)."""
    stem = f"{index:06d}"
    h, w = composite.instances.shape
    annotations = list(composite.annotations)
    rgb_png, depth_png = encode_png(composite.rgb), depth_to_mm_png(composite.depth_m)
    files = {
        f"images/{stem}.png": rgb_png,
        f"instances/{stem}.png": encode_png(composite.instances.astype(np.uint16)),
        f"depth/{stem}.png": depth_png,
    }
    if composite.distractors:
        distractor = (composite.instances > 0) & (composite.instances <= composite.distractors)
        files[f"distractors/{stem}.png"] = _mask_png(distractor)
    if spec.previews:
        files[f"previews/{stem}.jpg"] = encode_jpeg(draw_preview(composite.rgb, annotations))
    if "yolo" in spec.formats:
        files[f"labels/{stem}.txt"] = yolo_labels(annotations, list(spec.categories), w, h).encode()
    if "voc" in spec.formats:
        files[f"voc/{stem}.xml"] = voc_xml(f"{stem}.png", annotations, w, h)
    record = {
        "index": index,
        "scene_id": composite.scene_id,
        "seed": seed,
        "objects_placed": len(composite.placements) - composite.distractors,
        "shortfall_reason": composite.shortfall_reason,
        "placement_refusals": composite.placement_refusals,
        **({"distractors_placed": composite.distractors} if composite.distractors else {}),
        **({"light": composite.light.record()} if composite.light is not None else {}),
        "coco_image": coco_image(index, w, h, composite.scene_id, seed),
        "coco_annotations": [
            coco_annotation(a, 0, index, spec.categories.index(a.category) + 1, MIN_VISIB_FRACT)
            for a in annotations
        ],
    }
    if "bop" in spec.formats:
        scene_dir = bop.scene_folder(spec.scenes.index(composite.scene_id))
        files[f"{scene_dir}/rgb/{stem}.png"] = rgb_png
        files[f"{scene_dir}/depth/{stem}.png"] = depth_png
        for number, annotation in enumerate(annotations):
            files[f"{scene_dir}/mask/{stem}_{number:06d}.png"] = _mask_png(annotation.amodal_mask)
            files[f"{scene_dir}/mask_visib/{stem}_{number:06d}.png"] = _mask_png(annotation.mask)
        record["bop"] = {
            "gt": [bop.gt_entry(a, spec.assets.index(a.asset_name) + 1) for a in annotations],
            "gt_info": [bop.gt_info_entry(a, composite.depth_m) for a in annotations],
            "camera": bop.camera_entry(composite.intrinsics),
        }
    record["files"] = {name: {"bytes": len(data), "sha256": sha256_hex(data)} for name, data in files.items()}
    return EncodedImage(index, files, record)


def write_encoded(folder: Path, image: EncodedImage) -> dict:
    """Write an encoded image into a dataset folder, its record last; return the record."""
    for relative, data in image.files.items():
        write_member(folder, relative, data)
    write_member(folder, record_name(image.index), json_bytes(image.record))
    return image.record


def write_image(folder: Path, index: int, composite: Composite, seed: list[int], spec: DatasetSpec) -> dict:
    """Write image ``index`` of a dataset (all its files, the record last) and return its record."""
    return write_encoded(folder, encode_image(index, composite, seed, spec))


class RecordFiles:
    """The records of a dataset folder's images 0..count-1, read from disk on each iteration
    (none held in memory), for finish_dataset over datasets of any size."""

    def __init__(self, folder: Path, count: int) -> None:
        self.folder, self.count = Path(folder), count

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[dict]:
        return (self.read(index) for index in range(self.count))

    def read(self, index: int) -> dict:
        """Image ``index``'s record (InputError naming it if it is not a JSON object)."""
        record = read_json(record_path(self.folder, index))
        if not isinstance(record, dict):
            raise InputError(record_path(self.folder, index), "must hold a JSON object")
        return record

    def checked(self, index: int, bop_records: bool) -> dict | None:
        """Image ``index``'s record if the image is intact: the record reads, has every key
        (``bop`` too with ``bop_records``), and each file it names has the recorded size and
        SHA-256; None otherwise (missing, damaged, or written by an older scene3d). InputError
        if a path on the way is a symbolic link (see scene3d.io.files.member_path)."""
        if not member_path(self.folder, record_name(index)).is_file():
            return None
        try:
            record = self.read(index)
        except InputError:
            return None
        keys = (*RECORD_KEYS, "files", *(("bop",) if bop_records else ()))
        files = record.get("files")
        if (
            record.get("index") != index
            or not all(key in record for key in keys)
            or not isinstance(files, dict)
        ):
            return None
        for name, expected in files.items():
            path = member_path(self.folder, name)
            if (
                not isinstance(expected, dict)
                or not path.is_file()
                or path.stat().st_size != expected.get("bytes")
                or file_sha256(path) != expected.get("sha256")
            ):
                return None
        return record


def finish_dataset(
    folder: Path, records: Iterable[dict], spec: DatasetSpec, assets: list[ObjectAsset], description: str
) -> None:
    """Write the whole-dataset files from every image's record. ``records`` (a list, or
    RecordFiles for large datasets) is iterated more than once; coco.json is streamed."""
    write_member(
        folder,
        "coco.json",
        coco_json_chunks(
            (r["coco_image"] for r in records),
            (r["coco_annotations"] for r in records),
            list(spec.categories),
            description,
        ),
    )
    if "yolo" in spec.formats:
        write_member(folder, "data.yaml", yolo_data_yaml(list(spec.categories)).encode())
    if "bop" in spec.formats:
        _finish_bop(folder, records, spec, assets)


def _finish_bop(folder: Path, records: Iterable[dict], spec: DatasetSpec, assets: list[ObjectAsset]) -> None:
    """The BOP models and, per source scene, scene_gt / scene_gt_info / scene_camera."""
    by_name = {asset.name: asset for asset in assets}
    for obj_id, name in enumerate(spec.assets, start=1):
        write_member(folder, f"bop/models/obj_{obj_id:06d}.ply", bop.model_ply(by_name[name]))
    info = {str(i): bop.model_info(by_name[name]) for i, name in enumerate(spec.assets, start=1)}
    write_member(folder, "bop/models/models_info.json", json_bytes(info))
    keys = (("gt", "scene_gt"), ("gt_info", "scene_gt_info"), ("camera", "scene_camera"))
    per_scene: dict[str, dict[str, dict]] = {}
    for record in records:
        entries = per_scene.setdefault(record["scene_id"], {key: {} for key, _ in keys})
        for key, _ in keys:
            entries[key][record["index"]] = record["bop"][key]
    for number, scene_id in enumerate(spec.scenes):
        if scene_id not in per_scene:
            continue
        for key, name in keys:
            write_member(
                folder, f"{bop.scene_folder(number)}/{name}.json", bop.scene_json(per_scene[scene_id][key])
            )
