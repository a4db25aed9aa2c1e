"""Multi-view sprites: the photograph from the elevation nearest the camera's is drawn, and a
sprite is never seen from far off every elevation it was photographed from."""

from __future__ import annotations

import json
from collections import Counter

import cv2
import numpy as np
import pytest
import trimesh

from scene3d.baseline.paste import object_views
from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_objects
from scene3d.io.objects import cut_crop, find_views
from scene3d.objects import multi_view_sprite, sprite_asset
from scene3d.placement import PlacementParams, place_asset, placement_space

from scenes import camera_pose, look_down_at, support_frame
from tests_support import run_cli

DESK = ((-0.8, 0.5, 0.0), (0.8, 1.5, 0.75))


def card(colour: tuple[int, int, int], height_px: int = 60, width_px: int = 40) -> np.ndarray:
    rgba = np.zeros((height_px + 4, width_px + 4, 4), np.uint8)
    rgba[2:-2, 2:-2] = (*colour, 255)
    return rgba


RED, GREEN, BLUE = (220, 30, 30), (30, 220, 30), (30, 30, 220)
PHOTOGRAPHS = [(card(RED), 13.0, 0.0), (card(GREEN, 50), 51.0, 90.0), (card(BLUE, 40, 40), 89.0, 180.0)]
ELEVATIONS = {RED: 13.0, GREEN: 51.0, BLUE: 89.0}


def test_each_view_leans_back_by_its_elevation_at_one_scale() -> None:
    sprite = multi_view_sprite("box", "box", PHOTOGRAPHS, 0.3)
    assert [v.elevation_deg for v in sprite.views] == [13.0, 51.0, 89.0]
    assert sprite.mesh is sprite.views[0].asset.mesh and sprite.height_m == 0.3
    metres_per_px = 0.3 / 60  # the lowest view's pixel height spans the real height
    for view, (rgba, elevation, _) in zip(sprite.views, PHOTOGRAPHS, strict=True):
        vertices = view.asset.mesh.vertices
        length = (rgba.shape[0] - 4) * metres_per_px  # the card's length along itself
        lean = np.radians(elevation)
        top = vertices[np.argmax(vertices[:, 2])]
        assert top[2] == pytest.approx(length * np.cos(lean), rel=0.02)
        assert top[1] == pytest.approx(length * np.sin(lean), rel=0.02)  # leaning away from -y
        normal = trimesh.triangles.normals(view.asset.mesh.triangles)[0].mean(axis=0)  # by the winding
        assert normal @ [0.0, -np.cos(lean), np.sin(lean)] > 0.99  # facing a camera at that elevation
    upright = sprite_asset("card", "card", card(RED), 0.3)  # one photograph from the side stands upright
    assert upright.mesh.vertices[:, 1].max() == 0.0 and upright.height_m == pytest.approx(0.3)


@pytest.mark.parametrize("steep", [False, True])
def test_the_view_nearest_the_cameras_elevation_is_drawn(steep: bool) -> None:
    pose = look_down_at((0.0, 1.0, 0.75), 0.8, 85.0) if steep else camera_pose((0.0, -0.6, 1.3), 25.0)
    scene, _ = support_frame(pose, [DESK])
    geometry = analyse_scene(scene)
    space = placement_space(scene, geometry.targets)
    sprite = multi_view_sprite("box", "box", PHOTOGRAPHS, 0.3)
    rng = np.random.default_rng(0)
    drawn: Counter = Counter()
    for _ in range(40):
        placement = place_asset(space, sprite, rng, PlacementParams(), ())
        assert placement is not None
        assert placement.asset.name == "box" and placement.asset.category == "box"
        colour = tuple(int(v) for v in placement.asset.sprite_rgba[10, 10, :3])
        up = space.surfaces[placement.surface_index].normal
        centre = placement.pose[:3, 3] + 0.15 * up
        elevation = np.degrees(np.arcsin(-centre @ up / np.linalg.norm(centre)))
        assert colour == min(ELEVATIONS, key=lambda c: abs(ELEVATIONS[c] - elevation)), (elevation, colour)
        drawn[colour] += 1
    if steep:
        assert drawn[BLUE] > 0.6 * drawn.total()  # looking straight down: mostly the top view
    else:
        assert drawn[BLUE] == 0  # from the side the top view never shows


