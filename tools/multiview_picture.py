"""The README's picture of multi-view sprites: BigBird photographs drawn by the camera's elevation.

    .venv/bin/python tools/multiview_picture.py [--bigbird ../shared/realdata/objects/bigbird]
        [--out assets/readme/multiview_sprites.jpg]

The honey_bunches box photographed by BigBird's NP1 (13 degrees) and NP2 (32 degrees) cameras
becomes one multi-view sprite; composites of it on the built-in kitchen (a camera low over the
counter) and on a tabletop view of the kitchen from 0.6 m above the counter (ray traced) label
each object with the elevation (degrees) of the view placement drew for it and of the camera
over it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_scene
from scene3d.io.objects import import_views
from scene3d.pipeline import Compositor
from scene3d.render import PyrenderRenderer
from scene3d.reports.preview import outlined_text
from scene3d.scene import Scene
from scene3d.synth.demo_rooms import KITCHEN_ID, SCENES
from scene3d.synth.rooms import render_room
from scene3d.synth.tabletop import GENERATOR, TabletopParams, tabletop_view

SEED = 2  # a tabletop camera framing the counter
STEEP = TabletopParams(distance_m=(0.5, 0.55), height_m=(0.55, 0.6))
HEIGHT_M = 0.27
PANEL_HEIGHT_PX = 360


def elevation_deg(pose: np.ndarray, up: np.ndarray, height_m: float) -> float:
    """The camera's elevation over an object's centre, degrees (camera at the origin)."""
    centre = pose[:3, 3] + 0.5 * height_m * up
    return float(np.degrees(np.arcsin(-centre @ up / np.linalg.norm(centre))))


def labelled_composite(scene: Scene, sprite, renderer: PyrenderRenderer) -> np.ndarray:
    """A composite of ``sprite`` on the scene, each object labelled with the view drawn (BGR)."""
    geometry = analyse_scene(scene)
    compositor = Compositor(renderer)
    composite = compositor.make(compositor.prepare(scene, geometry), [sprite], 3, np.random.default_rng(3))
    canvas = cv2.cvtColor(composite.rgb, cv2.COLOR_RGB2BGR)
    up = -np.asarray(geometry.gravity.down)
    for annotation in composite.annotations:
        placement = composite.placements[annotation.instance_id - 1]
        view = next(v for v in sprite.views if v.asset is placement.asset)
        x, y, w, h = annotation.bbox_xywh
        cv2.rectangle(canvas, (x, y), (x + w - 1, y + h - 1), (0, 220, 255), 1)
        seen = elevation_deg(placement.pose, up, placement.height_m)
        text = f"view {view.elevation_deg:g}, camera {seen:.0f}"
        outlined_text(canvas, text, (x, y - 4 if y > 16 else y + h + 14), 0.4, (255, 255, 255))
    return canvas


def photograph_column(sprite) -> np.ndarray:
    """The photographs of the sprite one above the other on white, labelled (BGR)."""
    tiles = []
    for view in sprite.views:
        rgba = view.asset.sprite_rgba
        alpha = rgba[..., 3:4] / 255.0
        tile = (rgba[..., :3] * alpha + 255 * (1 - alpha)).astype(np.uint8)
        tile = cv2.cvtColor(tile, cv2.COLOR_RGB2BGR)
        scale = (PANEL_HEIGHT_PX / len(sprite.views)) / tile.shape[0]
        tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        outlined_text(tile, f"{view.elevation_deg:g} deg", (4, 14), 0.45, (255, 255, 255))
        tiles.append(tile)
    width = max(t.shape[1] for t in tiles)
    column = np.vstack(
        [
            cv2.copyMakeBorder(t, 0, 0, 0, width - t.shape[1], cv2.BORDER_CONSTANT, value=(255,) * 3)
            for t in tiles
        ]
    )
    return cv2.resize(column, (width, PANEL_HEIGHT_PX), interpolation=cv2.INTER_AREA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bigbird", type=Path, default=Path("../shared/realdata/objects/bigbird"))
    parser.add_argument("--out", type=Path, default=Path("assets/readme/multiview_sprites.jpg"))
    args = parser.parse_args()
    sprite = import_views(args.bigbird / "honey_bunches", HEIGHT_M, "honey_bunches", "cereal")
    renderer = PyrenderRenderer()
    panels = [photograph_column(sprite)]
    steep = tabletop_view(SCENES[KITCHEN_ID](), np.random.default_rng(SEED), "steep_kitchen", STEEP)
    for scene in (load_scene(KITCHEN_ID), render_room(steep.spec, GENERATOR)):
        composite = labelled_composite(scene, sprite, renderer)
        scale = PANEL_HEIGHT_PX / composite.shape[0]
        panels.append(cv2.resize(composite, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    cv2.imwrite(str(args.out), np.hstack(panels), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
