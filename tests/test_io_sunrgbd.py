"""SUN RGB-D frame folders: depth bit layout, intrinsics, Rtilt -> gravity."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from scene3d.errors import InputError
from scene3d.io import catalog
from scene3d.io.sunrgbd import (
    SUN_FROM_OPENCV,
    decode_sun_depth,
    gravity_from_rtilt,
    read_intrinsics,
    read_rtilt,
    read_sunrgbd_frame,
)

from tests_support import run_cli

A = SUN_FROM_OPENCV
K_TEXT = "518.857901 0 284.582449\n0 519.469611 208.736166\n0 0 1\n"


def encode_sun_depth(depth_mm: np.ndarray) -> np.ndarray:
    """Millimetres in SUN's PNG layout: rotated left by 3 bits within 16 bits."""
    mm = np.asarray(depth_mm, dtype=np.uint16)
    return (mm << 3) | (mm >> 13)


def pitched_down(theta: float) -> np.ndarray:
    """Rtilt of a camera pitched down by theta: its columns are the SUN camera axes in the world."""
    c, s = np.cos(theta), np.sin(theta)
    right, forward, up = [1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]
    return np.column_stack([right, forward, up])


def rolled(phi: float) -> np.ndarray:
    """Rtilt of a camera rolled by phi about its optical axis: its right axis rises by phi."""
    c, s = np.cos(phi), np.sin(phi)
    right, forward, up = [c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]
    return np.column_stack([right, forward, up])


def write_extrinsics(path: Path, rtilt: np.ndarray) -> Path:
    """The extrinsics file whose rotation E gives ``rtilt = A @ E @ A.T`` in the SUN toolbox."""
    path.parent.mkdir(parents=True, exist_ok=True)
    extrinsics = np.column_stack([A.T @ rtilt @ A, np.zeros(3)])
    path.write_text("\n".join(" ".join(f"{v:.17g}" for v in row) for row in extrinsics) + "\n")
    return path


def test_depth_bit_layout_round_trip() -> None:
    mm = np.array([0, 1, 1234, 4321, 7999, 8000], np.uint16)
    encoded = encode_sun_depth(mm)
    assert encoded[2] == 1234 * 8  # 9872: the stored value is the millimetres shifted left by 3
    np.testing.assert_array_equal(decode_sun_depth(encoded), (mm / 1000).astype(np.float32))
    assert decode_sun_depth(encoded).dtype == np.float32


def test_depth_low_bits_are_the_high_bits_of_the_millimetres() -> None:
    # a circular shift: the three low stored bits become the top bits, i.e. a reading > 8 m
    assert decode_sun_depth(np.array([1234 * 8 + 5], np.uint16))[0] == 0.0
    # and beyond 8 m is treated as no reading
    assert decode_sun_depth(encode_sun_depth(np.array([8001, 9000])))[0] == 0.0


def test_intrinsics_parsing(tmp_path) -> None:
    path = tmp_path / "intrinsics.txt"
    path.write_text(K_TEXT)
    k = read_intrinsics(path, 561, 427)
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (
        518.857901,
        519.469611,
        284.582449,
        208.736166,
        561,
        427,
    )
    path.write_text("518.857901 0 284.582449 0 519.469611 208.736166 0 0 1")
    assert read_intrinsics(path, 561, 427) == k


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("518 0 284\n0 519 208\n", "9 numbers"),
        ("518 3 284\n0 519 208\n0 0 1\n", "not a pinhole camera matrix"),
        ("518 0 700\n0 519 208\n0 0 1\n", "principal point"),
        ("518 0 x\n0 519 208\n0 0 1\n", "rows of numbers"),
    ],
)
def test_bad_intrinsics(tmp_path, text, message) -> None:
    path = tmp_path / "intrinsics.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as error:
        read_intrinsics(path, 561, 427)
    assert error.value.where == str(path)


def test_untilted_camera_has_gravity_along_plus_y(tmp_path) -> None:
    np.testing.assert_array_equal(gravity_from_rtilt(np.eye(3)), [0.0, 1.0, 0.0])
    rtilt = read_rtilt(write_extrinsics(tmp_path / "e.txt", np.eye(3)))
    np.testing.assert_array_equal(rtilt, np.eye(3))


