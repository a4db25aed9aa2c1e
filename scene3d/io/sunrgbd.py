"""SUN RGB-D frame folders, as distributed (e.g. ``SUNRGBD/kv1/NYUdata/NYU0001/``)::

    image/<name>.jpg        colour image (.jpg, .jpeg or .png, any case)
    depth/<name>.png        raw depth, 16-bit with SUN's bit layout (below); 0 = no reading
    depth_bfx/<name>.png    the same depth, refined and filled (optional; ``use_bfx_depth``)
    intrinsics.txt          the 3x3 camera matrix K as text (OpenCV convention assumed)
    extrinsics/<stamp>.txt  3x4 [R | t] text; the last file in name order is the current one
                            (optional: without it gravity is estimated from the planes)
    scene.txt               the scene type, e.g. "bedroom" (optional)

The other files of a distributed frame (annotation*, seg.mat, fullres/, status.txt) are not
read. A scene's id is ``<prefix>_<scene type>_<folder name>`` made a valid name (lowercase:
``NYU0001`` -> ``sun_bedroom_nyu0001``), or the one given; a folder holding frame folders at
any depth (``SUNRGBD/kv1/``) is read frame by frame in path order.

Depth layout: SUN stores millimetres rotated left by 3 bits within 16 bits, so
``depth_mm = (v >> 3) | (v << 13)`` (a circular shift right by 3, as the SUN toolbox's
``read3dPoints`` decodes it). Readings beyond :data:`MAX_DEPTH_M` (8 m) become holes; the
toolbox caps them at 8 m instead.

Gravity: the SUN toolbox back-projects a pixel to its own camera axes
``p_sun = (x, z, -y)`` of the OpenCV point ``(x, y, z)`` (x right, y forward, z up), i.e.
``p_sun = A @ p_cv`` with ``A = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]``, and builds
``Rtilt = A @ E @ A.T`` from the extrinsics rotation ``E``; ``Rtilt @ p_sun`` is the point in
a gravity-aligned world whose z axis points up. Down, ``(0, 0, -1)`` in that world, is
``Rtilt.T @ (0, 0, -1)`` in SUN camera axes and ``A.T @ Rtilt.T @ (0, 0, -1)`` in the OpenCV
camera frame (this equals ``E.T @ (0, 1, 0)``: E maps the OpenCV camera frame to a world with
y down). For an untilted camera (``Rtilt = I``) that is ``(0, 1, 0)``; a camera pitched down
by theta gets ``(0, cos theta, sin theta)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.errors import InputError, excerpt
from scene3d.io.files import MAX_TEXT_BYTES, read_limited
from scene3d.io.images import read_image, read_rgb
from scene3d.io.names import to_name
from scene3d.scene import NO_READING, Scene

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
"""Colour image suffixes a frame's ``image/`` may hold (compared lowercased)."""
MAX_DEPTH_M = 8.0
"""SUN RGB-D's depth limit; farther readings are treated as holes."""

SUN_FROM_OPENCV = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""``A``: OpenCV camera axes (x right, y down, z forward) -> SUN camera axes (x right, y forward, z up)."""

_WORLD_DOWN = np.array([0.0, 0.0, -1.0])


def decode_sun_depth(raw: np.ndarray) -> np.ndarray:
    """SUN depth PNG values (uint16) -> float32 metres; 0 and readings over 8 m are ``NO_READING``."""
    v = np.asarray(raw, dtype=np.uint16)
    depth_mm = (v >> 3) | (v << 13)
    depth_m = depth_mm.astype(np.float64) / 1000.0
    return np.where(depth_m <= MAX_DEPTH_M, depth_m, NO_READING).astype(np.float32)


def gravity_from_rtilt(rtilt: np.ndarray) -> np.ndarray:
    """Unit gravity (3,) in the OpenCV camera frame from SUN's ``Rtilt`` (see the module docstring)."""
    g = SUN_FROM_OPENCV.T @ (np.asarray(rtilt, dtype=np.float64).T @ _WORLD_DOWN)
    return g / np.linalg.norm(g)


def _numbers(path: Path) -> np.ndarray:
    text = read_limited(path, MAX_TEXT_BYTES)
    try:
        rows = [line.split() for line in text.decode("utf-8").splitlines() if line.strip()]
        values = np.array([[float(value) for value in row] for row in rows])
    except (UnicodeDecodeError, ValueError):
        raise InputError(path, "expected rows of numbers separated by spaces") from None
    if not np.all(np.isfinite(values)):
        raise InputError(path, "holds non-finite numbers")
    return values


def read_intrinsics(path: Path, width: int, height: int) -> Intrinsics:
    """The camera of an ``intrinsics.txt`` (3x3 K, or its 9 numbers on one line) for a W x H image."""
    path = Path(path)
    values = _numbers(path)
    if values.size != 9:
        raise InputError(path, f"expected the 9 numbers of a 3x3 camera matrix, got {values.size}")
    k = values.reshape(3, 3)
    if not np.allclose(k[2], [0.0, 0.0, 1.0]) or not np.allclose([k[0, 1], k[1, 0]], 0.0, atol=1e-6):
        raise InputError(path, f"not a pinhole camera matrix [[fx 0 cx] [0 fy cy] [0 0 1]]: {k.tolist()}")
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise InputError(path, f"focal lengths must be positive, got fx={k[0, 0]}, fy={k[1, 1]}")
    if not (0 <= k[0, 2] < width and 0 <= k[1, 2] < height):
        raise InputError(
            path, f"principal point ({k[0, 2]}, {k[1, 2]}) lies outside the {width}x{height} image"
        )
    return Intrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), width, height)


