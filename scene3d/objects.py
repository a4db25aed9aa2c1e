"""Object assets: metric, textured meshes or photographed sprites, with a category.

Object frame: metres, z up, the base resting on z = 0 and centred on the z axis,
so an upright pose maps the object's z axis to the support surface's normal.
A sprite is a flat cut-out standing in the x-z plane, its printed side facing -y; a
sprite photographed from above leans back (about its bottom edge, away from -y) by the
elevation it was photographed from, so that it faces a camera there. A multi-view sprite
is several such photographs of one object (BigBird's five cameras at their elevations, its
turntable's angles): placement draws the view nearest the camera's elevation over the
object, and never uses the object where no view comes close (see scene3d.placement).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
import shapely
import trimesh
from PIL import Image
from scipy.spatial import ConvexHull, QhullError
from shapely.geometry import Polygon

from scene3d.errors import InputError
from scene3d.store.cache import cache_key, cached_arrays

MAX_TEXTURE_PX = 1024
"""Textures are stored at most this large: plenty for objects seen in 640x480 frames."""
MAX_HULL_FACES = 20000
"""Stable poses are searched only on convex hulls of at most this many faces (a few seconds;
the YCB banana's has 6554, about 0.9 s); a larger hull lies only upright."""


@dataclass(frozen=True, eq=False)
class RestingPose:
    """One way an object rests on a flat surface.

    Attributes:
        transform: 4x4 rest-from-object transform; the rest frame has the resting mesh on
            z = 0, centred on the z axis.
        footprint_radius_m, height_m: the resting mesh's footprint radius and height.
        probability: trimesh's estimate of how often a dropped object lands this way
            (1 for upright, which is chosen by a separate weight).
    """

    transform: np.ndarray
    footprint_radius_m: float
    height_m: float
    probability: float


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """A textured triangle mesh in metres (object frame above) with its category.

    Attributes:
        name: unique asset name, e.g. ``soda_can_0``.
        category: detector class name, e.g. ``can``.
        mesh: trimesh with TextureVisuals or sRGB colours per vertex (BOP scans); base on z = 0.
        footprint_radius_m: radius of the smallest z-axis-centred disc holding the
            mesh's projection on z = 0 (used for collision tests).
        height_m: extent along z.
        sprite_rgba: for a sprite, its straight-alpha RGBA crop (H, W, 4) uint8; None for meshes.
        views: for a multi-view sprite, every photograph of it (this asset being the one from
            the lowest elevation); empty otherwise.
    """

    name: str
    category: str
    mesh: trimesh.Trimesh
    footprint_radius_m: float
    height_m: float
    sprite_rgba: np.ndarray | None = None
    views: tuple[SpriteView, ...] = ()

    @classmethod
    def from_mesh(
        cls, name: str, category: str, mesh: trimesh.Trimesh, sprite_rgba: np.ndarray | None = None
    ) -> ObjectAsset:
        """Wrap a mesh already in the object frame, measuring its footprint and height."""
        vertices = mesh.vertices
        radius = float(np.max(np.linalg.norm(vertices[:, :2], axis=1)))
        height = float(vertices[:, 2].max() - vertices[:, 2].min())
        return cls(name, category, mesh, radius, height, sprite_rgba)

    @property
    def resting_poses(self) -> tuple[RestingPose, ...]:
        """Ways the object can lie on a flat surface: upright first, then trimesh's stable
        poses that are not upright, each with its probability (sprites: upright only)."""
        return self._resting[0]

    @property
    def resting_note(self) -> str | None:
        """Why a mesh lies only upright although it is not a sprite (None if it does not)."""
        return self._resting[1]

    @cached_property
    def _resting(self) -> tuple[tuple[RestingPose, ...], str | None]:
        """The resting poses and the note; the search is bounded (see _stable_poses)."""
        upright = RestingPose(np.eye(4), self.footprint_radius_m, self.height_m, 1.0)
        if self.is_sprite:
            return (upright,), None
        stable, note = _stable_poses(self.mesh)
        if stable is None:
            return (upright,), note
        transforms, probabilities = stable
        poses = [upright]
        for transform, probability in zip(transforms, probabilities, strict=True):
            if transform[:3, 2] @ [0.0, 0.0, 1.0] > 0.99:  # the object's z axis stays up
                continue
            vertices = self.mesh.vertices @ transform[:3, :3].T + transform[:3, 3]
            low, high = vertices.min(axis=0), vertices.max(axis=0)
            transform = transform.copy()
            transform[:3, 3] -= [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]]
            centred = vertices - [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]]
            radius = float(np.max(np.linalg.norm(centred[:, :2], axis=1)))
            poses.append(RestingPose(transform, radius, float(high[2] - low[2]), float(probability)))
        return tuple(poses), None

    @cached_property
    def hull_vertices(self) -> np.ndarray:
        """The mesh's vertices on its convex hull (K, 3), object frame: every extreme point of
        a projection of the object (parallel or perspective, in front of the camera) is one of
        them, so outlines and boxes need only these. All vertices for a flat mesh (a sprite)."""
        vertices = np.asarray(self.mesh.vertices)
        try:
            return vertices[ConvexHull(vertices).vertices]
        except QhullError:
            return vertices

    @property
    def is_sprite(self) -> bool:
        """Whether this is a flat photographed cut-out rather than a 3D mesh."""
        return self.sprite_rgba is not None


