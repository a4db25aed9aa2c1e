"""Raw NYU Depth v2 Kinect dumps: a colour PPM beside an unregistered 11-bit disparity PGM.

Files (one Kinect v1 frame, both 640x480):

* colour ``*.ppm``: binary ``P6`` RGB, 8 bits, with the RGB camera's lens distortion.
* depth ``*.pgm``: binary ``P5`` with maxval 65535. The netpbm format says 16-bit samples
  are big-endian, but NYU wrote them little-endian: the payload is read as ``<u2``. Each
  value is an 11-bit Kinect disparity ``d``; ``d = 2047`` means no reading, and
  ``z [m] = 351.3 / (1092.5 - d)`` (the NYU toolbox's ``depth_rel2depth_abs``) is z-depth
  along the DEPTH camera's optical axis.

Registration to the colour camera (what the NYU toolbox's ``project_depth_map`` does, with
0-based pixel centres throughout):

1. every valid depth pixel is undistorted with the depth camera's distortion
   (``cv2.undistortPoints``, iterated to convergence) and back-projected to 3D;
2. the point moves into the RGB camera frame, ``p_rgb = R @ p_depth + t``;
3. it is projected with the RGB pinhole model, rounded to the nearest pixel, and the
   nearest depth per RGB pixel wins (z-buffer); RGB pixels no point lands on stay holes
   (``NO_READING``), which includes a border band the depth camera does not see.

The colour image is undistorted with the RGB camera's distortion (``cv2.undistort``, same
camera matrix), so the returned Scene is an ideal pinhole camera with the RGB intrinsics,
like the frames of the NYU labeled set.

Calibration: the values below are those of the NYU toolbox's ``camera_params.m``. That file
writes the rotation as ``R = -reshape(r, 3, 3)`` followed by ``R = inv(R')``, and its
``depth_world2rgb_world`` applies ``R * p + [t_x; t_z; t_y]``. Because the MATLAB ``R`` is the
negative of a rotation, it flips the sign of every coordinate, and projecting ``-p`` gives the
same pixel as projecting ``p``; the proper rigid transform equivalent to it is
``R = reshape(r, 3, 3)`` (column-major, i.e. the listed rows transposed) and
``t = -[t_x, t_z, t_y]``. On the real basement frame an edge-alignment search over the baseline
peaks at exactly this ``t_x = -0.025 m`` (and the transposed rotation aligns worse), so the
sign is confirmed by data, not only by reading the toolbox.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scene3d.camera import Intrinsics
from scene3d.errors import InputError
from scene3d.io.files import read_limited
from scene3d.io.images import MAX_IMAGE_BYTES, check_pixels, read_rgb
from scene3d.scene import NO_READING, Scene

NO_DISPARITY = 2047
"""Raw Kinect disparity value of a pixel with no reading."""

MAX_DISPARITY = 2047
"""Largest 11-bit disparity; anything above it means the payload is not a NYU Kinect dump."""

MAX_DEPTH_M = 10.0
"""Readings beyond the Kinect's range (the toolbox's ``maxDepth``) become holes, not clamped values."""

_DISPARITY_SCALE = 351.3
_DISPARITY_OFFSET = 1092.5


@dataclass(frozen=True, eq=False)
class KinectCalibration:
    """A Kinect's two cameras and the rigid transform from the depth to the colour camera.

    Attributes:
        rgb: colour camera pinhole intrinsics (OpenCV convention).
        rgb_distortion: colour lens distortion, OpenCV order (k1, k2, p1, p2, k3).
        depth: depth (IR) camera pinhole intrinsics.
        depth_distortion: depth lens distortion, OpenCV order (k1, k2, p1, p2, k3).
        rotation: (3, 3) rotation taking depth-camera coordinates to colour-camera coordinates.
        translation_m: (3,) translation in metres, ``p_rgb = rotation @ p_depth + translation_m``.
    """

    rgb: Intrinsics
    rgb_distortion: np.ndarray
    depth: Intrinsics
    depth_distortion: np.ndarray
    rotation: np.ndarray
    translation_m: np.ndarray


NYU_RGB_INTRINSICS = Intrinsics(
    5.1885790117450188e02, 5.1946961112127485e02, 3.2558244941119034e02, 2.5373616633400465e02, 640, 480
)
"""The NYU Depth v2 colour camera (also the camera of the labeled set's undistorted frames)."""

_TOOLBOX_ROTATION_ROWS = np.array(
    [
        [9.9997798940829263e-01, 5.0518419386157446e-03, 4.3011152014118693e-03],
        [-5.0359919480810989e-03, 9.9998051861143999e-01, -3.6879781309514218e-03],
        [-4.3196624923060242e-03, 3.6662365748484798e-03, 9.9998394948385538e-01],
    ]
)
# camera_params.m lists t_x, then t_z, then t_y; depth_world2rgb_world uses [t_x; t_z; t_y].
_TOOLBOX_TRANSLATION = np.array([2.5031875059141302e-02, -2.9342312935846411e-04, 6.6238747008330102e-04])

NYU_CALIBRATION = KinectCalibration(
    rgb=NYU_RGB_INTRINSICS,
    rgb_distortion=np.array(
        [
            2.0796615318809061e-01,
            -5.8613825163911781e-01,
            7.2231363135888329e-04,
            1.0479627195765181e-03,
            4.9856986684705107e-01,
        ]
    ),
    depth=Intrinsics(
        5.8262448167737955e02, 5.8269103270988637e02, 3.1304475870804731e02, 2.3844389626620386e02, 640, 480
    ),
    depth_distortion=np.array(
        [
            -9.9897236553084481e-02,
            3.9065324602765344e-01,
            1.9290592870229277e-03,
            -1.9422022475975055e-03,
            -5.1031725053400578e-01,
        ]
    ),
    rotation=_TOOLBOX_ROTATION_ROWS.T,
    translation_m=-_TOOLBOX_TRANSLATION,
)
"""The NYU toolbox calibration (see the module docstring for the sign conventions)."""

_SEPARATOR = rb"(?:\s|#[^\r\n]*[\r\n])+"
_PGM_HEADER = re.compile(rb"P5" + _SEPARATOR + rb"(\d+)" + _SEPARATOR + rb"(\d+)" + _SEPARATOR + rb"(\d+)\s")
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)