def test_pitched_and_rolled_cameras(tmp_path) -> None:
    theta = np.radians(20.0)
    rtilt = read_rtilt(write_extrinsics(tmp_path / "pitch.txt", pitched_down(theta)))
    np.testing.assert_allclose(rtilt, pitched_down(theta), atol=1e-12)
    # looking down, gravity gains a forward (+z) component
    np.testing.assert_allclose(gravity_from_rtilt(rtilt), [0.0, np.cos(theta), np.sin(theta)], atol=1e-12)
    phi = np.radians(10.0)
    # the camera's right axis rises by phi, so down appears towards the image's left (-x)
    np.testing.assert_allclose(gravity_from_rtilt(rolled(phi)), [-np.sin(phi), np.cos(phi), 0.0], atol=1e-12)


def test_gravity_agrees_with_the_sun_toolbox_world(tmp_path) -> None:
    """Points on a plane perpendicular to our gravity have constant height in SUN's z-up world."""
    rtilt = pitched_down(np.radians(25.0)) @ rolled(np.radians(-7.0))
    g = gravity_from_rtilt(rtilt)
    rng = np.random.default_rng(0)
    tangent = np.linalg.svd(g[None, :])[2][1:]  # two directions perpendicular to g
    floor_cv = 1.3 * g + rng.uniform(-2, 2, (50, 2)) @ tangent  # 1.3 m below the camera
    world = (rtilt @ (A @ floor_cv.T)).T  # the toolbox: Rtilt * [x, z, -y]
    np.testing.assert_allclose(world[:, 2], -1.3, atol=1e-12)


def test_extrinsics_must_hold_a_rotation(tmp_path) -> None:
    path = tmp_path / "e.txt"
    path.write_text("1 0 0 0\n0 2 0 0\n0 0 1 0\n")
    with pytest.raises(InputError, match="not a rotation"):
        read_rtilt(path)
    path.write_text("1 0 0\n0 1 0\n0 0 1\n")
    with pytest.raises(InputError, match="3x4"):
        read_rtilt(path)


