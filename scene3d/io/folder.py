"""The plain scene folder format: ``scene.json`` beside colour, depth and label images.

``scene.json`` fields (all others are rejected, so typos surface)::

    {
      "format": "scene3d-folder", "version": 1,
      "id": "demo_kitchen_0001",            # optional; defaults to the folder name
      "color": "color.png",                 # 8-bit image, any format OpenCV reads
      "depth": "depth.png",                 # single-channel uint16 PNG; 0 = no reading
      "depth_scale_m": 0.001,               # metres per depth unit (0.001 = millimetres)
      "intrinsics": {"fx": 518.86, "fy": 519.47, "cx": 325.58, "cy": 253.74,
                     "width": 640, "height": 480},   # OpenCV convention, colour camera
      "labels": "labels.png",               # optional uint8/uint16 label ids, 0 = none
      "label_names": {"1": "floor", "2": "counter"},  # required with labels
      "gravity": [0.0, 1.0, 0.0],           # optional, camera frame, pointing down
      "metadata": {}                        # optional, free-form
    }

Paths are relative to the folder and may not leave it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.errors import InputError, excerpt
from scene3d.io.files import read_json_object, spec_member, spec_number, write_member
from scene3d.io.images import encode_png, read_image, read_rgb
from scene3d.io.names import is_name
from scene3d.scene import Scene

FORMAT_NAME = "scene3d-folder"
FORMAT_VERSION = 1
_REQUIRED = {"format", "version", "color", "depth", "depth_scale_m", "intrinsics"}
_OPTIONAL = {"id", "labels", "label_names", "gravity", "metadata"}
_INTRINSIC_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
MAX_SIDE_PX = 65535
"""Largest image width or height a scene may declare."""
FOCAL_RANGE_PX = (1.0, 1e6)
"""Focal lengths accepted, in pixels (real cameras: a few hundred to a few thousand)."""


def parse_intrinsics(spec_path: Path, raw: object) -> Intrinsics:
    if not isinstance(raw, dict):
        raise InputError(spec_path, "'intrinsics' must be an object with fx, fy, cx, cy, width, height")
    missing = [key for key in _INTRINSIC_KEYS if key not in raw]
    if missing:
        raise InputError(spec_path, f"intrinsics lack {', '.join(missing)}")
    unknown = sorted(set(raw) - set(_INTRINSIC_KEYS))
    if unknown:
        raise InputError(spec_path, f"intrinsics have unknown keys {', '.join(unknown)}")
    values = {key: spec_number(spec_path, f"intrinsics.{key}", raw[key]) for key in _INTRINSIC_KEYS}
    for key in ("width", "height"):
        if not values[key].is_integer() or not 1 <= values[key] <= MAX_SIDE_PX:
            raise InputError(
                spec_path, f"intrinsics.{key} must be a whole number of pixels from 1 to {MAX_SIDE_PX}"
            )
    low, high = FOCAL_RANGE_PX
    for key in ("fx", "fy"):
        if not low <= values[key] <= high:
            raise InputError(
                spec_path, f"intrinsics.{key} must be {low:g}-{high:g} pixels, got {values[key]:g}"
            )
    return Intrinsics(
        values["fx"], values["fy"], values["cx"], values["cy"], int(values["width"]), int(values["height"])
    )


def _read_spec(spec_path: Path) -> dict:
    spec = read_json_object(spec_path, " (a scene folder needs a scene.json)")
    missing = sorted(_REQUIRED - set(spec))
    if missing:
        raise InputError(spec_path, f"missing required field(s) {', '.join(missing)}")
    unknown = sorted(set(spec) - _REQUIRED - _OPTIONAL)
    if unknown:
        raise InputError(spec_path, f"unknown field(s) {', '.join(unknown)}")
    if spec["format"] != FORMAT_NAME or spec["version"] != FORMAT_VERSION:
        raise InputError(
            spec_path,
            f"expected format {FORMAT_NAME!r} version {FORMAT_VERSION}, "
            f"got {excerpt(spec['format'])} {excerpt(spec['version'])}",
        )
    return spec


def _read_depth(path: Path, scale_m: float) -> np.ndarray:
    raw = read_image(path)
    if raw.ndim != 2:
        raise InputError(path, f"depth must be a single-channel image, got {raw.shape[2]} channels")
    if raw.dtype != np.uint16:
        raise InputError(path, f"depth must be 16-bit, got {raw.dtype}")
    if not np.any(raw):
        raise InputError(path, "depth has no valid reading (every pixel is 0)")
    return (raw.astype(np.float64) * scale_m).astype(np.float32)


def _read_labels(path: Path, spec_path: Path, names: object) -> tuple[np.ndarray, dict[int, str]]:
    raw = read_image(path)
    if raw.ndim != 2 or raw.dtype not in (np.uint8, np.uint16):
        raise InputError(path, "labels must be a single-channel 8- or 16-bit image")
    if not isinstance(names, dict) or not all(isinstance(v, str) for v in names.values()):
        raise InputError(spec_path, "'label_names' must map label ids to class names")
    try:
        label_names = {int(key): value for key, value in names.items()}
    except ValueError:
        raise InputError(spec_path, "'label_names' keys must be integer label ids") from None
    unnamed = sorted(set(np.unique(raw).tolist()) - set(label_names) - {0})
    if unnamed:
        raise InputError(spec_path, f"label ids {unnamed[:5]} in {path.name} have no name")
    return raw.astype(np.int32), label_names


def _check_size(path: Path, image: np.ndarray, k: Intrinsics) -> None:
    if image.shape[:2] != (k.height, k.width):
        raise InputError(
            path, f"image is {image.shape[1]}x{image.shape[0]} but intrinsics say {k.width}x{k.height}"
        )


def load_scene_folder(folder: Path) -> Scene:
    """Load and validate a scene folder; every problem raises InputError naming the file."""
    folder = Path(folder)
    spec_path = folder / "scene.json"
    spec = _read_spec(spec_path)
    intrinsics = parse_intrinsics(spec_path, spec["intrinsics"])
    scale = spec_number(spec_path, "depth_scale_m", spec["depth_scale_m"])
    if not 0 < scale <= 1:
        raise InputError(
            spec_path, f"'depth_scale_m' must be positive and at most 1 (metres per unit), got {scale:g}"
        )
    color_path = spec_member(folder, spec_path, "color", spec["color"])
    depth_path = spec_member(folder, spec_path, "depth", spec["depth"])
    rgb = read_rgb(color_path)
    _check_size(color_path, rgb, intrinsics)
    depth = _read_depth(depth_path, scale)
    _check_size(depth_path, depth, intrinsics)
    labels, label_names = None, {}
    if "labels" in spec:
        labels_path = spec_member(folder, spec_path, "labels", spec["labels"])
        labels, label_names = _read_labels(labels_path, spec_path, spec.get("label_names"))
        _check_size(labels_path, labels, intrinsics)
    gravity = None
    if "gravity" in spec:
        raw = spec["gravity"]
        if not isinstance(raw, list) or len(raw) != 3:
            raise InputError(spec_path, f"'gravity' must be a list of 3 numbers, got {excerpt(raw)}")
        g = np.array([spec_number(spec_path, "gravity", v) for v in raw])
        largest = np.abs(g).max()
        if largest < 1e-9:
            raise InputError(spec_path, "'gravity' must not be the zero vector")
        g = g / largest  # no overflow in the norm, whatever the scale
        gravity = g / np.linalg.norm(g)
    metadata = spec.get("metadata", {})
    if not isinstance(metadata, dict):
        raise InputError(spec_path, "'metadata' must be a JSON object")
    scene_id = spec.get("id", folder.resolve().name)
    if "id" in spec and not is_name(scene_id):
        raise InputError(
            spec_path,
            f"'id' must be lowercase letters, digits, '_' and '-' (at most 64), got {excerpt(scene_id)}",
        )
    if not scene_id.isprintable():
        raise InputError(
            folder, "the folder name is not printable text; give the scene an 'id' in scene.json"
        )
    return Scene(scene_id, rgb, depth, intrinsics, labels, label_names, gravity, metadata)


def write_scene_folder(scene: Scene, folder: Path, depth_scale_m: float = 0.001) -> None:
    """Write ``scene`` in the folder format (colour PNG, uint16 depth PNG, labels PNG)."""
    folder = Path(folder)
    k = scene.intrinsics
    depth_units = np.round(scene.depth_m.astype(np.float64) / depth_scale_m)
    if depth_units.max() > np.iinfo(np.uint16).max:
        raise ValueError(f"depth {scene.depth_m.max():.2f} m overflows uint16 at scale {depth_scale_m}")
    spec: dict = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "id": scene.scene_id,
        "color": "color.png",
        "depth": "depth.png",
        "depth_scale_m": depth_scale_m,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height},
    }
    write_member(folder, "color.png", encode_png(scene.rgb))
    write_member(folder, "depth.png", encode_png(depth_units.astype(np.uint16)))
    if scene.labels is not None:
        spec["labels"] = "labels.png"
        spec["label_names"] = {str(key): name for key, name in sorted(scene.label_names.items())}
        write_member(folder, "labels.png", encode_png(scene.labels.astype(np.uint16)))
    if scene.gravity is not None:
        spec["gravity"] = [float(v) for v in scene.gravity]
    if scene.metadata:
        spec["metadata"] = scene.metadata
    write_member(folder, "scene.json", (json.dumps(spec, indent=2) + "\n").encode())