def _stable_poses(mesh: trimesh.Trimesh) -> tuple[tuple[np.ndarray, np.ndarray] | None, str | None]:
    """trimesh's stable poses (transforms, probabilities), or None and why they were not searched.

    The search is bounded: trimesh loops until its centre of mass lies strictly inside the
    convex hull, so it is given a centre that does (the mesh's own, else the hull's, for an
    open or inside-out mesh), and hulls over MAX_HULL_FACES are not searched.
    """
    hull = mesh.convex_hull
    if len(hull.faces) > MAX_HULL_FACES:
        return (
            None,
            f"its convex hull has {len(hull.faces)} faces (over {MAX_HULL_FACES}), so it lies only upright",
        )
    for centre in (mesh.center_mass, hull.center_mass):
        inside = np.einsum("ij,ij->i", centre - hull.triangles_center, hull.face_normals) < 0
        if np.all(np.isfinite(centre)) and np.all(inside):
            return _searched_stable_poses(mesh, centre), None
    return None, "it has no inside to rest on (a degenerate hull), so it lies only upright"


def _plausible_poses(arrays: dict[str, np.ndarray]) -> bool:
    """Whether cached stable poses look like trimesh's: K >= 1 float64 rigid transforms (4x4,
    rotation with determinant +1, bottom row 0 0 0 1, translation within 100 m) and K float64
    probabilities in [0, 1] with a sum in (0, 1]."""
    transforms, probabilities = arrays["transforms"], arrays["probabilities"]
    if transforms.dtype != np.float64 or probabilities.dtype != np.float64:
        return False
    if transforms.ndim != 3 or transforms.shape[1:] != (4, 4) or probabilities.shape != transforms.shape[:1]:
        return False
    if len(transforms) == 0 or not (np.all(np.isfinite(transforms)) and np.all(np.isfinite(probabilities))):
        return False
    rotations = transforms[:, :3, :3]
    return bool(
        np.allclose(rotations @ rotations.transpose(0, 2, 1), np.eye(3), atol=1e-6)
        and np.allclose(np.linalg.det(rotations), 1.0, atol=1e-6)
        and np.array_equal(transforms[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (len(transforms), 1)))
        and np.all(np.abs(transforms[:, :3, 3]) <= 100.0)
        and np.all((probabilities >= 0) & (probabilities <= 1))
        and 0 < probabilities.sum() <= 1 + 1e-6
    )


