"""RGB-D sequences as distributed: TUM RGB-D, Redwood / ICL-NUIM ``.log`` trajectories, and the
scene3d sequence folder.

A sequence is a list of frames, each read only when it is needed (:class:`FrameFiles`), and
optionally one world-from-camera pose per frame (4x4, metres, OpenCV camera axes). Formats:

- TUM RGB-D (``rgb.txt``, ``depth.txt``, optional ``groundtruth.txt``): frames associated by
  timestamp (scene3d.io.tum); poses from ``groundtruth.txt`` lines ``t tx ty tz qx qy qz qw``
  (the colour camera's optical centre in the world), each frame taking the pose nearest its
  colour timestamp within ``max_difference_s``.
- Redwood / ICL-NUIM: ``color/`` and ``depth/`` images (millimetre PNGs) paired in file-name
  order or by ``rgbd.match`` lines ``depth/NNNNN.png color/NNNNN.jpg``; poses from a ``.log``
  file: per frame a line ``i j n`` and the 4x4 world-from-camera matrix, row by row.
- scene3d sequence folder: ``sequence.json``::

      {"format": "scene3d-sequence", "version": 1, "id": "office_walk",
       "intrinsics": {"fx": ..., "fy": ..., "cx": ..., "cy": ..., "width": 640, "height": 480},
       "depth_scale_m": 0.001,
       "frames": [{"color": "color/000000.png", "depth": "depth/000000.png",
                   "world_from_camera": [[...4 numbers...] x 4]}, ...]}

  ``world_from_camera`` is optional, for every frame or none.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.errors import InputError, excerpt
from scene3d.io.files import (
    MAX_TEXT_BYTES,
    json_bytes,
    read_json_object,
    read_limited,
    spec_member,
    spec_number,
    write_member,
)
from scene3d.io.folder import parse_intrinsics
from scene3d.io.images import encode_png, read_image, read_rgb
from scene3d.io.names import is_name, to_name
from scene3d.io.tum import DEPTH_UNITS_PER_METRE, PRIMESENSE_DEFAULT, tum_frames
from scene3d.scene import Scene

SEQUENCE_FORMAT = "scene3d-sequence"
SEQUENCE_VERSION = 1


@dataclass(frozen=True)
class FrameFiles:
    """One frame of a sequence on disk: its colour and depth images and how to read them."""

    frame_id: str
    color: Path
    depth: Path
    depth_scale_m: float
    intrinsics: Intrinsics

    def load(self) -> Scene:
        """The frame as a Scene (InputError naming the file for a bad image)."""
        rgb = read_rgb(self.color)
        raw = read_image(self.depth)
        if raw.ndim != 2 or raw.dtype != np.uint16:
            raise InputError(
                self.depth, f"depth must be a 16-bit single-channel image, got {raw.dtype} {raw.shape}"
            )
        for path, image in ((self.color, rgb), (self.depth, raw)):
            if image.shape[:2] != (self.intrinsics.height, self.intrinsics.width):
                k = self.intrinsics
                raise InputError(
                    path, f"image is {image.shape[1]}x{image.shape[0]} but the camera is {k.width}x{k.height}"
                )
        depth = (raw.astype(np.float64) * self.depth_scale_m).astype(np.float32)
        return Scene(self.frame_id, rgb, depth, self.intrinsics)


@dataclass(frozen=True)
class SequenceFiles:
    """A sequence on disk: its frames and, if it has them, a world-from-camera pose per frame
    ((N, 4, 4), metres) and where they come from."""

    sequence_id: str
    frames: tuple[FrameFiles, ...]
    poses: np.ndarray | None
    pose_source: str | None


def _checked_pose(where: Path, matrix: np.ndarray) -> np.ndarray:
    """A 4x4 rigid transform, or InputError naming ``where``."""
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise InputError(where, f"a pose must be a finite 4x4 matrix, got {excerpt(matrix.tolist())}")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or np.linalg.det(rotation) < 0:
        raise InputError(where, "a pose's rotation is not a rotation (orthonormal, determinant 1)")
    if not np.allclose(matrix[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError(where, f"a pose's last row must be 0 0 0 1, got {excerpt(matrix[3].tolist())}")
    return matrix


def _trajectory_text(path: Path) -> str:
    """A trajectory file's text (InputError naming it if it is no text)."""
    try:
        return read_limited(path, MAX_TEXT_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(path, "not a text file") from None


def read_log_trajectory(path: Path) -> np.ndarray:
    """World-from-camera poses (N, 4, 4) of a Redwood/ICL ``.log`` file, in file order."""
    path = Path(path)
    lines = [line.split() for line in _trajectory_text(path).splitlines()]
    lines = [line for line in lines if line]
    if not lines or len(lines) % 5:
        raise InputError(
            path, f"a .log trajectory is groups of 5 lines (i j n, then 4 matrix rows); got {len(lines)}"
        )
    poses = []
    for group in range(len(lines) // 5):
        header, *rows = lines[5 * group : 5 * group + 5]
        if len(header) != 3 or any(len(row) != 4 for row in rows):
            raise InputError(path, f"pose {group}: expected 'i j n' and four rows of 4 numbers")
        try:
            matrix = np.array([[float(v) for v in row] for row in rows])
        except ValueError:
            raise InputError(path, f"pose {group}: not numbers") from None
        poses.append(_checked_pose(path, matrix))
    return np.array(poses)


def quaternion_pose(values: list[float]) -> np.ndarray:
    """4x4 pose of ``tx ty tz qx qy qz qw`` (TUM's convention: Hamilton quaternion, w last)."""
    t, (x, y, z, w) = np.asarray(values[:3]), np.asarray(values[3:7]) / np.linalg.norm(values[3:7])
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, t
    return pose


def read_tum_groundtruth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and world-from-camera poses (N, 4, 4) of a TUM ``groundtruth.txt``; the
    timestamps must increase strictly (a repeated or earlier one is refused naming its line)."""
    path = Path(path)
    text = _trajectory_text(path)
    times, poses = [], []
    previous_line = 0
    for number, line in enumerate(text.splitlines(), start=1):
        fields = re.split(r"[\s,]+", line.strip())
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise InputError(path, f"line {number}: not numbers: {excerpt(line)}") from None
        if len(values) != 8 or not np.all(np.isfinite(values)) or np.linalg.norm(values[4:8]) < 1e-9:
            raise InputError(path, f"line {number}: expected 'timestamp tx ty tz qx qy qz qw'")
        if times and values[0] <= times[-1]:
            relation = "repeats" if values[0] == times[-1] else "is earlier than"
            raise InputError(
                path,
                f"line {number}: timestamp {fields[0]} {relation} line {previous_line}'s; "
                "a TUM trajectory's timestamps must increase",
            )
        times.append(values[0])
        previous_line = number
        poses.append(quaternion_pose(values[1:]))
    if not poses:
        raise InputError(path, "has no poses")
    return np.array(times), np.array(poses)


def read_tum_sequence_files(
    folder: Path, intrinsics: Intrinsics = PRIMESENSE_DEFAULT, max_difference_s: float = 0.02
) -> SequenceFiles:
    """A TUM RGB-D sequence folder, with its ground-truth poses where ``groundtruth.txt`` has
    one within ``max_difference_s`` of every frame (InputError naming the first frame without)."""
    folder = Path(folder)
    pairs = tum_frames(folder, max_difference_s)
    frames = tuple(
        FrameFiles(p.scene_id, p.rgb_path, p.depth_path, 1.0 / DEPTH_UNITS_PER_METRE, intrinsics)
        for p in pairs
    )
    files = SequenceFiles(folder.name, frames, None, None)
    groundtruth = folder / "groundtruth.txt"
    if not groundtruth.is_file():
        return files
    with_poses = _with_tum_poses(files, folder, groundtruth, max_difference_s)
    return SequenceFiles(files.sequence_id, files.frames, with_poses.poses, "ground truth (groundtruth.txt)")


def read_redwood_sequence(
    folder: Path, intrinsics: Intrinsics = PRIMESENSE_DEFAULT, trajectory: Path | None = None
) -> SequenceFiles:
    """A Redwood/ICL-style folder (``color/``, ``depth/`` in millimetres, optional ``rgbd.match``)
    and, if given, its ``.log`` trajectory (one pose per frame)."""
    folder = Path(folder)
    match = folder / "rgbd.match"
    if match.is_file():
        pairs = []
        for number, line in enumerate(
            read_limited(match, MAX_TEXT_BYTES).decode("utf-8").splitlines(), start=1
        ):
            fields = line.split()
            if not fields:
                continue
            if len(fields) != 2:
                raise InputError(match, f"line {number}: expected 'depth/FILE color/FILE'")
            pairs.append(
                (
                    spec_member(folder, match, "color", fields[1]),
                    spec_member(folder, match, "depth", fields[0]),
                )
            )
    else:
        colours = sorted((folder / "color").glob("*")) if (folder / "color").is_dir() else []
        depths = sorted((folder / "depth").glob("*.png")) if (folder / "depth").is_dir() else []
        if not colours or len(colours) != len(depths):
            raise InputError(
                folder,
                "a Redwood/ICL sequence needs color/ and depth/ with as many images each, or rgbd.match",
            )
        pairs = list(zip(colours, depths, strict=True))
    frames = tuple(
        FrameFiles(f"{folder.name}_{index:06d}", colour, depth, 0.001, intrinsics)
        for index, (colour, depth) in enumerate(pairs)
    )
    if trajectory is None:
        return SequenceFiles(folder.name, frames, None, None)
    poses = read_log_trajectory(trajectory)
    if len(poses) != len(frames):
        raise InputError(trajectory, f"has {len(poses)} poses for {len(frames)} frames")
    return SequenceFiles(folder.name, frames, poses, f"given ({Path(trajectory).name})")


def trajectory_format(path: Path) -> str:
    """``"log"`` (Redwood/ICL: a line ``i j n`` then 4 rows of 4 numbers) or ``"tum"``
    (lines ``timestamp tx ty tz qx qy qz qw``) by the file's first line that is not empty or a
    ``#`` comment, whatever the file is called; InputError naming the file for neither."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "is not a regular file" if path.exists() else "no such trajectory file")
    for number, line in enumerate(_trajectory_text(path).splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = re.split(r"[\s,]+", line.strip())
        if len(fields) == 3 and all(re.fullmatch(r"[+-]?\d+", f) for f in fields):
            return "log"
        if len(fields) == 8:
            return "tum"
        raise InputError(
            path,
            f"line {number} is neither a Redwood/ICL .log trajectory ('i j n', then 4 rows of 4 "
            f"numbers) nor a TUM one ('timestamp tx ty tz qx qy qz qw'): {excerpt(line)}",
        )
    raise InputError(path, "has no poses")


def read_sequence_folder(folder: Path) -> SequenceFiles:
    """A scene3d sequence folder (``sequence.json``, see the module docstring)."""
    folder = Path(folder)
    spec_path = folder / "sequence.json"
    spec = read_json_object(spec_path, " (a scene3d sequence folder needs a sequence.json)")
    known = {"format", "version", "id", "intrinsics", "depth_scale_m", "frames"}
    unknown = sorted(set(spec) - known)
    if unknown:
        raise InputError(spec_path, f"unknown field(s) {', '.join(unknown)}")
    if spec.get("format") != SEQUENCE_FORMAT or spec.get("version") != SEQUENCE_VERSION:
        raise InputError(spec_path, f"expected format {SEQUENCE_FORMAT!r} version {SEQUENCE_VERSION}")
    intrinsics = parse_intrinsics(spec_path, spec.get("intrinsics"))
    scale = spec_number(spec_path, "depth_scale_m", spec.get("depth_scale_m"))
    if scale <= 0:
        raise InputError(spec_path, "'depth_scale_m' must be positive")
    entries = spec.get("frames")
    if not isinstance(entries, list) or not entries:
        raise InputError(spec_path, "'frames' must be a non-empty list")
    sequence_id = spec.get("id", to_name(folder.resolve().name, "sequence"))
    if not is_name(sequence_id):
        raise InputError(
            spec_path,
            f"'id' must be a valid id (lowercase letters, digits, '_', '-'), got {excerpt(sequence_id)}",
        )
    frames, poses = [], []
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or not {"color", "depth"} <= set(entry) <= {
            "color",
            "depth",
            "world_from_camera",
        }:
            raise InputError(
                spec_path, f"frames[{index}] must have color, depth and optionally world_from_camera"
            )
        colour = spec_member(folder, spec_path, f"frames[{index}].color", entry["color"])
        depth = spec_member(folder, spec_path, f"frames[{index}].depth", entry["depth"])
        frames.append(FrameFiles(f"{sequence_id}_{index:06d}", colour, depth, scale, intrinsics))
        if "world_from_camera" in entry:
            try:
                matrix = np.array(entry["world_from_camera"], dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(
                    spec_path, f"frames[{index}].world_from_camera must be a 4x4 list of numbers"
                ) from None
            poses.append(_checked_pose(spec_path, matrix))
    if poses and len(poses) != len(frames):
        raise InputError(spec_path, "world_from_camera must be given for every frame or for none")
    return SequenceFiles(
        str(sequence_id),
        tuple(frames),
        np.array(poses) if poses else None,
        "given (sequence.json)" if poses else None,
    )


def read_sequence(
    path: Path, trajectory: Path | None = None, intrinsics: Intrinsics = PRIMESENSE_DEFAULT
) -> SequenceFiles:
    """The sequence in a folder, whichever of the formats it is (see the module docstring).
    ``trajectory`` gives or replaces its poses, whatever the file is called: a Redwood ``.log``
    (one pose per frame, in order) or a TUM ``groundtruth.txt``-style file (by timestamp for a
    TUM folder, else one pose per frame, in order), told apart by content
    (:func:`trajectory_format`). Its pose source is ``given (PATH)``, the path as given."""
    folder = Path(path)
    if not folder.is_dir():
        raise InputError(folder, "no such sequence folder")
    kind = None if trajectory is None else trajectory_format(Path(trajectory))
    if (folder / "sequence.json").is_file():
        files = read_sequence_folder(folder)
    elif (folder / "rgb.txt").is_file():
        files = read_tum_sequence_files(folder, intrinsics)
        if kind == "tum":
            return _with_tum_poses(files, folder, Path(trajectory))
    else:
        files = read_redwood_sequence(folder, intrinsics, None if kind else _default_log(folder))
    if trajectory is None:
        return files
    trajectory = Path(trajectory)
    poses = read_log_trajectory(trajectory) if kind == "log" else read_tum_groundtruth(trajectory)[1]
    if len(poses) != len(files.frames):
        raise InputError(trajectory, f"has {len(poses)} poses for {len(files.frames)} frames")
    return SequenceFiles(files.sequence_id, files.frames, poses, f"given ({trajectory})")


def _with_tum_poses(
    files: SequenceFiles, folder: Path, trajectory: Path, max_difference_s: float = 0.02
) -> SequenceFiles:
    """A TUM sequence's frames with the poses of a groundtruth.txt-style file: each frame the
    pose nearest its colour timestamp, within ``max_difference_s``."""
    times, poses = read_tum_groundtruth(trajectory)
    chosen = []
    for frame, pair in zip(files.frames, tum_frames(folder, max_difference_s), strict=True):
        nearest = int(np.argmin(np.abs(times - pair.rgb_time_s)))
        if abs(times[nearest] - pair.rgb_time_s) > max_difference_s:
            raise InputError(trajectory, f"no pose within {max_difference_s} s of frame {frame.color.name}")
        chosen.append(poses[nearest])
    return SequenceFiles(files.sequence_id, files.frames, np.array(chosen), f"given ({trajectory})")


def _default_log(folder: Path) -> Path | None:
    """A Redwood/ICL folder's own ``trajectory.log``, if it has one."""
    candidate = folder / "trajectory.log"
    return candidate if candidate.is_file() else None


def write_sequence_folder(
    sequence_id: str,
    scenes: list[Scene],
    poses: np.ndarray | None,
    folder: Path,
    depth_scale_m: float = 0.001,
) -> None:
    """Write frames (one camera) and their world-from-camera poses as a scene3d sequence folder."""
    folder = Path(folder)
    k = scenes[0].intrinsics
    entries = []
    for index, scene in enumerate(scenes):
        colour, depth = f"color/{index:06d}.png", f"depth/{index:06d}.png"
        write_member(folder, colour, encode_png(scene.rgb))
        units = np.clip(np.round(scene.depth_m.astype(np.float64) / depth_scale_m), 0, 65535).astype(
            np.uint16
        )
        write_member(folder, depth, encode_png(units))
        entry: dict = {"color": colour, "depth": depth}
        if poses is not None:
            entry["world_from_camera"] = [[float(v) for v in row] for row in poses[index]]
        entries.append(entry)
    spec = {
        "format": SEQUENCE_FORMAT,
        "version": SEQUENCE_VERSION,
        "id": sequence_id,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height},
        "depth_scale_m": depth_scale_m,
        "frames": entries,
    }
    write_member(folder, "sequence.json", json_bytes(spec))
