"""The NYU Depth v2 labeled set, ``nyu_depth_v2_labeled.mat``, read one frame at a time.

The file is a MATLAB v7.3 MAT-file: an HDF5 file behind a 512-byte MATLAB user block.
MATLAB stores arrays column-major, and HDF5 describes them row-major, so h5py shows every
array with its dimensions reversed. As h5py sees the distributed file (N = 1449 frames,
C = 894 classes)::

    field        MATLAB size        h5py shape        content
    images       480x640x3xN uint8  (N, 3, 640, 480)  colour; frame i is images[i].transpose(2, 1, 0)
    depths       480x640xN single   (N, 640, 480)     in-painted z-depth, metres; frame i is depths[i].T
    rawDepths    480x640xN single   (N, 640, 480)     raw z-depth, metres, 0 = no reading
    labels       480x640xN uint16   (N, 640, 480)     class ids, 0 = unlabelled
    names        Cx1 cell           (1, C)            object references to char arrays; id k is names{k}
    sceneTypes   Nx1 cell           (1, N)            references to char arrays, e.g. 'kitchen'
    scenes       Nx1 cell           (1, N)            references to char arrays, e.g. 'kitchen_0028'
    accelData    Nx4 single         (4, N)            accelerometer x, y, z and the tilt angle

A MATLAB 1xL char array is a uint16 dataset of shape (L, 1) holding UTF-16 code units (the
referenced datasets live in the ``#refs#`` group); an empty one carries the attribute
``MATLAB_empty`` and stores its dimensions instead of text. Cell arrays are accepted as
(1, n) or (n, 1), ``accelData`` as (4, N) or (N, 4) (with N = 4 the MATLAB layout (4, N) is
assumed). ``instances``, ``namesToIds`` and the other fields are ignored. The frames are the
NYU toolbox's output: registered to the colour camera and undistorted, 640x480, so the
intrinsics are the NYU colour camera's pinhole model.

Scene ids are ``nyu_<sceneType>_<NNNN>``, numbering each scene type's frames in file order
from 0001.

Gravity: the first three ``accelData`` columns are the Kinect's accelerometer vector as
libfreenect reports it (m/s^2; the NYU readme calls the columns "roll, yaw, pitch and tilt
angle", but only the direction of the first three is used). We read it in the accelerometer
frame Microsoft documents for the same Kinect v1 sensor: right-handed, x to the sensor's
left, y up, z along the optical axis, the reading pointing along gravity, (0, -1, 0) g for a
level sensor. That frame is the OpenCV camera frame (x right, y down, z forward) turned by
180 degrees about the optical axis, so ``gravity = normalise((-a_x, -a_y, a_z))``: a level
camera gives +y, a camera pitched down gives a positive z component. This convention is
taken from the documentation, not checked against the real file here: if the real readings
of upright frames come out with a negative y, the whole vector is reversed (readings are then
the specific force, pointing up). A zero or non-finite reading gives ``gravity = None``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from scene3d.errors import InputError
from scene3d.io.nyu_raw import NYU_RGB_INTRINSICS
from scene3d.scene import Scene

DATASET = "nyu_depth_v2_labeled"

_K = NYU_RGB_INTRINSICS
_FRAME_SHAPES = {
    "images": (3, _K.width, _K.height),
    "depths": (_K.width, _K.height),
    "rawDepths": (_K.width, _K.height),
    "labels": (_K.width, _K.height),
}
_CELL_FIELDS = ("names", "sceneTypes", "scenes")
_REQUIRED = (*_FRAME_SHAPES, *_CELL_FIELDS, "accelData")
_ACCEL_TO_CAMERA = np.diag([-1.0, -1.0, 1.0])
"""Accelerometer frame (x left, y up, z forward) -> OpenCV camera frame (x right, y down, z forward)."""


@dataclass(frozen=True)
class _Contents:
    """The small, validated fields of an open file; the frame arrays stay on disk."""

    frames: int
    scene_types: list[str]
    scenes: list[str]
    label_names: dict[int, str]
    accel_by_row: bool


def accel_to_gravity(accel: np.ndarray) -> np.ndarray | None:
    """Unit gravity vector (3,) in the OpenCV camera frame from an accelerometer reading (x, y, z).

    ``None`` when the reading is zero or not finite. See the module docstring for the axes.
    """
    g = _ACCEL_TO_CAMERA @ np.asarray(accel, dtype=np.float64)[:3]
    norm = np.linalg.norm(g)
    if not np.isfinite(norm) or norm < 1e-9:
        return None
    return g / norm


def scene_ids(scene_types: list[str]) -> list[str]:
    """``nyu_<type>_<NNNN>`` for each frame, numbering every scene type in order from 0001."""
    seen: Counter[str] = Counter()
    ids = []
    for scene_type in scene_types:
        seen[scene_type] += 1
        ids.append(f"nyu_{scene_type}_{seen[scene_type]:04d}")
    return ids


def _open(path: Path) -> h5py.File:
    if not path.is_file():
        raise InputError(path, "file not found")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise InputError(path, f"not a readable HDF5 / MATLAB v7.3 file ({error})") from None


def _dataset(path: Path, f: h5py.File, name: str) -> h5py.Dataset:
    item = f.get(name)
    if not isinstance(item, h5py.Dataset):
        raise InputError(path, f"field '{name}' is missing (is this nyu_depth_v2_labeled.mat?)")
    return item


def _read(path: Path, dataset: h5py.Dataset, index: object, what: str) -> np.ndarray:
    try:
        return np.asarray(dataset[index])
    except (OSError, ValueError, KeyError, RuntimeError) as error:
        raise InputError(path, f"cannot read {what} ({error})") from None


def _char(path: Path, f: h5py.File, ref: h5py.Reference, what: str) -> str:
    if not ref:
        raise InputError(path, f"{what} is a null reference")
    try:
        item = f[ref]
    except (OSError, ValueError, KeyError, RuntimeError) as error:
        raise InputError(path, f"{what} is a broken reference ({error})") from None
    if not isinstance(item, h5py.Dataset) or item.dtype.kind not in "ui":
        raise InputError(path, f"{what} is not a MATLAB char array")
    if item.attrs.get("MATLAB_empty", 0):
        return ""
    codes = _read(path, item, (), what).ravel()
    return "".join(map(chr, codes.tolist()))


def _cell_strings(path: Path, f: h5py.File, name: str) -> list[str]:
    dataset = _dataset(path, f, name)
    if dataset.dtype != h5py.ref_dtype or dataset.ndim != 2 or 1 not in dataset.shape:
        raise InputError(
            path, f"'{name}' must be a 1-D cell array of strings, got {dataset.dtype} {dataset.shape}"
        )
    refs = _read(path, dataset, (), name).ravel()
    return [_char(path, f, ref, f"{name}{{{i + 1}}}") for i, ref in enumerate(refs)]


def _check_frame_arrays(path: Path, f: h5py.File) -> int:
    frames = _dataset(path, f, "images").shape[0]
    for name, frame_shape in _FRAME_SHAPES.items():
        dataset = _dataset(path, f, name)
        expected = (frames, *frame_shape)
        if dataset.shape != expected:
            raise InputError(path, f"'{name}' has shape {dataset.shape}, expected {expected} (h5py order)")
    if f["images"].dtype != np.uint8:
        raise InputError(path, f"'images' must be uint8, got {f['images'].dtype}")
    for name in ("depths", "rawDepths"):
        if f[name].dtype.kind != "f":
            raise InputError(path, f"'{name}' must hold floating-point metres, got {f[name].dtype}")
    if f["labels"].dtype.kind not in "ui":
        raise InputError(path, f"'labels' must hold integer class ids, got {f['labels'].dtype}")
    if frames == 0:
        raise InputError(path, "the file holds no frames")
    return frames


def _accel_by_row(path: Path, f: h5py.File, frames: int) -> bool:
    """True if ``accelData`` is stored (N, 4), False for the MATLAB layout (4, N)."""
    accel = _dataset(path, f, "accelData")
    if accel.dtype.kind not in "fiu":
        raise InputError(path, f"'accelData' must be numeric, got {accel.dtype}")
    if accel.shape == (4, frames):
        return False
    if accel.shape == (frames, 4):
        return True
    raise InputError(path, f"'accelData' has shape {accel.shape}, expected (4, {frames}) or ({frames}, 4)")


def _contents(path: Path, f: h5py.File) -> _Contents:
    missing = [name for name in _REQUIRED if name not in f]
    if missing:
        raise InputError(path, f"missing field(s) {', '.join(missing)} (is this nyu_depth_v2_labeled.mat?)")
    frames = _check_frame_arrays(path, f)
    accel_by_row = _accel_by_row(path, f, frames)
    scene_types = _cell_strings(path, f, "sceneTypes")
    scenes = _cell_strings(path, f, "scenes")
    for name, values in (("sceneTypes", scene_types), ("scenes", scenes)):
        if len(values) != frames:
            raise InputError(path, f"'{name}' has {len(values)} entries for {frames} frames")
        empty = [i for i, value in enumerate(values) if not value.strip()]
        if empty:
            raise InputError(path, f"'{name}' is empty for frame(s) {empty[:5]}")
    names = _cell_strings(path, f, "names")
    label_names = {k: name for k, name in enumerate(names, start=1)}
    return _Contents(frames, [t.strip() for t in scene_types], scenes, label_names, accel_by_row)


def _frame_depth(path: Path, f: h5py.File, index: int, use_raw_depth: bool) -> np.ndarray:
    field = "rawDepths" if use_raw_depth else "depths"
    depth = np.ascontiguousarray(
        _read(path, f[field], index, f"{field} of frame {index}").T, dtype=np.float32
    )
    if not np.all(np.isfinite(depth)) or np.any(depth < 0):
        raise InputError(path, f"{field} of frame {index} has NaN, infinite or negative values")
    if not np.any(depth > 0):
        raise InputError(path, f"{field} of frame {index} has no valid reading")
    return depth


def _frame_labels(path: Path, f: h5py.File, index: int, label_names: dict[int, str]) -> np.ndarray:
    labels = np.ascontiguousarray(_read(path, f["labels"], index, f"labels of frame {index}").T)
    if labels.size and (labels.min() < 0 or labels.max() > len(label_names)):
        span = f"{labels.min()}..{labels.max()}"
        raise InputError(
            path, f"labels of frame {index} span {span}, but 'names' has {len(label_names)} classes"
        )
    return labels.astype(np.int32)


def _frame(path: Path, f: h5py.File, contents: _Contents, index: int, scene_id: str, use_raw: bool) -> Scene:
    rgb = np.ascontiguousarray(_read(path, f["images"], index, f"images of frame {index}").transpose(2, 1, 0))
    accel_index = (index, slice(None)) if contents.accel_by_row else (slice(None), index)
    accel = _read(path, f["accelData"], accel_index, f"accelData of frame {index}")
    metadata = {
        "dataset": DATASET,
        "scene": contents.scenes[index],
        "frame_index": index,
        "source": str(path),
    }
    return Scene(
        scene_id,
        rgb,
        _frame_depth(path, f, index, use_raw),
        _K,
        _frame_labels(path, f, index, contents.label_names),
        dict(contents.label_names),
        accel_to_gravity(accel),
        metadata,
    )


def validate_file(path: Path) -> None:
    """Check the file's structure (fields, shapes, dtypes, strings) without reading frame data.

    Raises InputError naming the file for a non-HDF5 file, a missing field or inconsistent shapes.
    """
    path = Path(path)
    with _open(path) as f:
        _contents(path, f)


def count_frames(path: Path) -> int:
    """Number of frames in a validated labeled-set file."""
    path = Path(path)
    with _open(path) as f:
        return _contents(path, f).frames


def iter_frames(path: Path, use_raw_depth: bool = True) -> Iterator[Scene]:
    """Yield the file's frames in order, reading one frame's arrays at a time.

    ``use_raw_depth`` picks ``rawDepths`` (holes are ``NO_READING``); False picks the
    in-painted ``depths``. Labels are int32 with ``label_names`` from ``names``. The file is
    opened and validated when iteration starts; a bad frame raises InputError when reached.
    """
    path = Path(path)
    with _open(path) as f:
        contents = _contents(path, f)
        for index, scene_id in enumerate(scene_ids(contents.scene_types)):
            yield _frame(path, f, contents, index, scene_id, use_raw_depth)
