"""RGB-D frames of known geometry, ray cast exactly: the analytic ground truth tests measure against.

Rays go through integer pixel centres (the OpenCV convention of
:mod:`scene3d.camera`), not Open3D's ``create_rays_pinhole`` half-pixel grid.
Geometry is given in a world frame; ``camera_pose`` is world-from-camera (4x4,
OpenCV camera axes, metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh

from scene3d.camera import Intrinsics


@dataclass(frozen=True, eq=False)
class RayHits:
    """Per-pixel results of ray casting.

    Attributes:
        depth_m: float32 (H, W) z-depth in the camera frame, 0 where nothing was hit.
        mesh_index: int32 (H, W) index of the mesh hit first, -1 where nothing was hit.
        normals: float32 (H, W, 3) unit surface normals in the camera frame (facing the camera).
    """

    depth_m: np.ndarray
    mesh_index: np.ndarray
    normals: np.ndarray


def raycast(
    intrinsics: Intrinsics, meshes: list[trimesh.Trimesh], camera_pose: np.ndarray | None = None
) -> RayHits:
    """Cast one ray per pixel centre against ``meshes`` (world frame) from ``camera_pose``."""
    pose = np.eye(4) if camera_pose is None else np.asarray(camera_pose, dtype=np.float64)
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
        )
    directions_cam = intrinsics.pixel_rays()
    directions = directions_cam @ pose[:3, :3].T
    origins = np.broadcast_to(pose[:3, 3], directions.shape)
    rays = np.concatenate([origins, directions], axis=-1).astype(np.float32)
    result = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = result["t_hit"].numpy()
    hit = np.isfinite(t_hit)
    depth = np.where(hit, t_hit, 0.0).astype(np.float32)  # rays have z = 1 in the camera frame
    index = np.where(hit, result["geometry_ids"].numpy().astype(np.int64), -1).astype(np.int32)
    normals = result["primitive_normals"].numpy() @ pose[:3, :3]
    facing = np.sum(normals * directions_cam, axis=-1, keepdims=True) > 0
    normals = np.where(facing, -normals, normals).astype(np.float32)
    normals[~hit] = 0.0
    return RayHits(depth, index, normals)


def box(min_corner: tuple[float, float, float], max_corner: tuple[float, float, float]) -> trimesh.Trimesh:
    """An axis-aligned box between two corners (metres)."""
    low, high = np.asarray(min_corner, dtype=np.float64), np.asarray(max_corner, dtype=np.float64)
    return trimesh.creation.box(
        extents=high - low, transform=trimesh.transformations.translation_matrix((low + high) / 2)
    )
