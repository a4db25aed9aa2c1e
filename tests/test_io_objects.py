"""Object import: meshes with declared units, BigBird-style crops, the object folder format."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from scene3d.errors import InputError
from scene3d.io.images import read_rgb
from scene3d.io.objects import import_crop, import_mesh, load_object, read_crop_mask, refine_mask, save_object
from scene3d.objects import sprite_asset
from scene3d.render import Lighting

from tests_support import NYU

BIGBIRD_VIEWS = [
    "honey_bunches/NP1_123",
    "honey_bunches/NP2_342",
    "mahatma_rice/NP1_228",
    "mahatma_rice/NP5_348",
]


def write_box_obj(path: Path, size: float) -> Path:
    trimesh.creation.box(extents=[size, size * 0.5, size * 2]).export(path)
    return path


def test_mesh_in_millimetres_declared_as_metres_is_rejected(tmp_path: Path) -> None:
    path = write_box_obj(tmp_path / "box.obj", 80.0)  # an 80 mm box written in millimetres
    with pytest.raises(InputError) as caught:
        import_mesh(path, "m", "box", "box")
    assert caught.value.where.endswith("box.obj")
    assert "160 m long" in caught.value.reason and "mm it would be plausible" in caught.value.reason
    asset = import_mesh(path, "mm", "box", "box")
    np.testing.assert_allclose(sorted(asset.mesh.extents), [0.04, 0.08, 0.16], atol=1e-9)


def test_mesh_lands_in_the_object_frame(tmp_path: Path) -> None:
    mesh = trimesh.creation.box(extents=[0.1, 0.3, 0.05])
    mesh.apply_translation([1.0, 2.0, 3.0])
    mesh.export(tmp_path / "offset.ply")
    asset = import_mesh(tmp_path / "offset.ply", "m", "slab", "slab", up_axis="y")
    low, high = asset.mesh.bounds
    assert low[2] == pytest.approx(0.0) and high[2] == pytest.approx(0.3)
    np.testing.assert_allclose((low[:2] + high[:2]) / 2, 0.0, atol=1e-12)
    assert asset.height_m == pytest.approx(0.3)


def test_mesh_with_no_faces(tmp_path: Path) -> None:
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InputError, match="mesh has no faces"):
        import_mesh(tmp_path / "points.obj", "m", "p", "p")


def test_mesh_with_nan_vertices(tmp_path: Path) -> None:
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 0.1 0 0\nv nan 0.1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="NaN"):
        import_mesh(tmp_path / "nan.obj", "m", "n", "n")


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("model.stl", b"solid x", "unsupported mesh format"),
        ("broken.glb", b"glTF garbage", "not a readable mesh"),
    ],
)
def test_unreadable_meshes(tmp_path: Path, name: str, content: bytes, fragment: str) -> None:
    (tmp_path / name).write_bytes(content)
    with pytest.raises(InputError, match=fragment):
        import_mesh(tmp_path / name, "m", "x", "x")


def test_sprite_silhouette_follows_the_alpha_mask(renderer) -> None:
    rgba = np.zeros((120, 80, 4), np.uint8)
    rgba[..., :3] = 200
    cv2.circle(rgba, (40, 60), 35, (200, 50, 50, 255), -1)
    rgba[50:70, 30:50, 3] = 0  # a hole
    asset = sprite_asset("disc", "disc", rgba, 0.12)
    assert asset.height_m == pytest.approx(70 * 0.12 / 70)
    # fronto-parallel at a distance where one crop pixel is one image pixel
    metres_per_px = 0.12 / 71
    distance = NYU.fx * metres_per_px
    pose = np.eye(4)
    pose[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    pose[:3, 3] = [0.0, 0.06, distance]
    out = renderer.render(NYU, asset, pose, Lighting())
    alpha_area = int((rgba[..., 3] >= 128).sum())
    assert abs(int(out.mask.sum()) - alpha_area) < 0.03 * alpha_area
    # the sprite's middle is at the optical axis, and so is the hole in its alpha
    assert not out.mask[round(NYU.cy), round(NYU.cx)]
    assert out.mask[round(NYU.cy) + 20, round(NYU.cx)]


def test_crop_with_white_object_mask(tmp_path: Path) -> None:
    image = np.full((60, 50, 3), 230, np.uint8)
    image[10:50, 15:35] = (30, 90, 160)
    mask = np.zeros((60, 50), np.uint8)
    mask[10:50, 15:35] = 255
    cv2.imwrite(str(tmp_path / "crop.png"), image)
    cv2.imwrite(str(tmp_path / "mask.png"), mask)
    asset = import_crop(
        tmp_path / "crop.png", tmp_path / "mask.png", 0.2, "tile", "tile", object_is="white", refine=False
    )
    assert asset.is_sprite and asset.height_m == pytest.approx(0.2)
    assert asset.sprite_rgba.shape == (44, 24, 4)
    np.testing.assert_allclose(asset.mesh.extents, [0.1, 0.0, 0.2], atol=1e-9)


def test_a_crop_mask_of_a_few_pixels_is_no_view(tmp_path: Path) -> None:
    image = np.full((60, 50, 3), 230, np.uint8)
    mask = np.full((60, 50), 255, np.uint8)
    mask[20:26, 20:26] = 0  # a 6x6 speck of "object"
    cv2.imwrite(str(tmp_path / "crop.png"), image)
    cv2.imwrite(str(tmp_path / "mask.pbm"), mask)
    with pytest.raises(InputError, match=r"mask's object is 6x6 pixels \(36 in all\): too small"):
        import_crop(tmp_path / "crop.png", tmp_path / "mask.pbm", 0.2, "x", "x")
    mask[20:36, 20:36] = 0  # 16x16, 256 pixels: the least that counts
    cv2.imwrite(str(tmp_path / "mask.pbm"), mask)
    assert import_crop(tmp_path / "crop.png", tmp_path / "mask.pbm", 0.2, "x", "x", refine=False).is_sprite


def test_crop_mask_of_the_wrong_size(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "crop.png"), np.zeros((60, 50, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "mask.pbm"), np.zeros((30, 50), np.uint8))
    with pytest.raises(InputError, match="mask is 50x30 but the image is 50x60"):
        import_crop(tmp_path / "crop.png", tmp_path / "mask.pbm", 0.2, "x", "x")


def test_object_folder_round_trip(tmp_path: Path) -> None:
    rgba = np.zeros((40, 30, 4), np.uint8)
    rgba[5:35, 5:25] = (10, 200, 30, 255)
    sprite = sprite_asset("leaf", "leaf", rgba, 0.1)
    save_object(sprite, tmp_path / "leaf", {"from": "test"})
    loaded = load_object(tmp_path / "leaf")
    assert loaded.is_sprite and loaded.category == "leaf"
    np.testing.assert_array_equal(loaded.sprite_rgba, rgba)
    np.testing.assert_allclose(loaded.mesh.vertices, sprite.mesh.vertices)
    box = import_mesh(write_box_obj(tmp_path / "b.obj", 0.1), "m", "b", "b")
    save_object(box, tmp_path / "b", {})
    again = load_object(tmp_path / "b")
    np.testing.assert_allclose(again.mesh.bounds, box.mesh.bounds, atol=1e-7)


def test_ycb_banana_imports_with_its_texture(realdata) -> None:
    path = realdata / "meshes" / "ycb_banana" / "textured_simple_reoriented.obj"
    banana = import_mesh(path, "m", "ycb_banana", "banana")
    assert max(banana.mesh.extents) == pytest.approx(0.196, abs=0.002)
    texture = banana.mesh.visual.material.baseColorTexture
    assert max(texture.size) == 1024
    texels = np.asarray(texture.convert("RGB"))
    uv = banana.mesh.visual.uv
    rows = np.clip(((1 - uv[:, 1]) * texels.shape[0]).astype(int), 0, texels.shape[0] - 1)
    cols = np.clip((uv[:, 0] * texels.shape[1]).astype(int), 0, texels.shape[1] - 1)
    colours = texels[rows, cols]
    # a yellow banana: the texels its vertices map to have more red and green than blue
    red, green, blue = np.median(colours, axis=0)
    assert red > blue + 40 and green > blue + 40


@pytest.mark.slow
@pytest.mark.parametrize("view", BIGBIRD_VIEWS)
def test_bigbird_refined_mask_covers_the_product_not_the_turntable(realdata, view: str) -> None:
    folder = realdata / "objects" / "bigbird"
    rgb = read_rgb(folder / f"{view}.jpg")
    given = read_crop_mask(folder / f"{view}.pbm", rgb.shape[:2], "black")
    refined = refine_mask(rgb, given)
    rows = np.flatnonzero(given.any(axis=1))
    # the glass turntable and the product's reflection lie below the product: nothing refined there
    assert not refined[rows[-1] + 12 :].any()
    # the product itself: the mask's interior stays, and the outline moves by a few pixels only
    interior = cv2.erode(given.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
    assert refined[interior].all()
    assert (given & refined).sum() / (given | refined).sum() > 0.85


@pytest.mark.slow
def test_bigbird_crop_imports_as_a_sprite_of_its_real_height(realdata) -> None:
    folder = realdata / "objects" / "bigbird" / "honey_bunches"
    sprite = import_crop(folder / "NP1_123.jpg", folder / "NP1_123.pbm", 0.27, "honey_bunches", "cereal_box")
    assert sprite.height_m == pytest.approx(0.27)
    width_px, height_px = sprite.sprite_rgba.shape[1], sprite.sprite_rgba.shape[0]
    assert sprite.mesh.extents[0] == pytest.approx(0.27 * (width_px - 4) / (height_px - 4), rel=0.03)
