"""Synthetic RGB-D frames of known geometry for tests (world: metres, +z up, floor at z = 0)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from scene3d.camera import NYU_INTRINSICS
from scene3d.scene import Scene
from scene3d.sensor import depth_noise_sigma_m
from scene3d.synth.rooms import CameraPose, world_from_camera

from raycast import box, raycast

NYU = NYU_INTRINSICS


def camera_pose(position: tuple[float, float, float], pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """World-from-camera pose looking along world +y, pitched down by ``pitch_deg``, rolled about
    the optical axis (the procedural rooms' camera with no yaw)."""
    return world_from_camera(CameraPose(tuple(position), pitch_deg, 0.0, roll_deg))


@dataclass(frozen=True, eq=False)
class Truth:
    """Ground truth of a synthetic frame, camera frame: gravity and the top plane of each surface."""

    gravity: np.ndarray
    planes: dict[str, tuple[np.ndarray, float]]
    camera_from_world: np.ndarray


def room_frame(
    pitch_deg: float = 30.0,
    roll_deg: float = 0.0,
    table_height_m: float = 0.75,
    noise: bool = False,
    hole_fraction: float = 0.0,
    known_gravity: bool = False,
    seed: int = 0,
) -> tuple[Scene, Truth]:
    """A floor, a back wall, a side wall and a table, seen from 1.4 m height."""
    meshes = {
        "floor": box((-3, -1, -0.1), (3, 5, 0.0)),
        "back_wall": box((-3, 3.0, 0), (3, 3.1, 2.6)),
        "side_wall": box((1.6, -1, 0), (1.7, 5, 2.6)),
        "table": box((-0.6, 1.0, 0.0), (0.5, 1.8, table_height_m)),
    }
    world_from_camera = camera_pose((0.0, -0.3, 1.4), pitch_deg, roll_deg)
    hits = raycast(NYU, list(meshes.values()), world_from_camera)
    rng = np.random.default_rng(seed)
    depth = hits.depth_m.astype(np.float64)
    if noise:
        depth = depth + rng.normal(0.0, 1.0, depth.shape) * depth_noise_sigma_m(depth)
        depth = np.round(depth * 1000.0) / 1000.0
    if hole_fraction:
        depth[rng.random(depth.shape) < hole_fraction] = 0.0
    depth[hits.mesh_index < 0] = 0.0
    palette = np.array(
        [[150, 130, 110], [200, 200, 190], [180, 190, 200], [120, 80, 50], [0, 0, 0]], np.uint8
    )
    rgb = palette[hits.mesh_index]
    camera_from_world = np.linalg.inv(world_from_camera)
    gravity = camera_from_world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    planes = {}
    for name, height in (("floor", 0.0), ("table", table_height_m)):
        up = -gravity
        point = camera_from_world[:3, :3] @ np.array([0.0, 1.4, height]) + camera_from_world[:3, 3]
        planes[name] = (up, float(-up @ point))
    scene = Scene(
        "synthetic_room",
        rgb,
        depth.astype(np.float32),
        NYU,
        gravity=gravity if known_gravity else None,
    )
    return scene, Truth(gravity, planes, camera_from_world)


SURFACE_HEIGHTS_M = {"floor": 0.0, "table": 0.75, "counter": 0.9}


def furnished_room(
    pitch_deg: float, roll_deg: float, hole_fraction: float, seed: int
) -> tuple[Scene, Truth, np.ndarray]:
    """Floor, two walls, a table with clutter on it and a counter along the back wall.

    Kinect-like depth: noise growing with z^2 (sigma of :func:`depth_noise_sigma_m`),
    1 mm quantisation, ``hole_fraction`` of the pixels dropped in blobs, nothing
    beyond 4.5 m. Returns the scene (gravity to be estimated), the truth (gravity and
    the top plane of each surface in SURFACE_HEIGHTS_M), and the per-pixel true
    normals (H, W, 3, camera frame) for checking what a returned surface covers.
    """
    meshes = [
        box((-3, -1, -0.1), (3, 5, 0.0)),  # floor
        box((-3, 3.0, 0), (3, 3.1, 2.6)),  # back wall
        box((1.9, -1, 0), (2.0, 5, 2.6)),  # side wall
        box((-0.7, 0.9, 0.0), (0.5, 1.7, 0.75)),  # table
        box((-1.6, 2.4, 0.0), (1.2, 3.0, 0.9)),  # counter against the back wall
        box((-0.5, 1.3, 0.75), (-0.3, 1.5, 0.95)),  # clutter on the table
        box((0.1, 1.0, 0.75), (0.25, 1.2, 0.8)),
        box((0.5, 2.5, 0.9), (0.8, 2.8, 1.2)),  # a kettle on the counter
    ]
    world_from_camera = camera_pose((0.2, -0.6, 1.5), pitch_deg, roll_deg)
    hits = raycast(NYU, meshes, world_from_camera)
    rng = np.random.default_rng(seed)
    depth = hits.depth_m.astype(np.float64)
    depth = depth + rng.normal(0.0, 1.0, depth.shape) * depth_noise_sigma_m(depth)
    depth = np.round(depth * 1000.0) / 1000.0
    blobs = cv2.GaussianBlur(rng.random(depth.shape).astype(np.float32), (0, 0), 6)
    depth[blobs > np.quantile(blobs, 1.0 - hole_fraction)] = 0.0
    depth[(hits.mesh_index < 0) | (depth > 4.5)] = 0.0
    rgb = np.full((*depth.shape, 3), 128, np.uint8)
    camera_from_world = np.linalg.inv(world_from_camera)
    gravity = camera_from_world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    planes = {}
    for name, height in SURFACE_HEIGHTS_M.items():
        point = camera_from_world[:3, :3] @ np.array([0.0, 1.5, height]) + camera_from_world[:3, 3]
        planes[name] = (-gravity, float(gravity @ point))
    scene = Scene("furnished_room", rgb, depth.astype(np.float32), NYU)
    return scene, Truth(gravity, planes, camera_from_world), hits.normals


def look_down_at(
    target: tuple[float, float, float], height_above_m: float, pitch_deg: float, roll_deg: float = 0.0
) -> np.ndarray:
    """World-from-camera pose ``height_above_m`` above ``target``, pitched down by ``pitch_deg``,
    its optical axis through the target (the camera stands on the -y side of it)."""
    back = height_above_m / np.tan(np.radians(pitch_deg))
    position = (target[0], target[1] - back, target[2] + height_above_m)
    return camera_pose(position, pitch_deg, roll_deg)


def support_frame(
    world_from_camera: np.ndarray,
    furniture: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
    seed: int = 0,
    tilt_known_gravity_deg: float | None = None,
) -> tuple[Scene, np.ndarray]:
    """A floor and boxes of furniture (world corners, metres), seen from ``world_from_camera``
    with Kinect-like noise and 1 mm quantisation. With ``tilt_known_gravity_deg`` the scene
    carries a known gravity that far off the truth (as an accelerometer may be). Returns the
    scene and the true gravity (camera frame)."""
    meshes = [box((-6, -6, -0.1), (6, 8, 0.0)), *(box(low, high) for low, high in furniture)]
    hits = raycast(NYU, meshes, world_from_camera)
    rng = np.random.default_rng(seed)
    depth = hits.depth_m.astype(np.float64)
    depth = depth + rng.normal(0.0, 1.0, depth.shape) * depth_noise_sigma_m(depth)
    depth = np.round(depth * 1000.0) / 1000.0
    depth[(hits.mesh_index < 0) | (depth > 6.0)] = 0.0
    camera_from_world = np.linalg.inv(world_from_camera)
    gravity = camera_from_world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    known = None
    if tilt_known_gravity_deg is not None:
        axis = np.cross(gravity, [1.0, 0.3, 0.0])
        known = (
            trimesh.transformations.rotation_matrix(np.radians(tilt_known_gravity_deg), axis)[:3, :3]
            @ gravity
        )
    rgb = np.full((*depth.shape, 3), 128, np.uint8)
    return Scene("support_frame", rgb, depth.astype(np.float32), NYU, gravity=known), gravity


@dataclass(frozen=True, eq=False)
class Bench:
    """A slatted bench top (world frame, metres): ``count`` slats of ``slat_width_m`` along x,
    ``gap_m`` apart, ``length_m`` long, their tops ``height_m`` above the floor, its near edge at
    y = ``near_y_m``, centred on x = 0."""

    count: int = 5
    slat_width_m: float = 0.06
    gap_m: float = 0.025
    length_m: float = 1.2
    height_m: float = 0.45
    thickness_m: float = 0.02
    near_y_m: float = 1.0

    @property
    def depth_m(self) -> float:
        """Front-to-back extent of the top (metres)."""
        return self.count * self.slat_width_m + (self.count - 1) * self.gap_m

    @property
    def covered_area_m2(self) -> float:
        """Area the slats' tops cover (gaps excluded)."""
        return self.count * self.slat_width_m * self.length_m

    @property
    def outline_area_m2(self) -> float:
        """Area of the top's outline (gaps included)."""
        return self.depth_m * self.length_m

    def slats(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """World corners (low, high) of each slat."""
        pitch = self.slat_width_m + self.gap_m
        half = self.length_m / 2
        return [
            (
                (-half, self.near_y_m + k * pitch, self.height_m - self.thickness_m),
                (half, self.near_y_m + k * pitch + self.slat_width_m, self.height_m),
            )
            for k in range(self.count)
        ]


def slatted_bench_frame(
    bench: Bench = Bench(),
    distance_m: float = 0.9,
    pitch_deg: float = 55.0,
    wall: bool = True,
    noise: bool = False,
    seed: int = 0,
) -> tuple[Scene, Truth]:
    """A floor, a slatted bench top on two end legs and (``wall``) a wall 3 m behind it, seen
    by the 640x480 NYU camera from ``distance_m`` away, pitched down by ``pitch_deg`` at the
    bench's centre; the floor shows through the gaps. Depth is ray cast exactly (with
    ``noise``: Kinect-like noise and 1 mm steps); gravity is known. Truth planes: "floor" and
    "bench" (the slats' tops)."""
    centre = (0.0, bench.near_y_m + bench.depth_m / 2, bench.height_m)
    height_above = distance_m * np.sin(np.radians(pitch_deg))
    world_from_camera = look_down_at(centre, height_above, pitch_deg)
    half, far_y = bench.length_m / 2, bench.near_y_m + bench.depth_m
    top = bench.height_m - bench.thickness_m
    meshes = [
        box((-6, -6, -0.1), (6, 8, 0.0)),
        *(box(low, high) for low, high in bench.slats()),
        box((-half, bench.near_y_m, 0.0), (-half + 0.04, far_y, top)),  # end legs
        box((half - 0.04, bench.near_y_m, 0.0), (half, far_y, top)),
    ]
    if wall:
        meshes.append(box((-6, far_y + 3.0, 0.0), (6, far_y + 3.1, 2.6)))
    hits = raycast(NYU, meshes, world_from_camera)
    depth = hits.depth_m.astype(np.float64)
    if noise:
        rng = np.random.default_rng(seed)
        depth = depth + rng.normal(0.0, 1.0, depth.shape) * depth_noise_sigma_m(depth)
        depth = np.round(depth * 1000.0) / 1000.0
    depth[(hits.mesh_index < 0) | (depth > 6.0)] = 0.0
    palette = np.array([[150, 130, 110], *[[120, 80, 50]] * (len(meshes) - 1), [0, 0, 0]], np.uint8)
    rgb = palette[hits.mesh_index]
    camera_from_world = np.linalg.inv(world_from_camera)
    gravity = camera_from_world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    planes = {}
    for name, height in (("floor", 0.0), ("bench", bench.height_m)):
        point = camera_from_world[:3, :3] @ np.array([0.0, 1.0, height]) + camera_from_world[:3, 3]
        planes[name] = (-gravity, float(gravity @ point))
    scene = Scene("slatted_bench", rgb, depth.astype(np.float32), NYU, gravity=gravity)
    return scene, Truth(gravity, planes, camera_from_world)
