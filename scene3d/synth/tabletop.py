"""Tabletop views of the procedural rooms, empty or with library objects standing in them, ray traced.

A simulation of the RSS 2017 paper's real test set (GMU-Kitchens: a camera 0.5-1 m from a table
or counter top with objects on it), since no real frames of that kind are here:

- The camera stands 0.55-0.9 m horizontally from a point on one of the room's support surfaces
  (``RoomSpec.supports``, box parts whose top faces are known rectangles) and 0.35-0.6 m above it,
  looking at it; it stands over the room's floor, clear of the furniture, and sees the point.
- Objects are stood on that surface by a sampler of their own, independent of
  :mod:`scene3d.placement` by design (so a test set does not favour the compositor's placement
  prior): base centres uniform over the rectangle near the point, a uniform yaw, upright, or
  lying in one of trimesh's stable poses for the lying split; an object is refused if its box
  meets the room's furniture and clutter or another object's footprint, or if it does not appear
  in the picture.
- The room is then ray traced WITH the objects as parts of it (lit by its area lights, casting
  shadows, hidden by the furniture, with its sensor noise), and annotated from ray casting the
  same geometry: the visible mask is where the first hit is the object, the full silhouette from
  casting the object alone on a padded canvas.

World frame: metres, +z up (see scene3d.synth.rooms).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from scene3d.annotate import Annotation, visibility_fraction
from scene3d.camera import Intrinsics
from scene3d.composite import Composite
from scene3d.io.catalog import load_objects
from scene3d.io.files import staged_dir
from scene3d.io.folder import write_scene_folder
from scene3d.jobs.engines import make_engine
from scene3d.masks import tight_box
from scene3d.objects import ObjectAsset
from scene3d.scene import Scene
from scene3d.synth.demo_rooms import SCENES
from scene3d.synth.rooms import (
    NYU_INTRINSICS,
    OBJECT,
    CameraPose,
    Material,
    Part,
    RoomSpec,
    build_raycaster,
    cast,
    render_room,
    world_from_camera,
)
from scene3d.writers.dataset import (
    DatasetSpec,
    EncodedImage,
    RecordFiles,
    encode_image,
    finish_dataset,
    write_encoded,
)

GENERATOR = "scene3d.synth.tabletop"
PAD_PX = 200
"""Margin of the canvas the full silhouettes are cast on, beyond each image border."""


@dataclass(frozen=True)
class SurfaceRect:
    """The top face of a support part: an axis-aligned rectangle at height ``top_m`` (world metres)."""

    part: str
    lo_xy: tuple[float, float]
    hi_xy: tuple[float, float]
    top_m: float

    @property
    def area_m2(self) -> float:
        return (self.hi_xy[0] - self.lo_xy[0]) * (self.hi_xy[1] - self.lo_xy[1])


def surface_rects(spec: RoomSpec) -> tuple[SurfaceRect, ...]:
    """The rectangles of the room's ``supports`` parts (each an axis-aligned box)."""
    by_name = {part.name: part for part in spec.parts}
    rects = []
    for name in spec.supports:
        vertices = by_name[name].vertices.astype(np.float64)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        if len(vertices) != 8 or not np.all(np.isclose(vertices, low) | np.isclose(vertices, high)):
            raise ValueError(f"support part {name!r} of {spec.scene_id} is not an axis-aligned box")
        rects.append(SurfaceRect(name, (low[0], low[1]), (high[0], high[1]), float(high[2])))
    return tuple(rects)


