"""TUM RGB-D benchmark sequences and single frames.

A sequence folder (as in ``rgbd_dataset_freiburg1_xyz``) holds::

    rgb.txt     lines "timestamp filename" (seconds; filename relative to the folder), '#' comments
    depth.txt   the same for the depth images
    rgb/        8-bit colour PNGs, 640x480
    depth/      16-bit single-channel PNGs, metres = value / 5000, 0 = no reading

The two streams are not synchronised: :func:`associate` pairs every colour frame with the
depth frame nearest in time, like the benchmark's ``associate.py``: all pairs closer than
``max_difference_s`` are candidates, taken greedily from the smallest time difference, each
frame used at most once, and the result is in colour-time order.

TUM's depth is registered to the colour camera, so one pinhole model serves both. Unless
told otherwise the readers use the PrimeSense/ROS default (525, 525, 319.5, 239.5);
:data:`TUM_INTRINSICS` has TUM's published per-sensor calibrations. Those also publish lens
distortion for fr1 and fr2, whose images are not undistorted: it is ignored here (the
Intrinsics record is pinhole only), an error of a few pixels towards the corners. fr3 images
are already undistorted.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.errors import InputError
from scene3d.io.files import MAX_TEXT_BYTES, read_limited
from scene3d.io.images import read_image, read_rgb
from scene3d.scene import Scene

DEPTH_UNITS_PER_METRE = 5000.0
"""TUM depth PNG value of one metre."""

PRIMESENSE_DEFAULT = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
"""The PrimeSense/ROS default camera, TUM's recommendation when the sensor is unknown."""

TUM_INTRINSICS = {
    "default": PRIMESENSE_DEFAULT,
    "fr1": Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480),
    "fr2": Intrinsics(520.9, 521.0, 325.1, 249.7, 640, 480),
    "fr3": Intrinsics(535.4, 539.2, 320.1, 247.6, 640, 480),
}
"""TUM's published colour-camera calibrations (pinhole part), keyed by sensor ('fr1'...'fr3')."""

DEFAULT_MAX_DIFFERENCE_S = 0.02


class StampedFile(NamedTuple):
    """One line of ``rgb.txt`` / ``depth.txt``: capture time in seconds and the file name."""

    time_s: float
    name: str


@dataclass(frozen=True)
class TumFrame:
    """An associated colour/depth pair of a sequence, before any image is read."""

    scene_id: str
    rgb_path: Path
    depth_path: Path
    rgb_time_s: float
    depth_time_s: float


def read_file_list(path: Path) -> list[StampedFile]:
    """Parse a TUM list file; blank lines and '#' comments are skipped, fields split on spaces/commas/tabs."""
    path = Path(path)
    try:
        lines = read_limited(path, MAX_TEXT_BYTES).decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(path, "not a text file") from None
    entries = []
    for number, line in enumerate(lines, start=1):
        fields = line.replace(",", " ").split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 2:
            raise InputError(path, f"line {number}: expected 'timestamp filename', got {line.strip()!r}")
        try:
            time_s = float(fields[0])
        except ValueError:
            raise InputError(path, f"line {number}: timestamp {fields[0]!r} is not a number") from None
        if not np.isfinite(time_s):
            raise InputError(path, f"line {number}: timestamp {fields[0]!r} is not finite")
        entries.append(StampedFile(time_s, fields[1]))
    return entries


def associate(
    rgb: Sequence[StampedFile],
    depth: Sequence[StampedFile],
    max_difference_s: float = DEFAULT_MAX_DIFFERENCE_S,
) -> list[tuple[StampedFile, StampedFile]]:
    """Pair colour and depth entries closer than ``max_difference_s``, greedily by time difference.

    Each entry is used at most once; the pairs come back sorted by colour time.
    """
    if not max_difference_s > 0:
        raise InputError("associate", f"max_difference_s must be positive, got {max_difference_s}")
    depth_order = sorted(range(len(depth)), key=lambda j: depth[j].time_s)
    depth_times = np.array([depth[j].time_s for j in depth_order])
    candidates = []
    for i, entry in enumerate(rgb):
        lo = np.searchsorted(depth_times, entry.time_s - max_difference_s, side="left")
        hi = np.searchsorted(depth_times, entry.time_s + max_difference_s, side="right")
        for k in range(lo, hi):
            difference = abs(entry.time_s - depth_times[k])
            if difference < max_difference_s:
                candidates.append((difference, i, depth_order[k]))
    used_rgb: set[int] = set()
    used_depth: set[int] = set()
    pairs = []
    for _, i, j in sorted(candidates):
        if i not in used_rgb and j not in used_depth:
            used_rgb.add(i)
            used_depth.add(j)
            pairs.append((rgb[i], depth[j]))
    return sorted(pairs, key=lambda pair: (pair[0].time_s, pair[1].time_s))


