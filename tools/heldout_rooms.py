"""Held-out test rooms: the procedural rooms with library objects physically in them, and empty views.

A simulation of the paper's real-data protocol, since no real GMU-Kitchens frames are here:

- ``test``: each view is one of the demo rooms (tools/make_demo_scene.py) seen from a held-out
  viewpoint (the room's camera moved by up to 0.25 m and turned by up to 10 degrees, drawn from
  the seed). Objects are stood on its support surfaces (scene3d.placement on the exact depth of
  the empty room), then the room is ray traced WITH them as parts of it: lit by the room's area
  lights, casting shadows, hidden by furniture, with the room's sensor noise. Annotations come
  from ray casting the same geometry: the visible mask is where the first hit is the object, the
  full silhouette from casting the object alone on a padded canvas. Written as a scene3d dataset
  (COCO and the rest).
- ``backgrounds``: the same rooms rendered empty from other viewpoints, as scene folders, for
  the training sets to be composited onto.

    .venv/bin/python tools/heldout_rooms.py test --rooms office,kitchen --views 10 --objects \\
        soda_can_3,mug_3 --per-image 4 --seed 100 --out out/heldout_test
    .venv/bin/python tools/heldout_rooms.py backgrounds --rooms kitchen,dining --views 5 --seed 1 --out out/bg
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import make_demo_scene
import numpy as np
import trimesh
from procedural_rooms import (
    NYU_CLASSES,
    NYU_INTRINSICS,
    CameraPose,
    Material,
    Part,
    RoomSpec,
    build_raycaster,
    camera_to_world,
    cast,
    render_room,
)

from scene3d.annotate import Annotation, tight_box
from scene3d.camera import Intrinsics
from scene3d.io import catalog
from scene3d.io.files import staged_dir
from scene3d.io.folder import write_scene_folder
from scene3d.objects import ObjectAsset
from scene3d.pipeline import Composite, analyse_scene
from scene3d.placement import PlacementParams, place_asset, placement_space
from scene3d.scene import Scene
from scene3d.writers.dataset import DatasetSpec, finish_dataset, write_image

ROOMS = {name.split("_")[1]: maker for name, maker in make_demo_scene.SCENES.items()}
OBJECT_LABEL = NYU_CLASSES.index("object") + 1
PAD_PX = 200


def held_out_view(spec: RoomSpec, rng: np.random.Generator, scene_id: str) -> RoomSpec:
    """``spec`` with its camera moved and turned at random, under a new id and render seed."""
    camera = spec.camera
    moved = CameraPose(
        tuple(np.add(camera.position, rng.uniform(-0.25, 0.25, 3) * (1, 1, 0.4)).round(4)),
        pitch_deg=round(camera.pitch_deg + rng.uniform(-6, 6), 3),
        yaw_deg=round(camera.yaw_deg + rng.uniform(-10, 10), 3),
        roll_deg=round(camera.roll_deg + rng.uniform(-1.5, 1.5), 3),
    )
    return dataclasses.replace(spec, scene_id=scene_id, camera=moved, seed=int(rng.integers(2**31)))


def _world_from_camera(spec: RoomSpec) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = camera_to_world(spec.camera)
    pose[:3, 3] = spec.camera.position
    return pose


def exact_scene(spec: RoomSpec, k: Intrinsics = NYU_INTRINSICS) -> Scene:
    """The room's exact ray-cast depth, labels and gravity (no colour): for placing objects."""
    r_wc = camera_to_world(spec.camera)
    hits = cast(
        build_raycaster(spec.parts), np.array(spec.camera.position), k.pixel_rays().reshape(-1, 3) @ r_wc.T
    )
    depth = np.where(np.isfinite(hits.t), hits.t, 0.0).reshape(k.height, k.width).astype(np.float32)
    part_labels = np.array([part.label for part in spec.parts])
    labels = np.where(hits.part >= 0, part_labels[hits.part], 0).reshape(k.height, k.width).astype(np.int32)
    names = {label: NYU_CLASSES[label - 1] for label in sorted({p.label for p in spec.parts})}
    gravity = r_wc.T @ np.array([0.0, 0.0, -1.0])
    return Scene(spec.scene_id, np.zeros((k.height, k.width, 3), np.uint8), depth, k, labels, names, gravity)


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


def _part(name: str, mesh: trimesh.Trimesh) -> Part:
    return Part(name, OBJECT_LABEL, name, mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32))