def disparity_to_metres(disparity: np.ndarray) -> np.ndarray:
    """Z-depth in metres (float32, same shape) of raw 11-bit Kinect disparities.

    ``z = 351.3 / (1092.5 - d)``; ``d = 2047``, disparities that give no positive depth and
    depths beyond :data:`MAX_DEPTH_M` become ``NO_READING``.
    """
    d = np.asarray(disparity, dtype=np.float64)
    with np.errstate(divide="ignore"):
        z = _DISPARITY_SCALE / (_DISPARITY_OFFSET - d)
    valid = (d != NO_DISPARITY) & (z > 0) & (z <= MAX_DEPTH_M)
    return np.where(valid, z, NO_READING).astype(np.float32)


def read_disparity_pgm(path: Path) -> np.ndarray:
    """The raw disparity image (H, W) uint16 of a NYU depth PGM, payload read little-endian."""
    path = Path(path)
    data = read_limited(path, MAX_IMAGE_BYTES)
    header = _PGM_HEADER.match(data)
    if header is None:
        raise InputError(path, f"not a binary PGM (expected a 'P5' header, file starts {data[:16]!r})")
    width, height, maxval = (int(value) for value in header.groups())
    if width < 1 or height < 1:
        raise InputError(path, f"the header declares an empty {width}x{height} image")
    check_pixels(path, width, height)
    if maxval <= 255:
        raise InputError(path, f"expected a 16-bit PGM (maxval > 255), got maxval {maxval}")
    payload = data[header.end() :]
    if len(payload) != width * height * 2:
        raise InputError(
            path,
            f"payload has {len(payload)} bytes, expected {width * height * 2} for {width}x{height} 16-bit",
        )
    disparity = np.frombuffer(payload, dtype="<u2").reshape(height, width)
    if disparity.max() > MAX_DISPARITY:
        raise InputError(
            path,
            f"values up to {disparity.max()} exceed the 11-bit disparity range (max {MAX_DISPARITY}): "
            "not a NYU raw Kinect dump, or already byte-swapped to big-endian",
        )
    return disparity


def undistort_rgb(rgb: np.ndarray, calibration: KinectCalibration = NYU_CALIBRATION) -> np.ndarray:
    """The colour image (H, W, 3) uint8 resampled to the ideal pinhole camera ``calibration.rgb``."""
    return cv2.undistort(rgb, calibration.rgb.matrix, calibration.rgb_distortion)


def register_depth_to_rgb(
    depth_m: np.ndarray, calibration: KinectCalibration = NYU_CALIBRATION
) -> np.ndarray:
    """Depth-camera z-depth (H_d, W_d) in metres -> z-depth in the colour camera (H, W) float32.

    Each valid pixel is undistorted, back-projected, moved by the calibration's rigid
    transform and projected to its nearest colour pixel; the nearest point per pixel wins and
    pixels nothing lands on are ``NO_READING``.
    """
    rows, cols = np.nonzero(depth_m > NO_READING)
    z = depth_m[rows, cols].astype(np.float64)
    pixels = np.stack([cols, rows], axis=1).astype(np.float64).reshape(-1, 1, 2)
    normalised = cv2.undistortPoints(
        pixels, calibration.depth.matrix, calibration.depth_distortion, criteria=_UNDISTORT_CRITERIA
    ).reshape(-1, 2)
    points = np.column_stack([normalised * z[:, None], z])
    points = points @ calibration.rotation.T + calibration.translation_m
    points = points[points[:, 2] > 0]
    k = calibration.rgb
    uv = np.rint(k.project(points)).astype(np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < k.width) & (uv[:, 1] >= 0) & (uv[:, 1] < k.height)
    nearest = np.full((k.height, k.width), np.inf)
    np.minimum.at(nearest, (uv[inside, 1], uv[inside, 0]), points[inside, 2])
    return np.where(np.isfinite(nearest), nearest, NO_READING).astype(np.float32)


def _check_size(path: Path, image: np.ndarray, camera: Intrinsics) -> None:
    if image.shape[:2] != (camera.height, camera.width):
        raise InputError(
            path, f"image is {image.shape[1]}x{image.shape[0]}, expected {camera.width}x{camera.height}"
        )


def read_nyu_raw(
    rgb_path: Path, depth_path: Path, scene_id: str, calibration: KinectCalibration = NYU_CALIBRATION
) -> Scene:
    """A Scene from one raw NYU dump pair: undistorted colour, depth registered to it (metres)."""
    rgb_path, depth_path = Path(rgb_path), Path(depth_path)
    rgb = read_rgb(rgb_path)
    _check_size(rgb_path, rgb, calibration.rgb)
    disparity = read_disparity_pgm(depth_path)
    _check_size(depth_path, disparity, calibration.depth)
    depth = register_depth_to_rgb(disparity_to_metres(disparity), calibration)
    if not np.any(depth > NO_READING):
        raise InputError(depth_path, "no valid depth reading lands in the colour image")
    metadata = {"dataset": "nyu_depth_v2_raw", "rgb": str(rgb_path), "depth": str(depth_path)}
    return Scene(scene_id, undistort_rgb(rgb, calibration), depth, calibration.rgb, metadata=metadata)