def _member(folder: Path, list_path: Path, name: str) -> Path:
    path = (folder / name).resolve()
    if not path.is_relative_to(folder.resolve()):
        raise InputError(list_path, f"{name!r} points outside the sequence folder")
    return path


def tum_frames(folder: Path, max_difference_s: float = DEFAULT_MAX_DIFFERENCE_S) -> list[TumFrame]:
    """The associated frames of a sequence folder, ids ``tum_<folder name>_<NNNN>`` from 0001."""
    folder = Path(folder)
    rgb_list, depth_list = folder / "rgb.txt", folder / "depth.txt"
    pairs = associate(read_file_list(rgb_list), read_file_list(depth_list), max_difference_s)
    if not pairs:
        raise InputError(folder, f"no colour frame has a depth frame within {max_difference_s} s")
    name = folder.resolve().name
    return [
        TumFrame(
            f"tum_{name}_{number:04d}",
            _member(folder, rgb_list, rgb.name),
            _member(folder, depth_list, depth.name),
            rgb.time_s,
            depth.time_s,
        )
        for number, (rgb, depth) in enumerate(pairs, start=1)
    ]


def read_tum_depth(path: Path) -> np.ndarray:
    """A TUM depth PNG as float32 metres (H, W): value / 5000, 0 stays ``NO_READING``."""
    raw = read_image(path)
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise InputError(path, f"depth must be a single-channel 16-bit PNG, got {raw.dtype} {raw.shape}")
    if not np.any(raw):
        raise InputError(path, "depth has no valid reading (every pixel is 0)")
    return (raw / DEPTH_UNITS_PER_METRE).astype(np.float32)


def _load_pair(
    rgb_path: Path, depth_path: Path, scene_id: str, intrinsics: Intrinsics, metadata: dict
) -> Scene:
    rgb = read_rgb(rgb_path)
    depth = read_tum_depth(depth_path)
    for path, image in ((rgb_path, rgb), (depth_path, depth)):
        if image.shape[:2] != (intrinsics.height, intrinsics.width):
            raise InputError(
                path,
                f"image is {image.shape[1]}x{image.shape[0]} but the camera is "
                f"{intrinsics.width}x{intrinsics.height}",
            )
    return Scene(scene_id, rgb, depth, intrinsics, metadata=metadata)


def read_tum_pair(
    rgb_path: Path, depth_path: Path, scene_id: str, intrinsics: Intrinsics = PRIMESENSE_DEFAULT
) -> Scene:
    """One TUM colour PNG and its registered depth PNG as a Scene."""
    rgb_path, depth_path = Path(rgb_path), Path(depth_path)
    metadata = {"dataset": "tum_rgbd", "rgb": str(rgb_path), "depth": str(depth_path)}
    return _load_pair(rgb_path, depth_path, scene_id, intrinsics, metadata)


def read_tum_sequence(
    folder: Path,
    intrinsics: Intrinsics = PRIMESENSE_DEFAULT,
    max_difference_s: float = DEFAULT_MAX_DIFFERENCE_S,
) -> Iterator[Scene]:
    """The associated frames of a sequence as Scenes, read lazily in colour-time order.

    The list files are parsed and associated (and their errors raised) at the call; each
    frame's images are read when the iterator reaches it.
    """
    frames = tum_frames(folder, max_difference_s)
    sequence = Path(folder).resolve().name
    return (
        _load_pair(
            frame.rgb_path, frame.depth_path, frame.scene_id, intrinsics, _frame_metadata(frame, sequence)
        )
        for frame in frames
    )


def _frame_metadata(frame: TumFrame, sequence: str) -> dict:
    return {
        "dataset": "tum_rgbd",
        "sequence": sequence,
        "rgb": str(frame.rgb_path),
        "depth": str(frame.depth_path),
        "rgb_time_s": frame.rgb_time_s,
        "depth_time_s": frame.depth_time_s,
    }