def _searched_stable_poses(mesh: trimesh.Trimesh, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's stable poses of ``mesh`` about ``centre``: transforms (K, 4, 4) and their
    probabilities (K,). The search is seconds for a large mesh, so its result is kept in the
    cache on disk (scene3d.store.cache), keyed by the mesh, the centre and trimesh's version."""
    key = cache_key(
        "stable_poses",
        trimesh.__version__,
        np.ascontiguousarray(mesh.vertices, np.float64).tobytes(),
        np.ascontiguousarray(mesh.faces, np.int64).tobytes(),
        np.asarray(centre, np.float64).tobytes(),
    )

    def search() -> dict[str, np.ndarray]:
        transforms, probabilities = trimesh.poses.compute_stable_poses(mesh, center_mass=centre)
        return {
            "transforms": np.asarray(transforms, np.float64),
            "probabilities": np.asarray(probabilities, np.float64),
        }

    found = cached_arrays("stable_poses", key, ("transforms", "probabilities"), search, _plausible_poses)
    return found["transforms"], found["probabilities"]


@dataclass(frozen=True, eq=False)
class SpriteView:
    """One photograph of a multi-view sprite: the sprite of it (its card leaning back by the
    elevation) and where the camera stood, degrees: above the object's base plane, and the
    turntable's angle."""

    asset: ObjectAsset
    elevation_deg: float
    azimuth_deg: float


def white_material(texture_rgb: np.ndarray | Image.Image) -> trimesh.visual.material.PBRMaterial:
    """A matte PBR material showing ``texture_rgb`` at full brightness (white base colour)."""
    image = texture_rgb if isinstance(texture_rgb, Image.Image) else Image.fromarray(texture_rgb)
    return trimesh.visual.material.PBRMaterial(
        baseColorTexture=image, baseColorFactor=[255, 255, 255, 255], metallicFactor=0.0, roughnessFactor=0.6
    )


def limit_texture(image: Image.Image, max_px: int = MAX_TEXTURE_PX) -> Image.Image:
    """``image`` in RGB(A), downscaled (area filter) so its longer side is at most ``max_px``."""
    image = image.convert("RGBA" if "A" in image.getbands() else "RGB")
    scale = max_px / max(image.size)
    if scale >= 1:
        return image
    return image.resize((round(image.width * scale), round(image.height * scale)), Image.Resampling.BOX)


def _outline_polygons(alpha_mask: np.ndarray, tolerance_px: float) -> list[Polygon]:
    """Polygons (pixel coordinates, with holes) of each outer region of a boolean mask."""
    contours, hierarchy = cv2.findContours(alpha_mask.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []

    def ring(index: int) -> np.ndarray:
        return cv2.approxPolyDP(contours[index], tolerance_px, True).reshape(-1, 2).astype(np.float64)

    polygons = []
    for index, link in enumerate(hierarchy[0]):
        if link[3] >= 0 or len(ring(index)) < 3:
            continue
        holes = [ring(j) for j, other in enumerate(hierarchy[0]) if other[3] == index and len(ring(j)) >= 3]
        polygon = Polygon(ring(index), holes).buffer(0)
        polygons.extend(getattr(polygon, "geoms", [polygon]))
    return [p for p in polygons if isinstance(p, Polygon) and p.area > 1.0]


def sprite_asset(
    name: str,
    category: str,
    rgba: np.ndarray,
    height_m: float,
    elevation_deg: float = 0.0,
    metres_per_px: float | None = None,
) -> ObjectAsset:
    """A sprite: the crop's opaque silhouette (alpha >= 128) as a flat textured mesh.

    The silhouette stands in the x-z plane, its top-to-bottom pixel extent scaled to
    ``height_m`` (or each pixel ``metres_per_px``), base on z = 0, centred on x = 0, printed
    side facing -y, then leaning back about its bottom edge by ``elevation_deg`` (the camera's
    elevation over the object when it was photographed). Its outline follows the mask's pixel
    edges to within half a crop pixel, so a rendered sprite's mask is its alpha mask.
    """
    if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.dtype != np.uint8:
        raise ValueError(f"sprite needs an RGBA uint8 image, got {rgba.dtype} {rgba.shape}")
    if not height_m > 0:
        raise InputError(name, f"sprite height must be positive, got {height_m} m")
    polygons = [
        shapely.affinity.translate(p, 0.5, 0.5).buffer(0.5, join_style="mitre")
        for p in _outline_polygons(rgba[..., 3] >= 128, 0.5)
    ]
    if not polygons:
        raise InputError(name, "sprite alpha mask is empty")
    triangulated = [trimesh.creation.triangulate_polygon(p, engine="earcut") for p in polygons]
    sizes = np.cumsum([0] + [len(v) for v, _ in triangulated])
    edges_px = np.concatenate([v for v, _ in triangulated])  # pixel-edge coordinates, y down
    faces = np.concatenate([f + start for (_, f), start in zip(triangulated, sizes, strict=False)])
    rows, cols = rgba.shape[:2]
    top, bottom = edges_px[:, 1].min(), edges_px[:, 1].max()
    left, right = edges_px[:, 0].min(), edges_px[:, 0].max()
    scale = height_m / (bottom - top) if metres_per_px is None else metres_per_px
    up_card = (bottom - edges_px[:, 1]) * scale
    lean = np.radians(elevation_deg)
    vertices = np.stack(
        [(edges_px[:, 0] - (left + right) / 2) * scale, up_card * np.sin(lean), up_card * np.cos(lean)],
        axis=1,
    )
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if mesh.face_normals @ [0.0, -np.cos(lean), np.sin(lean)] @ np.ones(len(faces)) < 0:
        mesh.invert()
    uv = np.stack([edges_px[:, 0] / cols, 1.0 - edges_px[:, 1] / rows], axis=1)
    mesh.visual = trimesh.visual.TextureVisuals(
        uv=uv, material=white_material(np.ascontiguousarray(rgba[..., :3]))
    )
    return ObjectAsset.from_mesh(name, category, mesh, rgba)


def multi_view_sprite(
    name: str, category: str, photographs: list[tuple[np.ndarray, float, float]], height_m: float
) -> ObjectAsset:
    """A multi-view sprite of (RGBA crop, elevation, turntable angle in degrees) photographs, all
    taken from the same distance: the lowest one's pixel height spans ``height_m`` and every
    view has its pixel size. The asset returned is the lowest view, holding them all."""
    ordered = sorted(photographs, key=lambda p: (p[1], p[2]))
    lowest = ordered[0][0][..., 3] >= 128
    rows = np.flatnonzero(lowest.any(axis=1))
    if rows.size == 0:
        raise InputError(name, "sprite alpha mask is empty")
    metres_per_px = height_m / (rows[-1] - rows[0] + 1)
    views = tuple(
        SpriteView(sprite_asset(name, category, rgba, height_m, elevation, metres_per_px), elevation, azimuth)
        for rgba, elevation, azimuth in ordered
    )
    first = views[0].asset
    return ObjectAsset(
        first.name, category, first.mesh, first.footprint_radius_m, height_m, first.sprite_rgba, views
    )
