"""The scene folder format: round trip and one clear error per bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from scene3d.camera import Intrinsics
from scene3d.errors import InputError
from scene3d.io.folder import load_scene_folder, write_scene_folder
from scene3d.scene import Scene

K = Intrinsics(50.0, 50.0, 15.5, 11.5, 32, 24)


def make_scene(**changes) -> Scene:
    rng = np.random.default_rng(0)
    fields = {
        "scene_id": "tiny",
        "rgb": rng.integers(0, 255, (24, 32, 3), dtype=np.uint8),
        "depth_m": rng.uniform(0.5, 3.0, (24, 32)).astype(np.float32),
        "intrinsics": K,
        "labels": np.tile(np.arange(3, dtype=np.int32), (24, 11))[:, :32],
        "label_names": {1: "floor", 2: "counter"},
        "gravity": np.array([0.0, 0.8, 0.6]),
    }
    fields.update(changes)
    return Scene(**fields)


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    write_scene_folder(make_scene(), tmp_path / "tiny")
    return tmp_path / "tiny"


def edit_spec(folder: Path, **changes) -> None:
    spec = json.loads((folder / "scene.json").read_text())
    spec.update(changes)
    (folder / "scene.json").write_text(json.dumps(spec))


def test_round_trip_keeps_every_field(folder: Path) -> None:
    original = make_scene()
    loaded = load_scene_folder(folder)
    assert loaded.scene_id == "tiny"
    assert loaded.intrinsics == K
    np.testing.assert_array_equal(loaded.rgb, original.rgb)
    np.testing.assert_allclose(loaded.depth_m, original.depth_m, atol=0.0005 + 1e-7)
    np.testing.assert_array_equal(loaded.labels, original.labels)
    assert loaded.label_names == {1: "floor", 2: "counter"}
    np.testing.assert_allclose(loaded.gravity, [0.0, 0.8, 0.6])


def test_depth_scale_is_applied(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.full((24, 32), 5000, np.uint16))
    edit_spec(folder, depth_scale_m=1 / 5000)
    assert np.allclose(load_scene_folder(folder).depth_m, 1.0)


def expect_error(folder: Path, file_name: str, fragment: str) -> None:
    with pytest.raises(InputError) as caught:
        load_scene_folder(folder)
    assert caught.value.where.endswith(file_name)
    assert fragment in caught.value.reason


def test_missing_depth_file(folder: Path) -> None:
    (folder / "depth.png").unlink()
    expect_error(folder, "depth.png", "file not found")


def test_rgb_depth_size_mismatch(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.full((20, 30), 1000, np.uint16))
    expect_error(folder, "depth.png", "30x20 but intrinsics say 32x24")


def test_all_zero_depth(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.zeros((24, 32), np.uint16))
    expect_error(folder, "depth.png", "no valid reading")


def test_corrupt_colour_image(folder: Path) -> None:
    data = (folder / "color.png").read_bytes()
    (folder / "color.png").write_bytes(data[: len(data) // 3])
    expect_error(folder, "color.png", "not a readable image")


def test_eight_bit_depth_is_rejected(folder: Path) -> None:
    cv2.imwrite(str(folder / "depth.png"), np.full((24, 32), 100, np.uint8))
    expect_error(folder, "depth.png", "must be 16-bit")


def test_missing_intrinsics(folder: Path) -> None:
    spec = json.loads((folder / "scene.json").read_text())
    del spec["intrinsics"]
    (folder / "scene.json").write_text(json.dumps(spec))
    expect_error(folder, "scene.json", "missing required field(s) intrinsics")


def test_incomplete_intrinsics(folder: Path) -> None:
    edit_spec(folder, intrinsics={"fx": 50, "fy": 50, "cx": 15.5, "width": 32, "height": 24})
    expect_error(folder, "scene.json", "intrinsics lack cy")


def test_non_finite_intrinsics(folder: Path) -> None:
    spec = (folder / "scene.json").read_text().replace('"fx": 50.0', '"fx": NaN')
    (folder / "scene.json").write_text(spec)
    expect_error(folder, "scene.json", "'intrinsics.fx' must be a finite number")


def test_unknown_field_is_rejected(folder: Path) -> None:
    edit_spec(folder, depth_scale=0.001)
    expect_error(folder, "scene.json", "unknown field(s) depth_scale")


def test_member_may_not_leave_the_folder(folder: Path) -> None:
    edit_spec(folder, depth="../elsewhere/depth.png")
    expect_error(folder, "scene.json", "points outside the folder")


def test_unnamed_label_ids(folder: Path) -> None:
    edit_spec(folder, label_names={"1": "floor"})
    expect_error(folder, "scene.json", "label ids [2]")


def test_zero_gravity(folder: Path) -> None:
    edit_spec(folder, gravity=[0, 0, 0])
    expect_error(folder, "scene.json", "zero vector")


def test_not_json(folder: Path) -> None:
    (folder / "scene.json").write_text("{not json")
    expect_error(folder, "scene.json", "not valid JSON")


def test_record_validation_rejects_negative_depth() -> None:
    with pytest.raises(InputError, match="negative"):
        make_scene(depth_m=np.full((24, 32), -1.0, np.float32))
