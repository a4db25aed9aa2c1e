"""Object files: mesh and crop importers, and the object folder format of the catalog.

An imported object lives in a folder ``<name>/`` holding ``object.json``::

    {"format": "scene3d-object", "version": 1, "name": "ycb_banana", "category": "banana",
     "kind": "mesh", "file": "model.glb", "source": {...}}

``kind`` is ``mesh`` (``model.glb``: metres, object frame, texture embedded) or
``sprite`` (``sprite.png``: straight-alpha RGBA crop, with ``"height_m"``). A multi-view
sprite adds ``"views"``: one ``{"file": "views/NP1_123.png", "elevation_deg": 13.0,
"azimuth_deg": 123.0}`` per photograph (all at one pixel scale, taken from one distance);
``sprite.png`` is then its lowest view, whose pixel height spans ``height_m``.

A mesh is refused, in one line, when it cannot be an object standing on a surface: no
faces, non-finite vertices, no area, a convex hull thinner than MIN_THICKNESS_M (flat,
collinear or degenerate), a size outside PLAUSIBLE_SIZE_M, or a texture it names that
cannot be read or is over the pixel budget (trimesh would drop it silently). A mesh that
is not closed (an open-topped mug, a scan with holes) is accepted, with a note.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import trimesh
from PIL import Image

from scene3d.errors import InputError, excerpt, one_line
from scene3d.io.files import read_json_object, spec_member, spec_number, spec_text, write_member
from scene3d.io.images import check_pixels, encode_png, read_image, read_rgb
from scene3d.io.names import check_category
from scene3d.objects import (
    MAX_TEXTURE_PX,
    ObjectAsset,
    limit_texture,
    multi_view_sprite,
    sprite_asset,
    white_material,
)

FORMAT_NAME = "scene3d-object"
FORMAT_VERSION = 1
UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
"""Metres per declared mesh unit."""
PLAUSIBLE_SIZE_M = (0.01, 2.5)
"""Longest extent, in metres, of a graspable or household object; outside it the unit is suspect
(and the range of a sprite's height)."""
MIN_THICKNESS_M = 0.0005
"""Thinnest convex hull accepted (twice its volume over its area: a slab's thickness, a rod's radius)."""
OBJECT_FILE_FIELD = "file"
"""The field of object.json naming the model or sprite file."""
_TEXTURE_FAILURES = (
    "failed to load image",
    "unable to load image",
    "unable to load materials",
    "`image/ktx2` textures are unsupported",
)
"""How trimesh's log starts when it drops a texture or a material it could not read."""
BIGBIRD_ELEVATIONS_DEG = {"NP1": 13.0, "NP2": 32.0, "NP3": 51.0, "NP4": 70.0, "NP5": 89.0}
"""Elevation over the turntable of BigBird's five cameras, degrees, measured from the ellipse
the turntable's plate makes in their photographs (width over height of its outline)."""
VIEW_FILE = re.compile(r"(NP[1-5])_(\d{1,3})\.(jpg|jpeg|png)", re.IGNORECASE)
"""A BigBird photograph's file name: camera and turntable angle in degrees, ``NP2_342.jpg``."""
UP_AXES = {
    "x": [1, 0, 0],
    "y": [0, 1, 0],
    "z": [0, 0, 1],
    "-x": [-1, 0, 0],
    "-y": [0, -1, 0],
    "-z": [0, 0, -1],
}


class _TextureLog(logging.Handler):
    """Collects what trimesh logs when it drops a texture or material it could not read."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.failures: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if message.startswith(_TEXTURE_FAILURES):
            cause = record.exc_info[1] if record.exc_info else None
            self.failures.append(f"{message} ({type(cause).__name__}: {cause})" if cause else message)


@contextlib.contextmanager
def _texture_failures() -> Iterator[list[str]]:
    """The texture failures trimesh logs in the block (its log goes nowhere else meanwhile)."""
    logger = logging.getLogger("trimesh")
    handler = _TextureLog()
    level, propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    try:
        yield handler.failures
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate


def _load_trimesh(path: Path) -> trimesh.Trimesh:
    if path.is_dir():
        raise InputError(path, "is a folder, not a mesh file")
    if not path.is_file():
        raise InputError(path, "file not found" if path.parent.is_dir() else "no such file or folder")
    if path.suffix.lower() not in {".obj", ".glb", ".gltf", ".ply"}:
        raise InputError(path, f"unsupported mesh format {path.suffix!r} (use OBJ, GLB/glTF or PLY)")
    with _texture_failures() as failures:
        try:
            loaded = trimesh.load(path, force="mesh", process=False)
        except Exception as error:  # trimesh raises many types for malformed files
            raise InputError(
                path, f"not a readable mesh ({type(error).__name__}: {one_line(str(error), 100)})"
            ) from None
    if failures:
        raise InputError(path, f"its texture or material cannot be read: {one_line(failures[0], 120)}")
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(path, "mesh has no faces")
    if not np.all(np.isfinite(loaded.vertices)):
        raise InputError(path, "mesh has NaN or infinite vertex coordinates")
    return loaded


def check_shape(path: Path, mesh: trimesh.Trimesh) -> None:
    """InputError naming ``path`` unless the mesh (metres) has area and a convex hull at least
    MIN_THICKNESS_M thick: a flat, collinear or otherwise degenerate mesh has nothing to stand on."""
    if not mesh.area > 0:
        raise InputError(path, "mesh has no area (all its faces are degenerate)")
    try:
        with np.errstate(all="ignore"):  # a flat hull's mass properties divide by its zero volume
            hull = mesh.convex_hull
            thickness = 2.0 * hull.volume / hull.area
    except Exception:  # qhull refuses points that span no volume
        thickness = 0.0
    if not thickness >= MIN_THICKNESS_M:
        raise InputError(
            path,
            f"mesh is flat or degenerate (its convex hull is {thickness:.2g} m thick, at least "
            f"{MIN_THICKNESS_M} m needed): an object needs volume to stand on a surface",
        )


def is_closed(mesh: trimesh.Trimesh) -> bool:
    """Whether the mesh encloses a volume (watertight once coincident vertices are merged)."""
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=True).is_watertight


def _metric_material(path: Path, mesh: trimesh.Trimesh) -> None:
    """Give a textured mesh a full-brightness PBR material with its texture at most MAX_TEXTURE_PX;
    InputError naming ``path`` if the texture is over the pixel budget or cannot be decoded."""
    visual = mesh.visual
    if not isinstance(visual, trimesh.visual.TextureVisuals) or visual.uv is None:
        return
    material = visual.material
    image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
    if image is None:
        return
    check_pixels(f"{path} (texture)", *image.size)
    try:
        texture = limit_texture(image)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as error:
        raise InputError(path, f"its texture cannot be decoded ({one_line(str(error), 100)})") from None
    mesh.visual = trimesh.visual.TextureVisuals(uv=visual.uv, material=white_material(texture))


def to_object_frame(mesh: trimesh.Trimesh, up_axis: str) -> trimesh.Trimesh:
    """The mesh rotated so ``up_axis`` becomes +z, then moved to rest on z = 0 centred on the z axis."""
    rotation = trimesh.geometry.align_vectors(UP_AXES[up_axis], [0, 0, 1])
    mesh.apply_transform(rotation)
    low, high = mesh.bounds
    mesh.apply_translation([-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]])
    return mesh


def import_mesh(path: Path, unit: str, name: str, category: str, up_axis: str = "z") -> ObjectAsset:
    """Load an OBJ/GLB/PLY mesh declared in ``unit``, validated, in the object frame (metres)."""
    path = Path(path)
    check_category(path, category)
    if unit not in UNITS_M:
        raise InputError(path, f"unknown unit {unit!r} (use one of {', '.join(UNITS_M)})")
    if up_axis not in UP_AXES:
        raise InputError(path, f"unknown up axis {up_axis!r} (use one of {', '.join(UP_AXES)})")
    mesh = _load_trimesh(path)
    mesh.apply_scale(UNITS_M[unit])
    check_shape(path, mesh)
    longest = float(mesh.extents.max())
    low, high = PLAUSIBLE_SIZE_M
    if not low <= longest <= high:
        guesses = [u for u, s in UNITS_M.items() if low <= longest / UNITS_M[unit] * s <= high]
        hint = f"; as {' or '.join(guesses)} it would be plausible" if guesses else ""
        raise InputError(
            path, f"mesh is {longest:.4g} m long in declared unit {unit!r}, outside {low}-{high} m{hint}"
        )
    _metric_material(path, mesh)
    return ObjectAsset.from_mesh(name, category, to_object_frame(mesh, up_axis))


def import_notes(asset: ObjectAsset) -> list[str]:
    """What a user should know about an imported asset that is usable but not perfect."""
    notes = []
    if not asset.is_sprite and not is_closed(asset.mesh):
        notes.append(
            f"{asset.name}: the mesh is not closed (open edges or holes), so its centre of mass "
            "and resting probabilities are approximate"
        )
    if asset.resting_note is not None:
        notes.append(f"{asset.name}: {asset.resting_note}")
    return notes


def check_height(where: str | Path, height_m: float) -> float:
    """A sprite's real height in metres if it is within PLAUSIBLE_SIZE_M; InputError if not."""
    low, high = PLAUSIBLE_SIZE_M
    if not low <= height_m <= high:
        raise InputError(where, f"the object's height must be {low}-{high} m, got {height_m:g}")
    return height_m


def refine_mask(
    image_rgb: np.ndarray, mask: np.ndarray, band_px: int = 15, iterations: int = 5
) -> np.ndarray:
    """A crop mask refined by GrabCut (graph cuts on colour models), as the RSS 2017 paper refines BigBird's.

    The given mask seeds it: pixels ``band_px`` inside it are certain object, pixels
    more than ``band_px`` outside certain background, the band between is decided
    by the colour models. The largest connected region is kept, its holes filled.
    Deterministic (OpenCV's GrabCut seeds its own generator).
    """
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band_px + 1, 2 * band_px + 1))
    seed = mask.astype(np.uint8)
    labels = np.full(mask.shape, cv2.GC_BGD, np.uint8)
    labels[cv2.dilate(seed, kernel) > 0] = cv2.GC_PR_BGD
    labels[seed > 0] = cv2.GC_PR_FGD
    labels[cv2.erode(seed, kernel) > 0] = cv2.GC_FGD
    background, foreground = np.zeros((1, 65)), np.zeros((1, 65))
    cv2.setRNGSeed(0)
    bgr = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)
    cv2.grabCut(bgr, labels, None, background, foreground, iterations, cv2.GC_INIT_WITH_MASK)
    refined = np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    count, components, stats, _ = cv2.connectedComponentsWithStats(refined, connectivity=8)
    if count <= 1:
        return mask.astype(bool)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = (components == largest).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros_like(region)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