def make_frame_folder(root: Path, name: str = "NYU0042", theta_deg: float = 15.0) -> Path:
    folder = root / name
    (folder / "image").mkdir(parents=True)
    rgb = np.full((427, 561, 3), (30, 160, 90), np.uint8)
    assert cv2.imwrite(str(folder / "image" / f"{name}.jpg"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    mm = np.full((427, 561), 2345, np.uint16)
    mm[:20, :] = 0
    mm[-5:, :] = 8500  # beyond 8 m
    for sub, offset in (("depth", 0), ("depth_bfx", 100)):
        (folder / sub).mkdir()
        assert cv2.imwrite(str(folder / sub / f"{name}.png"), encode_sun_depth(mm + offset * (mm > 0)))
    (folder / "intrinsics.txt").write_text(K_TEXT)
    write_extrinsics(folder / "extrinsics" / "20140101000000.txt", np.eye(3))
    write_extrinsics(folder / "extrinsics" / "20150118235150.txt", pitched_down(np.radians(theta_deg)))
    (folder / "scene.txt").write_text("bedroom")
    return folder


def test_read_frame_folder(tmp_path) -> None:
    folder = make_frame_folder(tmp_path)
    scene = read_sunrgbd_frame(folder)
    assert scene.scene_id == "sun_bedroom_nyu0042"  # the distributed folder name, as a valid id
    assert scene.rgb.shape == (427, 561, 3)
    assert np.abs(scene.rgb.astype(int) - [30, 160, 90]).max() <= 3  # JPEG
    assert scene.depth_m[100, 100] == np.float32(2.345)
    assert not scene.valid_depth[:20].any() and not scene.valid_depth[-5:].any()
    assert scene.intrinsics.cx == 284.582449 and scene.intrinsics.width == 561
    theta = np.radians(15.0)  # from the newest extrinsics file
    np.testing.assert_allclose(scene.gravity, [0.0, np.cos(theta), np.sin(theta)], atol=1e-9)
    assert scene.metadata["scene_type"] == "bedroom" and scene.metadata["dataset"] == "sunrgbd"
    np.testing.assert_allclose(scene.metadata["rtilt"], pitched_down(theta), atol=1e-12)
    assert read_sunrgbd_frame(folder, use_bfx_depth=True).depth_m[100, 100] == np.float32(2.445)


@pytest.mark.parametrize(
    "damage, where, problem",
    [
        ("intrinsics.txt", "intrinsics.txt", "file not found"),
        ("image", "image", "folder not found"),
        ("depth", "depth", "folder not found"),
        ("image/NYU0042.jpg", "image", r"exactly one colour image \(.jpg/.jpeg/.png\) file, found none"),
    ],
)
def test_missing_pieces_name_the_file(tmp_path, damage: str, where: str, problem: str) -> None:
    folder = make_frame_folder(tmp_path)
    target = folder / damage
    shutil.rmtree(target) if target.is_dir() else target.unlink()
    with pytest.raises(InputError, match=problem) as error:
        read_sunrgbd_frame(folder)
    assert error.value.where == str(folder / where)


def test_a_frame_as_distributed_capitals_and_no_extrinsics_or_scene_type(tmp_path) -> None:
    """Capital suffixes, no extrinsics (gravity left to the planes) and no scene.txt still read."""
    folder = make_frame_folder(tmp_path, "0000103")
    (folder / "image" / "0000103.jpg").rename(folder / "image" / "0000103.JPG")
    shutil.rmtree(folder / "extrinsics")
    (folder / "scene.txt").unlink()
    scene = read_sunrgbd_frame(folder, prefix="kv2")
    assert scene.scene_id == "kv2_0000103" and scene.gravity is None
    assert scene.metadata["rtilt"] is None and "gravity is estimated" in scene.metadata["note"]


def test_a_folder_of_frames_imports_each_under_its_own_id(capsys, tmp_path) -> None:
    root = tmp_path / "SUNRGBD" / "kv1"
    for name in ("NYU0042", "NYU0043"):
        make_frame_folder(root / "NYUdata", name)
    data = ["--data-dir", str(tmp_path / "data")]
    code, _, err = run_cli(capsys, *data, "import", "sunrgbd", str(root), "--prefix", "kv1")
    assert code == 0, err
    assert {"kv1_bedroom_nyu0042", "kv1_bedroom_nyu0043"} <= set(catalog.list_scenes(tmp_path / "data"))
    code, _, err = run_cli(capsys, *data, "import", "sunrgbd", str(root), "--id", "one")
    assert code == 2 and "--id names one frame, but the folder holds 2" in err and err.count("\n") == 1
    code, _, err = run_cli(
        capsys,
        *data,
        "import",
        "sunrgbd",
        str(tmp_path / "SUNRGBD" / "kv1" / "NYUdata" / "NYU0042"),
        "--id",
        "mine",
    )
    assert code == 0 and "mine" in catalog.list_scenes(tmp_path / "data"), err
    code, _, err = run_cli(capsys, *data, "import", "sunrgbd", str(tmp_path / "data"))
    assert code == 2 and "no SUN RGB-D frame in it" in err, err


def test_depth_size_must_match_the_image(tmp_path) -> None:
    folder = make_frame_folder(tmp_path)
    depth_path = folder / "depth" / "NYU0042.png"
    assert cv2.imwrite(str(depth_path), encode_sun_depth(np.full((240, 320), 2000)))
    with pytest.raises(InputError, match="depth is 320x240, the image 561x427") as error:
        read_sunrgbd_frame(folder)
    assert error.value.where == str(depth_path)


def test_frames_that_would_share_an_id_or_a_bad_prefix_import_nothing(capsys, tmp_path) -> None:
    root = tmp_path / "frames"
    make_frame_folder(root / "a", "F1")
    make_frame_folder(root / "b", "f1")  # folder names differing in case only: one id
    data = ["--data-dir", str(tmp_path / "data")]
    code, _, err = run_cli(capsys, *data, "import", "sunrgbd", str(root), "--overwrite")
    assert code == 2 and err.count("\n") == 1
    assert "gets the id sun_bedroom_f1 as" in err and "--id" in err
    assert not (tmp_path / "data" / "scenes").exists()
    code, _, err = run_cli(capsys, *data, "import", "sunrgbd", str(root / "a"), "--prefix", "../x")
    assert code == 2 and "--prefix" in err and "is not a valid id start" in err