@dataclass(frozen=True)
class TabletopParams:
    """Where tabletop cameras and objects go (metres, degrees).

    Attributes:
        distance_m: range of the camera's horizontal distance from the point it looks at.
        height_m: range of its height above the surface.
        roll_deg: the camera is rolled by up to this much either way.
        target_margin_m: the point looked at lies this far inside the surface's rectangle.
        wall_clearance_m: the camera stays this far inside the room's interior.
        furniture_clearance_m: and this far from every part's bounding box.
        spread_m: objects stand within this distance (in x and in y) of the point looked at.
        object_gap_m: gap kept between two objects' footprint discs.
        image_margin_px: an object's centre projects at least this far inside the image.
        tries: candidate cameras or object positions tried before giving up.
    """

    distance_m: tuple[float, float] = (0.55, 0.9)
    height_m: tuple[float, float] = (0.35, 0.6)
    roll_deg: float = 2.0
    target_margin_m: float = 0.1
    wall_clearance_m: float = 0.15
    furniture_clearance_m: float = 0.05
    spread_m: float = 0.3
    object_gap_m: float = 0.01
    image_margin_px: float = 20.0
    tries: int = 400


@dataclass(frozen=True, eq=False)
class TabletopView:
    """A room seen from a tabletop camera: the spec (camera, id and render seed replaced), the
    surface looked at and the point (3,) on it."""

    spec: RoomSpec
    surface: SurfaceRect
    target_m: np.ndarray