MIN_OBJECT_SIDE_PX = 16
MIN_OBJECT_PIXELS = 200
"""The least a photographed crop's object may cover: smaller masks are specks, not views."""


def read_crop_mask(path: Path, shape: tuple[int, int], object_is: str) -> np.ndarray:
    """A crop's boolean object mask from a mask image; ``object_is`` "black" (BigBird) or "white"."""
    raw = read_image(path)
    if raw.ndim == 3:
        raw = cv2.cvtColor(raw, cv2.COLOR_BGR2GRAY)
    if raw.shape != shape:
        raise InputError(
            path, f"mask is {raw.shape[1]}x{raw.shape[0]} but the image is {shape[1]}x{shape[0]}"
        )
    white = raw > (raw.max() / 2 if raw.max() > 0 else 0)
    mask = ~white if object_is == "black" else white
    if not mask.any() or mask.all():
        raise InputError(path, f"mask has no {object_is} object pixels and background both")
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    height, width = rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1
    if min(height, width) < MIN_OBJECT_SIDE_PX or np.count_nonzero(mask) < MIN_OBJECT_PIXELS:
        raise InputError(
            path,
            f"mask's object is {width}x{height} pixels ({np.count_nonzero(mask)} in all): too small to be a "
            f"view of an object (at least {MIN_OBJECT_SIDE_PX} pixels a side and {MIN_OBJECT_PIXELS} in all)",
        )
    return mask