def test_a_sprite_is_never_drawn_from_an_elevation_its_views_do_not_cover() -> None:
    scene, _ = support_frame(look_down_at((0.0, 1.0, 0.75), 0.8, 85.0), [DESK])
    geometry = analyse_scene(scene)
    space = placement_space(scene, geometry.targets)
    side_only = multi_view_sprite("box", "box", PHOTOGRAPHS[:1], 0.3)
    refusals: Counter = Counter()
    assert place_asset(space, side_only, np.random.default_rng(0), PlacementParams(), (), refusals) is None
    attempts = PlacementParams().attempts_per_object
    assert refusals == {"seen from an elevation none of its views covers": attempts}


def test_the_2d_baseline_pastes_every_photograph_of_a_multi_view_sprite(renderer) -> None:
    views = object_views(multi_view_sprite("box", "box", PHOTOGRAPHS, 0.3), renderer)
    assert [v.elevation_deg for v in views] == [13.0, 51.0, 89.0]
    assert len({v.median_depth_m for v in views}) == 1  # one camera distance for them all
    assert [v.rgba.shape[0] for v in views] == [60, 50, 40]


@pytest.mark.slow
def test_bigbird_photographs_import_as_one_multi_view_sprite(capsys, tmp_path, realdata) -> None:
    """honey_bunches (NP1, NP2) and mahatma_rice (NP1, NP5): each camera's view at its elevation,
    every view at one pixel scale, stored and read back as imported, then placed by a camera."""
    data = ["--data-dir", str(tmp_path / "data")]
    folders = {"honey_bunches": (0.27, [13.0, 32.0]), "mahatma_rice": (0.06, [13.0, 89.0])}
    for name, (height_m, elevations) in folders.items():
        folder = realdata / "objects" / "bigbird" / name
        code, out, err = run_cli(
            capsys,
            *data,
            "objects",
            "import",
            "views",
            str(folder),
            "--height-m",
            str(height_m),
            "--category",
            "box",
        )
        assert code == 0, err
        code, out, _ = run_cli(capsys, *data, "objects", "show", name)
        shown = json.loads(out)
        assert [v["elevation_deg"] for v in shown["views"]] == elevations and shown["kind"] == "sprite"
        (sprite,) = load_objects([name], tmp_path / "data")
        crops = [cut_crop(image, mask) for image, mask, _, _ in find_views(folder)]
        lowest = crops[0][..., 3].any(axis=1).sum()
        for view, crop in zip(sprite.views, crops, strict=True):  # one metre-per-pixel for all views
            vertices = view.asset.mesh.vertices
            card_length_m = np.hypot(vertices[:, 1], vertices[:, 2]).max()
            assert card_length_m == pytest.approx(
                height_m * crop[..., 3].any(axis=1).sum() / lowest, rel=0.02
            )
    out = tmp_path / "out"
    args = ["place", "--scene", "demo_kitchen_0001", "--per-image", "3", "--assets", "honey_bunches"]
    code, _, err = run_cli(capsys, *data, *args, "--images", "1", "--no-compare", "--out", str(out))
    assert code == 0, err
    coco = json.loads((out / "coco.json").read_text())
    assert len(coco["annotations"]) >= 1


@pytest.mark.parametrize("damage", ["no-photographs", "mask-missing", "angle-out-of-range"])
def test_a_bigbird_folder_that_is_not_one_is_refused_in_one_line(capsys, tmp_path, damage: str) -> None:
    folder = tmp_path / "views"
    folder.mkdir()
    photograph = folder / ("NP1_400.jpg" if damage == "angle-out-of-range" else "NP1_0.jpg")
    if damage != "no-photographs":
        cv2.imwrite(str(photograph), np.full((40, 30, 3), 128, np.uint8))
    if damage == "angle-out-of-range":
        cv2.imwrite(str(folder / "NP1_400.pbm"), np.zeros((40, 30), np.uint8))
    args = ["objects", "import", "views", str(folder), "--height-m", "0.2", "--category", "box"]
    code, out, err = run_cli(capsys, "--data-dir", str(tmp_path / "data"), *args)
    expected = {
        "no-photographs": "no BigBird photographs",
        "mask-missing": "NP1_0.pbm",
        "angle-out-of-range": "0-359",
    }
    assert code == 2 and out == "" and err.count("\n") == 1 and expected[damage] in err, err
    assert not (tmp_path / "data" / "objects").exists()
