"""Gravity and support surfaces of a Scene: :func:`analyse_scene`, the geometry stage's entry point.

The stages live in their own modules: the per-pixel cloud (scene3d.point_cloud), plane
fitting (scene3d.plane_fitting), gravity (scene3d.gravity) and support surfaces
(scene3d.support_surfaces), on the records of scene3d.geometry_records; this module chains
them, picks the surfaces objects go on, and is where the rest of scene3d imports them from.

Conventions: camera frame (OpenCV), metres. A plane is ``n . x + d = 0`` with
``n`` the unit normal pointing up (against gravity), so ``n . x + d`` is the
signed height of point ``x`` above the plane. Gravity is a unit vector in the
camera frame pointing down.
"""

from __future__ import annotations

from dataclasses import dataclass

from scene3d.errors import InputError
from scene3d.geometry_records import (
    Gravity,
    Plane,
    PlaneCoordinates,
    PlaneParams,
    SupportSurface,
    plane_frame,
)
from scene3d.gravity import estimate_gravity, refine_gravity
from scene3d.plane_fitting import extract_planes
from scene3d.point_cloud import scene_cloud
from scene3d.scene import Scene
from scene3d.support_surfaces import support_surfaces

__all__ = [
    "GEOMETRY_RECORDS",
    "SUPPORT_LABELS",
    "Gravity",
    "Plane",
    "PlaneCoordinates",
    "PlaneParams",
    "SceneGeometry",
    "SupportSurface",
    "analyse_scene",
    "estimate_gravity",
    "extract_planes",
    "placement_surfaces",
    "plane_frame",
    "refine_gravity",
    "scene_cloud",
    "support_surfaces",
]

SUPPORT_LABELS = ("counter", "table", "desk", "shelves")
"""Semantic classes that may carry objects: the RSS 2017 paper's counter, table and desk,
and (ours) NYU's shelves."""


def placement_surfaces(
    surfaces: list[SupportSurface], params: PlaneParams = PlaneParams()
) -> list[SupportSurface]:
    """The surfaces objects should go on: furniture rather than the floor.

    Surfaces labelled counter/table/desk/shelves when labels name any; otherwise the
    elevated ones at least ``min_furniture_m`` above the floor where it is seen (not a rug or
    a fragment of the floor a few centimetres up; see
    :func:`scene3d.support_surfaces.classify_floor`); otherwise all.
    """
    labelled = [s for s in surfaces if s.label in SUPPORT_LABELS]
    if labelled:
        return labelled
    furniture = [
        s
        for s in surfaces
        if s.kind == "elevated"
        and (s.height_above_floor_m is None or s.height_above_floor_m >= params.min_furniture_m)
    ]
    return furniture or surfaces


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """What the geometry stage knows about a scene; computed once and reused per image.

    ``planes`` are the RANSAC planes gravity was estimated from (none when it was known);
    ``surfaces`` every support surface, ``targets`` those objects are placed on.
    """

    gravity: Gravity
    planes: tuple[Plane, ...]
    surfaces: tuple[SupportSurface, ...]
    targets: tuple[SupportSurface, ...]

    def plausible(self, image_shape: tuple[int, ...]) -> bool:
        """Whether it is made as analyse_scene makes one over an image of ``image_shape``
        (types, dtypes, shapes, finite values, targets among the surfaces), for one read back
        from the cache; values are not checked further (see docs/reliability.md)."""
        return (
            isinstance(self.gravity, Gravity)
            and self.gravity.plausible()
            and isinstance(self.planes, tuple)
            and all(isinstance(plane, Plane) and plane.plausible() for plane in self.planes)
            and isinstance(self.surfaces, tuple)
            and isinstance(self.targets, tuple)
            and len(self.targets) > 0
            and all(
                isinstance(surface, SupportSurface) and surface.plausible(image_shape)
                for surface in self.surfaces
            )
            and all(any(target is surface for surface in self.surfaces) for target in self.targets)
        )


GEOMETRY_RECORDS = (SceneGeometry, Gravity, Plane, SupportSurface)
"""The dataclasses a SceneGeometry is made of (for keeping one, see scene3d.store.cache)."""


def analyse_scene(scene: Scene, params: PlaneParams = PlaneParams()) -> SceneGeometry:
    """Gravity, planes and support surfaces; InputError if no surface can carry objects."""
    cloud = scene_cloud(scene)
    planes = [] if scene.gravity is not None else extract_planes(cloud, params)
    gravity = refine_gravity(cloud, estimate_gravity(scene, planes, params), params)
    surfaces = support_surfaces(scene, cloud, gravity, params)
    targets = placement_surfaces(surfaces, params)
    if not targets:
        raise InputError(scene.scene_id, _no_support_reason(gravity, params))
    return SceneGeometry(gravity, tuple(planes), tuple(surfaces), tuple(targets))


def _no_support_reason(gravity: Gravity, params: PlaneParams) -> str:
    """Why a scene has no support surface, naming the likely cause and the fix."""
    fix = "give 'gravity' (the down direction in the camera frame) in scene.json"
    if gravity.source == "camera-prior":
        return (
            "gravity could not be estimated: no plane in the depth (up to "
            f"{params.max_depth_m} m) could be the floor or a table top; {fix}"
        )
    surface = f"no upward-facing level surface of at least {params.min_area_m2} m^2 below the camera"
    if gravity.source == "planes":
        estimate = f"the gravity estimated from its planes (confidence {gravity.confidence:.2f})"
        return f"{surface} under {estimate}; if it is wrong, {fix}"
    return f"{surface} under the scene's gravity ({gravity.source})"