def read_rtilt(path: Path) -> np.ndarray:
    """SUN's ``Rtilt`` (3, 3) from an extrinsics file: ``A @ E @ A.T`` for its rotation E."""
    path = Path(path)
    values = _numbers(path)
    if values.shape != (3, 4):
        raise InputError(path, f"expected a 3x4 [R | t] matrix, got shape {values.shape}")
    rotation = values[:, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-3) or np.linalg.det(rotation) <= 0:
        raise InputError(path, f"the 3x3 part is not a rotation: {rotation.tolist()}")
    return SUN_FROM_OPENCV @ rotation @ SUN_FROM_OPENCV.T


def _only_file(folder: Path, suffixes: tuple[str, ...], what: str) -> Path:
    """The one file in ``folder`` whose suffix is one of ``suffixes`` (any case); InputError if
    the folder is missing or holds none or several."""
    if not folder.is_dir():
        raise InputError(folder, f"folder not found (a SUN RGB-D frame keeps its {what} there)")
    matches = sorted(p for p in folder.iterdir() if p.suffix.lower() in suffixes and p.is_file())
    if len(matches) != 1:
        found = ", ".join(path.name for path in matches) or "none"
        kinds = "/".join(suffixes)
        raise InputError(folder, f"expected exactly one {what} ({kinds}) file, found {found}")
    return matches[0]


def _scene_type(folder: Path) -> str | None:
    """The scene type ``scene.txt`` names, None without one."""
    path = folder / "scene.txt"
    if not path.exists():
        return None
    try:
        words = read_limited(path, MAX_TEXT_BYTES).decode("utf-8").split()
    except UnicodeDecodeError:
        raise InputError(path, "not a text file") from None
    if len(words) != 1:
        raise InputError(path, f"expected one scene type word, got {excerpt(' '.join(words))}")
    return words[0]


def frame_scene_id(folder: Path, prefix: str = "sun") -> str:
    """The id a frame folder's scene gets: ``<prefix>_<scene type>_<folder name>``, a valid name."""
    return _frame_id(folder, prefix, _scene_type(folder))


def _frame_id(folder: Path, prefix: str, scene_type: str | None) -> str:
    parts = [prefix, *([scene_type] if scene_type else []), Path(folder).resolve().name]
    return to_name("_".join(parts))


def read_sunrgbd_frame(
    folder: Path, use_bfx_depth: bool = False, scene_id: str | None = None, prefix: str = "sun"
) -> Scene:
    """The Scene of one SUN RGB-D frame folder, under ``scene_id`` or :func:`frame_scene_id`.

    ``use_bfx_depth`` reads the refined ``depth_bfx`` instead of the raw ``depth``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "not a folder")
    rgb = read_rgb(_only_file(folder / "image", IMAGE_SUFFIXES, "colour image"))
    depth_path = _only_file(folder / ("depth_bfx" if use_bfx_depth else "depth"), (".png",), "depth image")
    raw = read_image(depth_path)
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise InputError(
            depth_path, f"depth must be a single-channel 16-bit PNG, got {raw.dtype} {raw.shape}"
        )
    if raw.shape != rgb.shape[:2]:
        raise InputError(
            depth_path, f"depth is {raw.shape[1]}x{raw.shape[0]}, the image {rgb.shape[1]}x{rgb.shape[0]}"
        )
    depth = decode_sun_depth(raw)
    if not np.any(depth > NO_READING):
        raise InputError(depth_path, "depth has no valid reading within 8 m")
    height, width = raw.shape
    intrinsics = read_intrinsics(folder / "intrinsics.txt", width, height)
    extrinsics = sorted(p for p in (folder / "extrinsics").glob("*") if p.suffix.lower() == ".txt")
    rtilt = read_rtilt(extrinsics[-1]) if extrinsics else None
    scene_type = _scene_type(folder)
    metadata = {
        "dataset": "sunrgbd",
        "scene_type": scene_type,
        "source": str(folder),
        "rtilt": None if rtilt is None else rtilt.tolist(),
    }
    if rtilt is None:
        metadata["note"] = "no extrinsics: gravity is estimated from the planes"
    gravity = None if rtilt is None else gravity_from_rtilt(rtilt)
    return Scene(
        scene_id or _frame_id(folder, prefix, scene_type),
        rgb,
        depth,
        intrinsics,
        gravity=gravity,
        metadata=metadata,
    )


def is_frame_folder(folder: Path) -> bool:
    """Whether ``folder`` looks like one SUN RGB-D frame (it has ``image/`` and ``intrinsics.txt``)."""
    return (folder / "image").is_dir() and (folder / "intrinsics.txt").is_file()


def frame_folders(root: Path) -> list[Path]:
    """``root`` if it is a frame folder, else every frame folder under it in path order; InputError
    naming what a frame holds if there is none."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "not a folder")
    if is_frame_folder(root):
        return [root]
    frames = sorted(p.parent for p in root.rglob("intrinsics.txt") if is_frame_folder(p.parent))
    if not frames:
        raise InputError(
            root, "no SUN RGB-D frame in it (a frame folder holds image/, depth/ and intrinsics.txt)"
        )
    return frames
