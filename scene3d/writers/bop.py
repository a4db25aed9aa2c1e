"""BOP (Benchmark for 6D Object Pose Estimation) ground truth, as bop_toolkit reads it.

Layout under ``OUT/bop/``::

    models/obj_NNNNNN.ply          each asset's mesh in millimetres (geometry only)
    models/models_info.json        per obj_id: diameter, min_x/y/z, size_x/y/z (mm)
    train/SSSSSS/rgb/IIIIII.png    composite colour
    train/SSSSSS/depth/IIIIII.png  composite depth, 16-bit, millimetres (depth_scale 1)
    train/SSSSSS/mask/IIIIII_GGGGGG.png        full silhouette inside the image (0/255)
    train/SSSSSS/mask_visib/IIIIII_GGGGGG.png  visible pixels (0/255)
    train/SSSSSS/scene_gt.json       per image: [{cam_R_m2c, cam_t_m2c (mm), obj_id}]
    train/SSSSSS/scene_gt_info.json  per image: [{bbox_obj, bbox_visib, px_count_all,
                                      px_count_valid, px_count_visib, visib_fract}]
    train/SSSSSS/scene_camera.json   per image: {cam_K, depth_scale}

``SSSSSS`` numbers the job's scenes in order, ``IIIIII`` is the dataset's image index,
``GGGGGG`` the annotation's place in that image's lists; ``obj_id`` numbers the job's
assets in order from 1. Poses are model-to-camera in the OpenCV frame.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.distance import pdist

from scene3d.annotate import Annotation
from scene3d.camera import Intrinsics
from scene3d.io.files import json_bytes
from scene3d.objects import ObjectAsset

SPLIT = "train"


def scene_folder(scene_number: int) -> str:
    """The folder of one BOP scene, relative to the dataset root."""
    return f"bop/{SPLIT}/{scene_number:06d}"


def gt_entry(annotation: Annotation, obj_id: int) -> dict:
    """One ``scene_gt.json`` entry: rotation row-major, translation in millimetres."""
    return {
        "cam_R_m2c": [round(float(v), 9) for v in annotation.rotation.ravel()],
        "cam_t_m2c": [round(float(v) * 1000.0, 6) for v in annotation.translation_m],
        "obj_id": obj_id,
    }


def gt_info_entry(annotation: Annotation, depth_m: np.ndarray) -> dict:
    """One ``scene_gt_info.json`` entry; ``px_count_valid`` counts visible pixels with depth."""
    return {
        "bbox_obj": list(annotation.amodal_bbox_xywh),
        "bbox_visib": list(annotation.bbox_xywh),
        "px_count_all": annotation.px_count_all,
        "px_count_valid": int((depth_m[annotation.mask] > 0).sum()),
        "px_count_visib": annotation.px_count_visib,
        "visib_fract": round(annotation.visib_fract, 6),
    }


def camera_entry(intrinsics: Intrinsics) -> dict:
    """One ``scene_camera.json`` entry (depth PNGs are in millimetres: depth_scale 1)."""
    k = intrinsics
    return {"cam_K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], "depth_scale": 1.0}


def model_ply(asset: ObjectAsset) -> bytes:
    """The asset's mesh in millimetres as binary PLY (geometry only)."""
    mesh = trimesh.Trimesh(asset.mesh.vertices * 1000.0, asset.mesh.faces, process=False)
    return trimesh.exchange.ply.export_ply(mesh, encoding="binary", include_attributes=False)


def model_info(asset: ObjectAsset) -> dict:
    """The ``models_info.json`` entry of an asset: diameter and extent, millimetres."""
    vertices = asset.mesh.vertices * 1000.0
    hull = trimesh.Trimesh(vertices, asset.mesh.faces, process=False).convex_hull.vertices
    diameter = float(pdist(hull).max())
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    info = {"diameter": round(diameter, 6)}
    for axis, name in enumerate("xyz"):
        info[f"min_{name}"] = round(float(low[axis]), 6)
        info[f"size_{name}"] = round(float(high[axis] - low[axis]), 6)
    return info


def scene_json(entries: dict[int, object]) -> bytes:
    """A BOP per-scene JSON file, keyed by image id as a string."""
    return json_bytes({str(k): v for k, v in sorted(entries.items())})
