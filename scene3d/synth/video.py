"""Videos of the procedural rooms: a camera moving along a known path, frames made fast.

For tests and benchmarks of scene3d.world: every frame is :func:`scene3d.synth.rooms.quick_frame`
of the room from one pose of the path, with the true gravity, and the poses are exact.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from scene3d.camera import Intrinsics
from scene3d.scene import Scene
from scene3d.synth.rooms import NYU_INTRINSICS, CameraPose, RoomSpec, quick_frame, world_from_camera

GENERATOR = "scene3d.synth.video"


def room_video(
    spec: RoomSpec, path: list[CameraPose], k: Intrinsics = NYU_INTRINSICS, sensor: bool = True
) -> tuple[list[Scene], np.ndarray]:
    """The frames of the room seen from each pose of ``path`` (ids ``<room id>_NNN``; sensor noise
    and holes with ``sensor``, else exact depth) and their world-from-camera poses (N, 4, 4)."""
    frames = [
        quick_frame(
            dataclasses.replace(
                spec, scene_id=f"{spec.scene_id}_{index:03d}", camera=pose, seed=spec.seed + index
            ),
            GENERATOR,
            k,
            sensor,
        )
        for index, pose in enumerate(path)
    ]
    return frames, np.array([world_from_camera(pose) for pose in path])