def cut_crop(
    image_path: Path, mask_path: Path, object_is: str = "black", refine: bool = True, margin_px: int = 2
) -> np.ndarray:
    """A photographed crop as straight-alpha RGBA (H, W, 4) uint8 at full resolution, cut to
    its mask's box plus ``margin_px``; the mask refined with :func:`refine_mask` unless
    ``refine`` is False."""
    rgb = read_rgb(Path(image_path))
    mask = read_crop_mask(Path(mask_path), rgb.shape[:2], object_is)
    if refine:
        mask = refine_mask(rgb, mask)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    top, bottom = max(0, rows[0] - margin_px), min(mask.shape[0], rows[-1] + 1 + margin_px)
    left, right = max(0, cols[0] - margin_px), min(mask.shape[1], cols[-1] + 1 + margin_px)
    return np.ascontiguousarray(np.dstack([rgb, mask.astype(np.uint8) * 255])[top:bottom, left:right])


def import_crop(
    image_path: Path,
    mask_path: Path,
    height_m: float,
    name: str,
    category: str,
    object_is: str = "black",
    refine: bool = True,
) -> ObjectAsset:
    """A sprite from a photographed crop and its mask (BigBird style: JPEG + PBM, object black),
    cut by :func:`cut_crop` and downscaled to the texture limit."""
    check_category(image_path, category)
    check_height(image_path, height_m)
    rgba = np.asarray(limit_texture(Image.fromarray(cut_crop(image_path, mask_path, object_is, refine))))
    return sprite_asset(name, category, rgba, height_m)


