"""A scene's analysis and preparation, kept in the cache (scene3d.store.cache) between jobs and
shared between a job's worker processes.

:func:`analysed_scene` is scene3d.geometry.analyse_scene, :func:`prepared_scene`
scene3d.pipeline.prepare_scene, with the same results to the bit: an entry is keyed by
everything the result depends on, the scene's content (every array and value of the Scene),
the parameters, scene3d's own source files and the versions of the libraries they call, so a
change to any of them computes the result again. A scene without a support surface is not
kept (its InputError is raised again each time).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from pathlib import Path

import cv2
import numpy as np
import scipy
import shapely
from scipy.spatial import cKDTree

from scene3d.appearance import BlurNoiseProfile
from scene3d.compose import OcclusionReference
from scene3d.geometry import Gravity, Plane, PlaneParams, SceneGeometry, SupportSurface, analyse_scene
from scene3d.pipeline import CompositeParams, PreparedScene, prepare_scene
from scene3d.placement import PLACEMENT_RECORDS, PlacementSpace, PlaneEvidence, PlaneObstacles, SupportCells
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor
from scene3d.store.cache import cache_key, cached_record, record_digest

SCENES_CACHE_BYTES = 1 << 30
"""Most the cache keeps of scene analyses and preparations (1 GiB, a few dozen scenes; a
kitchen of 640 x 480 takes about 40 MB): the least recently used go first."""

GEOMETRY_CLASSES = (SceneGeometry, Gravity, Plane, SupportSurface)
"""The dataclasses a SceneGeometry is made of."""

PREPARATION_CLASSES = (PreparedScene, *PLACEMENT_RECORDS, OcclusionReference, BlurNoiseProfile, DepthSensor)
"""The dataclasses a PreparedScene is made of, its surfaces left out (they are
the geometry's targets)."""


@functools.cache
def code_digest() -> str:
    """A SHA-256 (hex) over scene3d's Python sources and the versions of the libraries that
    compute what is kept: any change of code computes the entries again."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for library in (np, scipy, shapely, cv2):  # what the analysis and preparation call
        digest.update(f"{library.__name__} {library.__version__}\n".encode())
    return digest.hexdigest()


def scene_digest(scene: Scene) -> str:
    """A SHA-256 (hex) over every field of ``scene``: arrays by dtype, shape and bytes, the
    other values by their repr (exact for floats)."""
    digest = hashlib.sha256()
    for field in dataclasses.fields(scene):
        value = getattr(scene, field.name)
        if isinstance(value, np.ndarray):
            text = f"{field.name} {value.dtype.str} {value.shape}\n"
            digest.update(text.encode() + np.ascontiguousarray(value).tobytes())
        else:
            digest.update(f"{field.name} {value!r}\n".encode())
    return digest.hexdigest()


def _array(value: object, kind: str, ndim: int, finite: bool = False) -> bool:
    """Whether ``value`` is an array of dtype kind ``kind`` ("f", "i", "b") and ``ndim``
    dimensions (all values finite, with ``finite``)."""
    return (
        isinstance(value, np.ndarray)
        and value.dtype.kind == kind
        and value.ndim == ndim
        and (not finite or bool(np.all(np.isfinite(value))))
    )


def _vector(value: object) -> bool:
    return _array(value, "f", 1, finite=True) and value.shape == (3,)


def _points(value: object) -> bool:
    """Finite plane points (N, 2)."""
    return _array(value, "f", 2, finite=True) and value.shape[1] == 2


def _number(value: object) -> bool:
    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and np.isfinite(value)


def _optional(value: object, check) -> bool:
    return value is None or check(value)


def _tree(tree: object) -> bool:
    return tree is None or (isinstance(tree, cKDTree) and _points(tree.data))


def _surface(surface: object, image_shape: tuple[int, ...]) -> bool:
    return (
        isinstance(surface, SupportSurface)
        and all(_vector(getattr(surface, name)) for name in ("normal", "origin_m", "axis_u", "axis_v"))
        and _number(surface.offset_m)
        and _points(surface.polygon_uv_m)
        and isinstance(surface.holes_uv_m, tuple)
        and all(_points(hole) for hole in surface.holes_uv_m)
        and _array(surface.mask, "b", 2)
        and surface.mask.shape == image_shape
        and _optional(surface.label, lambda label: isinstance(label, str))
        and isinstance(surface.kind, str)
        and isinstance(surface.plane_support, int)
        and _optional(surface.height_above_floor_m, _number)
        and _optional(surface.free_height_m, _number)
    )


def _plausible_geometry(geometry: object, scene: Scene) -> bool:
    """Whether a SceneGeometry read back is made as analyse_scene makes one (types, dtypes,
    shapes, finite values, targets among the surfaces); values are not checked further (see
    docs/reliability.md)."""
    if not isinstance(geometry, SceneGeometry) or not isinstance(geometry.gravity, Gravity):
        return False
    gravity = geometry.gravity
    return (
        _vector(gravity.down)
        and abs(float(np.linalg.norm(gravity.down)) - 1.0) < 1e-6
        and isinstance(gravity.source, str)
        and _number(gravity.confidence)
        and _optional(gravity.given_down, _vector)
        and isinstance(geometry.planes, tuple)
        and all(
            isinstance(plane, Plane)
            and _vector(plane.normal)
            and _number(plane.offset_m)
            and _number(plane.sigma_m)
            and isinstance(plane.support, int)
            for plane in geometry.planes
        )
        and isinstance(geometry.surfaces, tuple)
        and isinstance(geometry.targets, tuple)
        and len(geometry.targets) > 0
        and all(_surface(surface, scene.depth_m.shape) for surface in geometry.surfaces)
        and all(any(target is surface for surface in geometry.surfaces) for target in geometry.targets)
    )


def _plausible_cells(cells: object, count: int) -> bool:
    if not isinstance(cells, SupportCells):
        return False
    columns = (cells.centres_uv_m, cells.owners, cells.clearances_m, cells.see_through_m)
    rows = len(cells.centres_uv_m) if isinstance(cells.centres_uv_m, np.ndarray) else -1
    return (
        _points(cells.centres_uv_m)
        and _array(cells.owners, "i", 1)
        and bool(np.all((cells.owners >= 0) & (cells.owners < count)))
        and _array(cells.clearances_m, "f", 1)
        and _array(cells.see_through_m, "f", 1)
        and _array(cells.grid_rc, "i", 2)
        and cells.grid_rc.shape[1:] == (2,)
        and _array(cells.near_outline, "b", 1)
        and all(len(column) == rows for column in (*columns, cells.grid_rc, cells.near_outline))
        and isinstance(cells.lowest_obstacle_m, dict)
        and all(
            isinstance(plane, int) and 0 <= plane < count and _array(lowest, "f", 2)
            for plane, lowest in cells.lowest_obstacle_m.items()
        )
    )


def _plausible_preparation(
    prepared: object, scene: Scene, targets: tuple[SupportSurface, ...], params: CompositeParams
) -> bool:
    """Whether a PreparedScene read back is made as prepare_scene makes one over ``targets``
    (types, dtypes, shapes, index ranges, finite coordinates); values are not checked further."""
    if not isinstance(prepared, PreparedScene) or not isinstance(prepared.space, PlacementSpace):
        return False
    space, count, image_shape = prepared.space, len(targets), scene.depth_m.shape
    fields = (space.pixel_indices, space.pixel_uv_m, space.obstacles, space.same_plane, space.outline)
    if not all(isinstance(f, tuple) and len(f) == count for f in (*fields, space.hull, space.evidence)):
        return False
    pixels = int(np.prod(image_shape))
    return (
        _number(space.focal_px)
        and space.focal_px > 0
        and all(
            _array(indices, "i", 1)
            and (len(indices) == 0 or (indices.min() >= 0 and indices.max() < pixels))
            and _points(uv)
            and len(uv) == len(indices)
            for indices, uv in zip(space.pixel_indices, space.pixel_uv_m, strict=True)
        )
        and all(
            isinstance(obstacles, PlaneObstacles)
            and _tree(obstacles.tree)
            and _array(obstacles.heights_m, "f", 1)
            and len(obstacles.heights_m) == (0 if obstacles.tree is None else obstacles.tree.n)
            for obstacles in space.obstacles
        )
        and all(
            isinstance(group, tuple)
            and len(group) > 0
            and all(isinstance(j, int) and 0 <= j < count for j in group)
            for group in space.same_plane
        )
        and all(outline.geom_type in ("Polygon", "MultiPolygon") for outline in space.outline)
        and all(hull.geom_type == "Polygon" for hull in space.hull)
        and all(
            isinstance(evidence, PlaneEvidence) and _tree(evidence.see_through) and _tree(evidence.hidden)
            for evidence in space.evidence
        )
        and isinstance(space.cells_by_gap, dict)
        and all(_number(gap) and _plausible_cells(c, count) for gap, c in space.cells_by_gap.items())
        and isinstance(prepared.occlusion, OcclusionReference)
        and all(
            _array(a, "f", 2) and a.shape == image_shape
            for a in (prepared.occlusion.surface_m, prepared.occlusion.tolerance_m)
        )
        and (prepared.blur_noise is None) == (not params.blur_noise)
        and _optional(
            prepared.blur_noise,
            lambda p: isinstance(p, BlurNoiseProfile) and _number(p.blur_sigma_px) and _number(p.noise_sigma),
        )
        and (prepared.depth_sensor is None) == (not params.sensor_depth)
        and _optional(
            prepared.depth_sensor,
            lambda d: (
                isinstance(d, DepthSensor) and all(_number(getattr(d, f.name)) for f in dataclasses.fields(d))
            ),
        )
    )


def analysed_scene(scene: Scene, params: PlaneParams = PlaneParams()) -> SceneGeometry:
    """analyse_scene(scene, params), from the cache when it holds it."""
    key = cache_key("geometry", code_digest(), scene_digest(scene), repr(params))

    return cached_record(
        "scenes",
        key,
        lambda: analyse_scene(scene, params),
        GEOMETRY_CLASSES,
        lambda geometry: _plausible_geometry(geometry, scene),
        SCENES_CACHE_BYTES,
    )


def prepared_scene(scene: Scene, geometry: SceneGeometry, params: CompositeParams) -> PreparedScene:
    """prepare_scene(scene, geometry, params), from the cache when it holds it (the key holds
    the geometry's targets, which the preparation is built over)."""
    inputs = (params.placement.clearance_m, params.occlusion, params.blur_noise, params.sensor_depth)
    key = cache_key(
        "preparation", code_digest(), scene_digest(scene), record_digest(geometry.targets), repr(inputs)
    )

    def compute() -> PreparedScene:  # kept without the scene and geometry it is keyed by
        prepared = prepare_scene(scene, geometry, params)
        space = dataclasses.replace(prepared.space, surfaces=())
        return dataclasses.replace(prepared, scene=None, geometry=None, space=space)

    def plausible(prepared: PreparedScene) -> bool:
        return _plausible_preparation(prepared, scene, geometry.targets, params)

    stored = cached_record("scenes", key, compute, PREPARATION_CLASSES, plausible, SCENES_CACHE_BYTES)
    space = dataclasses.replace(stored.space, surfaces=geometry.targets)
    return dataclasses.replace(stored, scene=scene, geometry=geometry, space=space)