def _part_boxes(parts: list[Part]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (P, 3) of every part's bounding box."""
    return (
        np.array([p.vertices.min(axis=0) for p in parts], np.float64),
        np.array([p.vertices.max(axis=0) for p in parts], np.float64),
    )


def _look_at(camera_m: np.ndarray, target_m: np.ndarray, roll_deg: float) -> CameraPose:
    """The CameraPose at ``camera_m`` whose optical axis passes through ``target_m``."""
    dx, dy, dz = target_m - camera_m
    yaw = np.degrees(np.arctan2(-dx, dy))  # a level camera looks along +y; yaw turns it left
    pitch = np.degrees(np.arctan2(-dz, np.hypot(dx, dy)))
    return CameraPose(tuple(np.round(camera_m, 4)), round(float(pitch), 3), round(float(yaw), 3), roll_deg)


def tabletop_view(
    spec: RoomSpec, rng: np.random.Generator, scene_id: str, params: TabletopParams = TabletopParams()
) -> TabletopView:
    """A random tabletop camera in ``spec`` (see the module docstring), under a new id and render seed.

    Surfaces are drawn by their area; ValueError if no camera is found in ``params.tries``.
    """
    rects = surface_rects(spec)
    if not rects or spec.interior_xy is None:
        raise ValueError(f"{spec.scene_id} has no support rectangles or no interior")
    weights = np.array([r.area_m2 for r in rects])
    (ix0, iy0), (ix1, iy1) = spec.interior_xy
    low, high = _part_boxes(spec.parts)
    raycaster = build_raycaster(spec.parts)
    for _ in range(params.tries):
        rect = rects[int(rng.choice(len(rects), p=weights / weights.sum()))]
        margin = params.target_margin_m
        target = np.array(
            [
                rng.uniform(rect.lo_xy[0] + margin, rect.hi_xy[0] - margin),
                rng.uniform(rect.lo_xy[1] + margin, rect.hi_xy[1] - margin),
                rect.top_m,
            ]
        )
        azimuth = rng.uniform(0.0, 2.0 * np.pi)
        distance, height = rng.uniform(*params.distance_m), rng.uniform(*params.height_m)
        camera = target + np.array([distance * np.cos(azimuth), distance * np.sin(azimuth), height])
        clear = params.wall_clearance_m
        if not (ix0 + clear <= camera[0] <= ix1 - clear and iy0 + clear <= camera[1] <= iy1 - clear):
            continue
        pad = params.furniture_clearance_m
        if np.any(np.all((camera >= low - pad) & (camera <= high + pad), axis=1)):
            continue
        aim = target + np.array([0.0, 0.0, 0.01])
        hit = cast(raycaster, camera, (aim - camera)[None])
        if hit.t[0] < 0.98:  # something stands between the camera and the point it looks at
            continue
        pose = _look_at(camera, target, round(float(rng.uniform(-1, 1) * params.roll_deg), 3))
        moved = dataclasses.replace(spec, scene_id=scene_id, camera=pose, seed=int(rng.integers(2**31)))
        return TabletopView(moved, rect, target)
    raise ValueError(f"no tabletop camera found in {spec.scene_id} after {params.tries} tries")


@dataclass(frozen=True, eq=False)
class StandingObject:
    """An object standing in a room: its asset and world-from-object transform (4x4, metres)."""

    asset: ObjectAsset
    world_from_object: np.ndarray

    @property
    def mesh_world(self) -> trimesh.Trimesh:
        mesh = self.asset.mesh.copy()
        mesh.apply_transform(self.world_from_object)
        return mesh


def lying_rests(asset: ObjectAsset) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's stable resting transforms (K, 4, 4) of ``asset`` that are not upright, and their
    probabilities (K,) normalised to 1; each rests the mesh on z = 0 centred on the z axis."""
    transforms, probabilities = trimesh.poses.compute_stable_poses(asset.mesh)
    kept = [i for i, t in enumerate(transforms) if t[:3, 2] @ [0.0, 0.0, 1.0] <= 0.99]
    rests = []
    for i in kept:
        rest = transforms[i].copy()
        vertices = trimesh.transform_points(asset.mesh.vertices, rest)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        rest[:3, 3] -= [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]]
        rests.append(rest)
    weights = np.asarray(probabilities, np.float64)[kept]
    return np.array(rests).reshape(-1, 4, 4), weights / weights.sum() if len(kept) else weights


def stand_objects(
    view: TabletopView,
    assets: list[ObjectAsset],
    count: int,
    rng: np.random.Generator,
    lying: bool = False,
    params: TabletopParams = TabletopParams(),
    k: Intrinsics = NYU_INTRINSICS,
) -> list[StandingObject]:
    """Up to ``count`` objects drawn from ``assets`` standing on the view's surface near its
    point (see the module docstring); upright, or lying with ``lying``."""
    rect, spec = view.surface, view.spec
    others = [p for p in spec.parts if p.name != rect.part]
    low, high = _part_boxes(others)
    camera_from_world = np.linalg.inv(world_from_camera(spec.camera))
    rests = {a.name: lying_rests(a) for a in assets} if lying else {}
    placed: list[tuple[StandingObject, np.ndarray, float]] = []
    for _ in range(params.tries):
        if len(placed) == count:
            break
        asset = assets[int(rng.integers(len(assets)))]
        rest = np.eye(4)
        if lying and len(rests[asset.name][1]):
            transforms, weights = rests[asset.name]
            rest = transforms[int(rng.choice(len(weights), p=weights))]
        yaw = rng.uniform(0.0, 2.0 * np.pi)
        turn = trimesh.transformations.rotation_matrix(yaw, [0.0, 0.0, 1.0])
        local = trimesh.transform_points(asset.mesh.vertices, turn @ rest)
        radius = float(np.max(np.linalg.norm(local[:, :2], axis=1)))
        x0 = max(rect.lo_xy[0] + radius, view.target_m[0] - params.spread_m)
        x1 = min(rect.hi_xy[0] - radius, view.target_m[0] + params.spread_m)
        y0 = max(rect.lo_xy[1] + radius, view.target_m[1] - params.spread_m)
        y1 = min(rect.hi_xy[1] - radius, view.target_m[1] + params.spread_m)
        if x0 >= x1 or y0 >= y1:
            continue
        base = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rect.top_m])
        if any(np.hypot(*(base - b)[:2]) < radius + r + params.object_gap_m for _, b, r in placed):
            continue
        world = local + base
        box_low, box_high = world.min(axis=0), world.max(axis=0)
        box_low[2] += 0.002  # resting on the surface is not meeting it
        if np.any(np.all((box_low < high) & (box_high > low), axis=1)):
            continue
        centre = camera_from_world[:3, :3] @ world.mean(axis=0) + camera_from_world[:3, 3]
        if centre[2] < 0.2:
            continue
        u, v = k.project(centre[None])[0]
        m = params.image_margin_px
        if not (m <= u <= k.width - 1 - m and m <= v <= k.height - 1 - m):
            continue
        transform = turn @ rest
        transform[:3, 3] += base
        placed.append((StandingObject(asset, transform), base, radius))
    return [standing for standing, _, _ in placed]


def texture_material(mesh_world: trimesh.Trimesh, asset: ObjectAsset) -> Material:
    """Albedo (linear RGB) of points on ``mesh_world`` (the asset's mesh, moved) from its texture."""
    visual = asset.mesh.visual
    image = np.asarray(visual.material.baseColorTexture.convert("RGB"), np.float64) / 255.0
    linear = image**2.2
    uv = np.asarray(visual.uv, np.float64)

    def material(points: np.ndarray, normals: np.ndarray, noise: object) -> np.ndarray:
        closest, _, triangle = mesh_world.nearest.on_surface(points)
        weights = trimesh.triangles.points_to_barycentric(mesh_world.triangles[triangle], closest)
        at = np.einsum("nk,nkd->nd", weights, uv[mesh_world.faces[triangle]])
        h, w = linear.shape[:2]
        cols = np.clip(np.round((at[:, 0] % 1.0) * (w - 1)), 0, w - 1).astype(int)
        rows = np.clip(np.round((1.0 - at[:, 1] % 1.0) * (h - 1)), 0, h - 1).astype(int)
        return linear[rows, cols]

    return material


def _object_part(name: str, mesh: trimesh.Trimesh) -> Part:
    return Part(name, OBJECT, name, mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32))


def first_hits(parts: list[Part], world_from_cam: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Index (H, W) of the part each pixel centre's ray hits first (-1: none)."""
    directions = k.pixel_rays().reshape(-1, 3) @ world_from_cam[:3, :3].T
    return cast(build_raycaster(parts), world_from_cam[:3, 3], directions).part.reshape(k.height, k.width)


def trace_view(spec: RoomSpec, objects: list[StandingObject], k: Intrinsics = NYU_INTRINSICS) -> Composite:
    """The room ray traced with ``objects`` standing in it, annotated from the ray cast."""
    world_from_cam = world_from_camera(spec.camera)
    camera_from_world = np.linalg.inv(world_from_cam)
    parts, materials, meshes = list(spec.parts), dict(spec.materials), []
    for index, standing in enumerate(objects):
        mesh = standing.mesh_world
        name = f"standing_object_{index}"
        parts.append(_object_part(name, mesh))
        materials[name] = texture_material(mesh, standing.asset)
        meshes.append(mesh)
    scene = render_room(dataclasses.replace(spec, parts=parts, materials=materials), GENERATOR, k)
    first = first_hits(parts, world_from_cam, k)
    padded = k.padded(PAD_PX)
    instances = np.zeros((k.height, k.width), np.int32)
    annotations = []
    for index, (standing, mesh) in enumerate(zip(objects, meshes, strict=True)):
        visible = first == len(spec.parts) + index
        if not visible.any():
            continue
        alone = first_hits([_object_part("alone", mesh)], world_from_cam, padded) == 0
        inside = alone[PAD_PX:-PAD_PX, PAD_PX:-PAD_PX]
        total = int(alone.sum())
        pose = camera_from_world @ standing.world_from_object
        instances[visible] = index + 1
        annotations.append(
            Annotation(
                instance_id=index + 1,
                asset_name=standing.asset.name,
                category=standing.asset.category,
                mask=visible,
                amodal_mask=inside,
                bbox_xywh=tight_box(visible),
                amodal_bbox_xywh=tight_box(alone, (PAD_PX, PAD_PX)),
                px_count_visib=int(visible.sum()),
                px_count_all=total,
                visib_fract=visibility_fraction(int(visible.sum()), total),
                truncation=1.0 - visibility_fraction(int(inside.sum()), total),
                rotation=pose[:3, :3].copy(),
                translation_m=pose[:3, 3].copy(),
            )
        )
    return Composite(
        scene.scene_id, k, scene.rgb, instances, scene.depth_m, tuple(objects), tuple(annotations), None
    )


@dataclass(frozen=True)
class ViewTask:
    """One tabletop view of a demo room, everything about it drawn from ``(seed, index)``: the
    camera, and the objects standing in it (see ``view_of``). Small, so it crosses to worker
    processes."""

    room_id: str
    scene_id: str
    seed: int
    index: int


def view_of(task: ViewTask) -> tuple[TabletopView, np.random.Generator]:
    """The task's view of its room (a key of scene3d.synth.demo_rooms.SCENES) and the generator
    that drew it, to draw the objects with."""
    rng = np.random.default_rng([task.seed, task.index])
    return tabletop_view(SCENES[task.room_id](), rng, task.scene_id), rng


def view_tasks(room_ids: list[str], count: int, seed: int, prefix: str) -> list[ViewTask]:
    """``count`` tasks taking the rooms in turn, ids ``<prefix>_<room>_<NNN>`` (room: kitchen, ...)."""
    return [
        ViewTask(
            room_ids[i % len(room_ids)],
            f"{prefix}_{room_ids[i % len(room_ids)].split('_')[1]}_{i:03d}",
            seed,
            i,
        )
        for i in range(count)
    ]


def render_background(task: ViewTask) -> Scene:
    """The task's view rendered empty."""
    view, _ = view_of(task)
    return render_room(view.spec, GENERATOR)


def _no_setup() -> None:
    """Workers need no set-up: every task carries what it needs."""


def write_backgrounds(tasks: list[ViewTask], folder: Path, workers: int = 1) -> list[str]:
    """The tasks' views rendered empty as scene folders ``folder/<scene id>``; their ids."""
    engine = make_engine("local", _no_setup, _no_setup, (), workers)
    try:
        for scene in engine.imap_unordered(render_background, tasks):
            write_scene_folder(scene, folder / scene.scene_id)
    finally:
        engine.close()
    return [task.scene_id for task in tasks]


@dataclass(frozen=True)
class FurnishedView:
    """One image of a test set: its view, the objects drawn for it and how they stand."""

    view: ViewTask
    asset_names: tuple[str, ...]
    per_view: int
    lying: bool
    dataset: DatasetSpec


def render_test_image(task: FurnishedView) -> EncodedImage:
    """The task's view with its objects standing in it, ray traced and encoded as dataset files."""
    view, rng = view_of(task.view)
    objects = stand_objects(view, load_objects(list(task.asset_names)), task.per_view, rng, task.lying)
    composite = trace_view(view.spec, objects)
    return encode_image(task.view.index, composite, [task.view.seed, task.view.index], task.dataset)


def write_test_set(
    tasks: list[ViewTask],
    asset_names: tuple[str, ...],
    per_view: int,
    out: Path,
    lying: bool = False,
    workers: int = 1,
) -> None:
    """A dataset at ``out`` (written whole or not at all) of the tasks' views, each with
    ``per_view`` objects drawn from ``asset_names`` standing in it (lying with ``lying``)."""
    assets = load_objects(list(asset_names))
    dataset = DatasetSpec.for_assets(assets, tuple(t.scene_id for t in tasks))
    engine = make_engine("local", _no_setup, _no_setup, (), workers)
    try:
        with staged_dir(out, overwrite=True) as staging:
            jobs = [FurnishedView(task, asset_names, per_view, lying, dataset) for task in tasks]
            for encoded in engine.imap_unordered(render_test_image, jobs):
                write_encoded(staging, encoded)
            kind = "lying" if lying else "upright"
            description = f"{GENERATOR}: tabletop views, {kind} objects ray traced in"
            finish_dataset(staging, RecordFiles(staging, len(tasks)), dataset, assets, description)
    finally:
        engine.close()