def find_views(folder: Path) -> list[tuple[Path, Path, float, float]]:
    """BigBird photographs in ``folder``: (image, mask, elevation, turntable angle in degrees)
    for every ``NPk_A.jpg`` with its mask beside it (``NPk_A.pbm``) or in ``masks/``
    (``NPk_A_mask.pbm``, BigBird's layout), ordered by camera and angle."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "not a folder (expected BigBird photographs NP1_0.jpg ... and their masks)")
    views = []
    for image in sorted(folder.iterdir()):
        match = VIEW_FILE.fullmatch(image.name)
        if match is None:
            continue
        camera, angle = match.group(1).upper(), int(match.group(2))
        if angle >= 360:
            raise InputError(image, f"turntable angle {angle} is not 0-359 degrees")
        masks = [folder / f"{image.stem}.pbm", folder / "masks" / f"{image.stem}_mask.pbm"]
        mask = next((m for m in masks if m.is_file()), None)
        if mask is None:
            raise InputError(image, f"no mask beside it ({masks[0].name}) or in masks/ ({masks[1].name})")
        views.append((image, mask, BIGBIRD_ELEVATIONS_DEG[camera], float(angle)))
    if not views:
        raise InputError(folder, "no BigBird photographs in it (NP1_0.jpg ... NP5_357.jpg, with masks)")
    return sorted(views, key=lambda view: (view[2], view[3]))


def import_views(
    folder: Path, height_m: float, name: str, category: str, object_is: str = "black", refine: bool = True
) -> ObjectAsset:
    """A multi-view sprite from a folder of BigBird photographs (:func:`find_views`).

    Every view is cut by :func:`cut_crop` and all are downscaled by one factor (the largest
    fitting the texture limit), so they keep one pixel scale; ``height_m`` is the object's
    height as the lowest camera sees it.
    """
    check_category(folder, category)
    check_height(folder, height_m)
    views = find_views(folder)
    crops = [cut_crop(image, mask, object_is, refine) for image, mask, _, _ in views]
    scale = min(1.0, MAX_TEXTURE_PX / max(max(crop.shape[:2]) for crop in crops))
    photographs = [
        (_scaled(crop, scale), elevation, azimuth)
        for crop, (_, _, elevation, azimuth) in zip(crops, views, strict=True)
    ]
    return multi_view_sprite(name, category, photographs, height_m)


def _scaled(rgba: np.ndarray, scale: float) -> np.ndarray:
    """``rgba`` resized by ``scale`` (area filter), unchanged at 1."""
    if scale >= 1.0:
        return rgba
    image = Image.fromarray(rgba)
    size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
    return np.asarray(image.resize(size, Image.Resampling.BOX))


def view_file(index: int, elevation_deg: float, azimuth_deg: float) -> str:
    """The member of an object folder holding a multi-view sprite's ``index``-th view."""
    return f"views/{index:02d}_elevation{elevation_deg:g}_azimuth{azimuth_deg:g}.png"


