"""A can standing on the floor behind a low table: visibility against an independent ray cast."""

from __future__ import annotations

import numpy as np

from scene3d.compose import OcclusionParams
from scene3d.library import soda_can
from scene3d.masks import tight_box
from scene3d.placement import Placement
from scene3d.render import Lighting, render_objects
from scene3d.scene import Scene

from raycast import box, raycast
from tests_support import NYU, upright_at, visible_instances

# camera frame, level camera: floor 0.3 m below it, a table box 0.1 m high in front, a wall behind
FLOOR = box((-3, 0.3, 0.0), (3, 0.4, 5.0))
WALL = box((-3, -2.0, 2.0), (3, 0.4, 2.1))
TABLE = box((-0.3, 0.2, 0.5), (0.3, 0.3, 0.7))


def test_can_behind_the_table_edge_is_partly_hidden(renderer) -> None:
    hits = raycast(NYU, [FLOOR, WALL, TABLE])
    rgb = np.full((480, 640, 3), 128, np.uint8)
    scene = Scene("analytic", rgb, hits.depth_m, NYU, gravity=np.array([0.0, 1.0, 0.0]))
    can = soda_can()
    pose = upright_at((0.05, 0.3, 0.9))
    placement = Placement(can, pose, 0, np.zeros(2), 0.0, can.footprint_radius_m, can.height_m)
    rendered = render_objects(NYU, [placement], renderer, Lighting())[0]
    instances = visible_instances(
        scene.depth_m, [rendered.depth_m], OcclusionParams(), [rendered.layer.origin_xy]
    )
    ours = (instances == 1).sum() / rendered.silhouette.px_count_all

    # independent: the first surface hit along each pixel ray, with and without the scene
    placed = can.mesh.copy()
    placed.apply_transform(pose)
    first_hit = raycast(NYU, [FLOOR, WALL, TABLE, placed]).mesh_index
    alone = raycast(NYU, [placed]).mesh_index
    truth_visible = first_hit == 3
    truth = truth_visible.sum() / (alone == 0).sum()

    assert 0.3 < truth < 0.8, "the table edge must hide part of the can"
    assert abs(ours - truth) <= 0.01
    assert tight_box(instances == 1) == tight_box(truth_visible)
    iou = ((instances == 1) & truth_visible).sum() / ((instances == 1) | truth_visible).sum()
    assert iou > 0.99
