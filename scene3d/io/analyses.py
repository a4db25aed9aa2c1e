"""A scene's analysis and preparation, kept in the cache (scene3d.io.cache) between jobs and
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
import open3d
import scipy
import shapely

from scene3d.appearance import SensorProfile
from scene3d.compose import OcclusionReference
from scene3d.geometry import Gravity, Plane, PlaneParams, SceneGeometry, SupportSurface, analyse_scene
from scene3d.io.cache import cache_key, cached_record, record_digest
from scene3d.pipeline import CompositeParams, ScenePreparation, prepare_scene
from scene3d.placement import PLACEMENT_RECORDS
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor

SCENES_CACHE_BYTES = 1 << 30
"""Most the cache keeps of scene analyses and preparations (1 GiB, a few dozen scenes; a
kitchen of 640 x 480 takes about 40 MB): the least recently used go first."""

GEOMETRY_CLASSES = (SceneGeometry, Gravity, Plane, SupportSurface)
"""The dataclasses a SceneGeometry is made of."""

PREPARATION_CLASSES = (ScenePreparation, *PLACEMENT_RECORDS, OcclusionReference, SensorProfile, DepthSensor)
"""The dataclasses a ScenePreparation is made of, its surfaces left out (they are
the geometry's targets)."""


@functools.cache
def code_digest() -> str:
    """A SHA-256 (hex) over scene3d's Python sources and the versions of the libraries that
    compute what is kept: any change of code computes the entries again."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    for library in (np, scipy, shapely, open3d, cv2):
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


def _fits(scene: Scene, masks: list[np.ndarray]) -> bool:
    """Whether per-pixel arrays read back have the scene's image shape."""
    shape = scene.depth_m.shape
    return all(mask.shape == shape for mask in masks)


def analysed_scene(scene: Scene, params: PlaneParams = PlaneParams()) -> SceneGeometry:
    """analyse_scene(scene, params), from the cache when it holds it."""
    key = cache_key("geometry", code_digest(), scene_digest(scene), repr(params))

    def plausible(geometry: SceneGeometry) -> bool:
        return (
            isinstance(geometry, SceneGeometry)
            and len(geometry.targets) > 0
            and _fits(scene, [s.mask for s in geometry.surfaces])
        )

    return cached_record(
        "scenes", key, lambda: analyse_scene(scene, params), GEOMETRY_CLASSES, plausible, SCENES_CACHE_BYTES
    )


def prepared_scene(scene: Scene, geometry: SceneGeometry, params: CompositeParams) -> ScenePreparation:
    """prepare_scene(scene, geometry, params), from the cache when it holds it (the key holds
    the geometry's targets, which the preparation is built over)."""
    inputs = (params.placement.clearance_m, params.occlusion, params.sensor is not None, params.sensor_depth)
    key = cache_key(
        "preparation", code_digest(), scene_digest(scene), record_digest(geometry.targets), repr(inputs)
    )

    def compute() -> ScenePreparation:
        prepared = prepare_scene(scene, geometry, params)
        return dataclasses.replace(prepared, space=dataclasses.replace(prepared.space, surfaces=()))

    def plausible(prepared: ScenePreparation) -> bool:
        space = prepared.space
        return (
            isinstance(prepared, ScenePreparation)
            and len(space.pixel_indices) == len(geometry.targets)
            and _fits(scene, [prepared.occlusion.surface_m, prepared.occlusion.tolerance_m])
        )

    stored = cached_record("scenes", key, compute, PREPARATION_CLASSES, plausible, SCENES_CACHE_BYTES)
    return dataclasses.replace(stored, space=dataclasses.replace(stored.space, surfaces=geometry.targets))