def first_hits(parts: list[Part], world_from_camera: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Index (H, W) of the part each pixel's ray hits first (-1: none), camera at ``world_from_camera``."""
    directions = k.pixel_rays().reshape(-1, 3) @ world_from_camera[:3, :3].T
    return cast(build_raycaster(parts), world_from_camera[:3, 3], directions).part.reshape(k.height, k.width)


def room_with_objects(
    spec: RoomSpec, assets: list[ObjectAsset], count: int, rng: np.random.Generator
) -> Composite:
    """One test image: ``count`` objects drawn from ``assets`` standing in the room, ray traced."""
    empty = exact_scene(spec)
    geometry = analyse_scene(empty)
    space = placement_space(empty, geometry.targets)
    placed = ()
    for _ in range(count):
        placement = place_asset(space, assets[int(rng.integers(len(assets)))], rng, PlacementParams(), placed)
        if placement is not None:
            placed = (*placed, placement)
    world_from_camera = _world_from_camera(spec)
    parts, materials, meshes = list(spec.parts), dict(spec.materials), []
    for index, placement in enumerate(placed):
        mesh = placement.asset.mesh.copy()
        mesh.apply_transform(world_from_camera @ placement.pose)
        name = f"held_out_object_{index}"
        parts.append(
            Part(name, OBJECT_LABEL, name, mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32))
        )
        materials[name] = texture_material(mesh, placement.asset)
        meshes.append(mesh)
    furnished = dataclasses.replace(spec, parts=parts, materials=materials)
    scene = render_room(furnished, "tools/heldout_rooms.py")
    k = scene.intrinsics
    first = first_hits(parts, world_from_camera, k)
    padded = k.padded(PAD_PX)
    instances = np.zeros((k.height, k.width), np.int32)
    annotations = []
    for index, (placement, mesh) in enumerate(zip(placed, meshes, strict=True)):
        visible = first == len(spec.parts) + index
        alone = first_hits([_part("alone", mesh)], world_from_camera, padded) == 0
        if not visible.any():
            continue
        instances[visible] = index + 1
        inside = alone[PAD_PX:-PAD_PX, PAD_PX:-PAD_PX]
        total = int(alone.sum())
        annotations.append(
            Annotation(
                instance_id=index + 1,
                asset_name=placement.asset.name,
                category=placement.asset.category,
                mask=visible,
                amodal_mask=inside,
                bbox_xywh=tight_box(visible),
                amodal_bbox_xywh=tight_box(alone, (PAD_PX, PAD_PX)),
                px_count_visib=int(visible.sum()),
                px_count_all=total,
                visib_fract=float(visible.sum() / total),
                truncation=1.0 - float(inside.sum() / total),
                rotation=placement.pose[:3, :3].copy(),
                translation_m=placement.pose[:3, 3].copy(),
            )
        )
    return Composite(scene.scene_id, k, scene.rgb, instances, scene.depth_m, placed, tuple(annotations), None)


def write_backgrounds(views: list[RoomSpec], folder: Path) -> list[str]:
    """Render ``views`` empty into scene folders ``folder/<scene id>``; return their ids."""
    for view in views:
        write_scene_folder(render_room(view, "tools/heldout_rooms.py"), folder / view.scene_id)
        print(f"rendered {view.scene_id}", flush=True)
    return [view.scene_id for view in views]


def write_test_set(
    views: list[RoomSpec],
    assets: list[ObjectAsset],
    per_image: int,
    rng: np.random.Generator,
    seed: int,
    out: Path,
) -> None:
    """A dataset at ``out`` (written whole or not at all): each view with objects ray traced in."""
    spec = DatasetSpec.for_assets(assets, tuple(v.scene_id for v in views))
    with staged_dir(out, overwrite=True) as staging:
        records = []
        for index, view in enumerate(views):
            composite = room_with_objects(view, assets, per_image, rng)
            records.append(write_image(staging, index, composite, [seed, index], spec))
            print(f"rendered {view.scene_id}: {len(composite.annotations)} objects", flush=True)
        finish_dataset(
            staging, records, spec, assets, "scene3d held-out procedural rooms (objects ray traced in)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=["test", "backgrounds"])
    parser.add_argument("--rooms", default=",".join(ROOMS), help=f"comma-separated among {', '.join(ROOMS)}")
    parser.add_argument("--views", type=int, default=5, help="views per room")
    parser.add_argument("--objects", default="soda_can,mug", help="object names (test)")
    parser.add_argument("--per-image", type=int, default=4, help="objects per test image")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rooms = [r.strip() for r in args.rooms.split(",") if r.strip()]
    rng = np.random.default_rng(args.seed)
    views = [
        held_out_view(ROOMS[room](), rng, f"heldout_{room}_{args.seed}_{v:02d}")
        for room in rooms
        for v in range(args.views)
    ]
    if args.what == "backgrounds":
        with staged_dir(args.out, overwrite=True) as staging:
            write_backgrounds(views, staging)
        return
    assets = catalog.load_objects([n.strip() for n in args.objects.split(",") if n.strip()])
    write_test_set(views, assets, args.per_image, rng, args.seed, args.out)


if __name__ == "__main__":
    main()
