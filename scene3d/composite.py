"""The Composite record: one synthetic image and its ground truth, shared by every stage after compose.

The 3D compositor (scene3d.pipeline), the 2D baseline (scene3d.baseline.paste) and the ray-traced test
views (scene3d.synth.tabletop) make Composites; the writers (scene3d.writers) turn them into files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scene3d.annotate import Annotation
from scene3d.camera import Intrinsics

if TYPE_CHECKING:
    from scene3d.light import SceneLight


@dataclass(frozen=True, eq=False)
class Composite:
    """One synthetic image and its ground truth.

    Attributes:
        scene_id: the background scene.
        intrinsics: its camera.
        rgb: composite colour, uint8 (H, W, 3).
        instances: exclusive instance map, int32 (H, W); 0 = background, k + 1 = placement k.
        depth_m: scene depth with the visible objects in it, float32 (H, W), 0 = no reading.
        placements: every placed object: Placements, or for the 2D baseline
            (scene3d.baseline.paste) its Pastes.
        annotations: objects with at least one visible pixel.
        shortfall_reason: why fewer objects than asked were placed, else None.
        placement_refusals: candidate positions refused, by reason (beyond the depth range,
            too small to see).
        distractors: how many of the first placements are distractors: unannotated objects
            (instances 1..distractors of the instance map), not in ``annotations``.
        light: the light it was lit and shadowed by (a scene3d.light.SceneLight), when the job
            chose one other than the default overhead light.
    """

    scene_id: str
    intrinsics: Intrinsics
    rgb: np.ndarray
    instances: np.ndarray
    depth_m: np.ndarray
    placements: tuple
    annotations: tuple[Annotation, ...]
    shortfall_reason: str | None
    placement_refusals: dict[str, int] = field(default_factory=dict)
    distractors: int = 0
    light: SceneLight | None = None