def save_object(asset: ObjectAsset, folder: Path, source: dict) -> None:
    """Write ``asset`` into ``folder`` in the object folder format."""
    folder = Path(folder)
    spec = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "name": asset.name, "category": asset.category}
    if asset.is_sprite:
        spec.update(kind="sprite", file="sprite.png", height_m=asset.height_m)
        write_member(folder, "sprite.png", _sprite_png(asset))
        views = []
        for index, view in enumerate(asset.views):
            member = view_file(index, view.elevation_deg, view.azimuth_deg)
            write_member(folder, member, _sprite_png(view.asset))
            views.append(
                {"file": member, "elevation_deg": view.elevation_deg, "azimuth_deg": view.azimuth_deg}
            )
        if views:
            spec["views"] = views
    else:
        spec.update(kind="mesh", file="model.glb")
        write_member(folder, "model.glb", asset.mesh.export(file_type="glb"))
    spec["source"] = source
    write_member(folder, "object.json", (json.dumps(spec, indent=2) + "\n").encode())


def _sprite_png(asset: ObjectAsset) -> bytes:
    return encode_png(asset.sprite_rgba)


def _read_sprite(file: Path) -> np.ndarray:
    """A sprite PNG as straight-alpha RGBA; InputError if it has no alpha."""
    bgra = read_image(file)
    if bgra.ndim != 3 or bgra.shape[2] != 4:
        raise InputError(file, "sprite must be an RGBA PNG")
    return cv2.cvtColor(bgra, cv2.COLOR_BGRA2RGBA)


def _read_views(folder: Path, spec_path: Path, entries: object) -> list[tuple[np.ndarray, float, float]]:
    """The photographs a multi-view sprite's ``"views"`` names: (RGBA, elevation, azimuth)."""
    if not isinstance(entries, list) or not entries:
        raise InputError(spec_path, "'views' must be a non-empty list")
    photographs = []
    for number, entry in enumerate(entries):
        where = f"views[{number}]"
        if not isinstance(entry, dict):
            raise InputError(spec_path, f"{where} must be an object with file, elevation_deg, azimuth_deg")
        elevation = spec_number(spec_path, f"{where}.elevation_deg", entry.get("elevation_deg"))
        azimuth = spec_number(spec_path, f"{where}.azimuth_deg", entry.get("azimuth_deg"))
        if not (0.0 <= elevation <= 90.0 and 0.0 <= azimuth < 360.0):
            raise InputError(spec_path, f"{where}: elevation must be 0-90 and azimuth 0-360 degrees")
        file = spec_member(folder, spec_path, f"{where}.file", entry.get("file"))
        photographs.append((_read_sprite(file), elevation, azimuth))
    return photographs


def load_object(folder: Path) -> ObjectAsset:
    """Load an object folder written by :func:`save_object`; InputError naming the file if
    its description or its mesh or sprite is not as that wrote it."""
    folder = Path(folder)
    spec_path = folder / "object.json"
    spec = read_json_object(spec_path)
    if spec.get("format") != FORMAT_NAME or spec.get("version") != FORMAT_VERSION:
        raise InputError(spec_path, f"expected format {FORMAT_NAME!r} version {FORMAT_VERSION}")
    name, category = (
        spec_text(spec_path, "name", spec.get("name")),
        check_category(spec_path, spec.get("category")),
    )
    file = spec_member(folder, spec_path, OBJECT_FILE_FIELD, spec.get(OBJECT_FILE_FIELD))
    if spec.get("kind") == "sprite":
        height_m = check_height(spec_path, spec_number(spec_path, "height_m", spec.get("height_m")))
        if "views" in spec:
            return multi_view_sprite(name, category, _read_views(folder, spec_path, spec["views"]), height_m)
        return sprite_asset(name, category, _read_sprite(file), height_m)
    if spec.get("kind") != "mesh":
        raise InputError(spec_path, f"'kind' must be 'mesh' or 'sprite', got {excerpt(spec.get('kind'))}")
    mesh = _load_trimesh(file)
    check_shape(file, mesh)
    _metric_material(file, mesh)
    return ObjectAsset.from_mesh(name, category, mesh)
