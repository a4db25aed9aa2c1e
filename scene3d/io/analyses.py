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

from scene3d.geometry import GEOMETRY_RECORDS, PlaneParams, SceneGeometry, analyse_scene
from scene3d.pipeline import PREPARATION_RECORDS, CompositeParams, PreparedScene, prepare_scene
from scene3d.scene import Scene
from scene3d.store.cache import cache_key, cached_record, record_digest

SCENES_CACHE_BYTES = 1 << 30
"""Most the cache keeps of scene analyses and preparations (1 GiB, a few dozen scenes; a
kitchen of 640 x 480 takes about 40 MB): the least recently used go first."""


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


def analysed_scene(scene: Scene, params: PlaneParams = PlaneParams()) -> SceneGeometry:
    """analyse_scene(scene, params), from the cache when it holds it."""
    key = cache_key("geometry", code_digest(), scene_digest(scene), repr(params))

    return cached_record(
        "scenes",
        key,
        lambda: analyse_scene(scene, params),
        GEOMETRY_RECORDS,
        lambda geometry: isinstance(geometry, SceneGeometry) and geometry.plausible(scene.depth_m.shape),
        SCENES_CACHE_BYTES,
    )


def prepared_scene(scene: Scene, geometry: SceneGeometry, params: CompositeParams) -> PreparedScene:
    """prepare_scene(scene, geometry, params), from the cache when it holds it (the key holds
    the geometry's targets, which the preparation is built over)."""
    inputs = (
        params.placement.clearance_m, params.occlusion, params.blur_noise, params.sensor_depth, params.light,
        params.shadow,
    )  # fmt: skip
    key = cache_key(
        "preparation", code_digest(), scene_digest(scene), record_digest(geometry.targets), repr(inputs)
    )

    def compute() -> PreparedScene:  # kept without the scene and geometry it is keyed by
        prepared = prepare_scene(scene, geometry, params)
        space = dataclasses.replace(prepared.space, surfaces=())
        return dataclasses.replace(prepared, scene=None, geometry=None, space=space)

    def plausible(prepared: object) -> bool:
        return isinstance(prepared, PreparedScene) and prepared.plausible(
            scene.depth_m.shape, geometry.targets, params
        )

    stored = cached_record("scenes", key, compute, PREPARATION_RECORDS, plausible, SCENES_CACHE_BYTES)
    space = dataclasses.replace(stored.space, surfaces=geometry.targets)
    return dataclasses.replace(stored, scene=scene, geometry=geometry, space=space)
