"""The NYU Depth v2 labeled-set reader on small MATLAB v7.3 files built like the real one."""

from __future__ import annotations

import inspect
from pathlib import Path

import h5py
import numpy as np
import pytest

from scene3d.errors import InputError
from scene3d.io.nyu_labeled import (
    accel_to_gravity,
    count_frames,
    iter_frames,
    scene_ids,
    validate_file,
)
from scene3d.io.nyu_raw import NYU_RGB_INTRINSICS

H, W = 480, 640
G = 9.80665
NAMES = ["wall", "floor", "cabinet", ""]
SCENE_TYPES = ["kitchen", "bedroom", "kitchen", "bedroom"]
SCENES = ["kitchen_0028", "bedroom_0004", "kitchen_0028", "bedroom_0012"]
PITCH = np.radians(30.0)
# accelerometer readings (x left, y up, z forward, along gravity): level, pitched down 30 deg,
# rolled so gravity leans to the camera's right, and a missing (zero) reading
ACCEL = [
    (0.0, -G, 0.0, 0.0),
    (0.0, -G * np.cos(PITCH), G * np.sin(PITCH), -30.0),
    (-0.5 * G, -np.sqrt(0.75) * G, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
]
MATLAB_HEADER = (
    (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Jan 12 10:00:00 2012 HDF5 schema 1.00 ."
    ).ljust(116)
    + b"\x00" * 8
    + b"\x00\x02"
    + b"IM"
)


def make_frames(height: int = H, width: int = W) -> list[dict]:
    frames = []
    for i, (scene_type, scene) in enumerate(zip(SCENE_TYPES, SCENES, strict=True)):
        rgb = np.zeros((height, width, 3), np.uint8)
        rgb[0, 0] = i  # which frame this is
        rgb[10, min(600, width - 1)] = (255, 0, 0)
        depth = np.full((height, width), 1.5 + i, np.float32)
        depth[:, : width // 2] += np.linspace(0, 1, height, dtype=np.float32)[:, None]
        raw = depth.copy()
        raw[100:150, 200:260] = 0.0  # a hole
        labels = np.zeros((height, width), np.uint16)
        labels[300:, :] = 2  # floor
        labels[:100, :] = 1  # wall
        labels[200:260, 400:500] = 3  # cabinet
        frames.append(
            {"rgb": rgb, "depth": depth, "raw": raw, "labels": labels, "type": scene_type, "scene": scene}
        )
    return frames


def _char(refs: h5py.Group, key: str, text: str) -> h5py.Reference:
    """A MATLAB char array as v7.3 stores it: uint16 code units, shape (L, 1); '' as MATLAB_empty."""
    if text:
        dataset = refs.create_dataset(key, data=np.array([[ord(c)] for c in text], np.uint16))
        dataset.attrs["MATLAB_int_decode"] = np.int32(2)
    else:
        dataset = refs.create_dataset(key, data=np.zeros(2, np.uint64))
        dataset.attrs["MATLAB_empty"] = np.uint8(1)
    dataset.attrs["MATLAB_class"] = np.bytes_("char")
    return dataset.ref


def _cell(f: h5py.File, name: str, texts: list[str]) -> None:
    """A MATLAB n x 1 cell array of strings: h5py shape (1, n) of object references."""
    refs = f.require_group("#refs#")
    cell = f.create_dataset(name, (1, len(texts)), dtype=h5py.ref_dtype)
    for i, text in enumerate(texts):
        cell[0, i] = _char(refs, str(len(refs)), text)
    cell.attrs["MATLAB_class"] = np.bytes_("cell")


def _array(f: h5py.File, name: str, data: np.ndarray, matlab_class: str) -> None:
    dataset = f.create_dataset(name, data=data, chunks=(1, *data.shape[1:]), compression="gzip")
    dataset.attrs["MATLAB_class"] = np.bytes_(matlab_class)


def write_labeled_mat(
    path: Path, frames: list[dict], names: list[str] = NAMES, accel_by_row: bool = False, skip: str = ""
) -> Path:
    """Write frames in the layout of nyu_depth_v2_labeled.mat (MATLAB column-major, so dims reversed)."""
    fields = {
        "images": (np.stack([fr["rgb"].transpose(2, 1, 0) for fr in frames]), "uint8"),
        "depths": (np.stack([fr["depth"].T for fr in frames]), "single"),
        "rawDepths": (np.stack([fr["raw"].T for fr in frames]), "single"),
        "labels": (np.stack([fr["labels"].T for fr in frames]), "uint16"),
    }
    accel = np.array(ACCEL[: len(frames)], np.float32)
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, (data, matlab_class) in fields.items():
            if name != skip:
                _array(f, name, data, matlab_class)
        f.create_dataset("accelData", data=accel if accel_by_row else accel.T).attrs["MATLAB_class"] = (
            np.bytes_("single")
        )
        _cell(f, "names", names)
        _cell(f, "sceneTypes", [fr["type"] for fr in frames])
        _cell(f, "scenes", [fr["scene"] for fr in frames])
    with path.open("r+b") as out:
        out.write(MATLAB_HEADER)
    return path


@pytest.fixture(scope="module")
def frames() -> list[dict]:
    return make_frames()


@pytest.fixture(scope="module")
def mat(tmp_path_factory, frames) -> Path:
    return write_labeled_mat(tmp_path_factory.mktemp("nyu") / "nyu_depth_v2_labeled.mat", frames)


@pytest.fixture(scope="module")
def scenes(mat):
    return list(iter_frames(mat))


def test_the_fixture_is_a_matlab_v73_file(mat) -> None:
    assert mat.read_bytes()[:19] == b"MATLAB 7.3 MAT-file"
    with h5py.File(mat, "r") as f:
        assert f["images"].shape == (4, 3, 640, 480)
        assert f["rawDepths"].shape == (4, 640, 480)
        assert f["names"].shape == (1, 4)
        assert f["accelData"].shape == (4, 4)


def test_ids_number_each_scene_type_in_file_order(scenes) -> None:
    assert [s.scene_id for s in scenes] == [
        "nyu_kitchen_0001",
        "nyu_bedroom_0001",
        "nyu_kitchen_0002",
        "nyu_bedroom_0002",
    ]
    assert scene_ids(["a", "a", "b", "a"]) == ["nyu_a_0001", "nyu_a_0002", "nyu_b_0001", "nyu_a_0003"]


def test_rgb_arrives_upright_in_rgb_order(scenes) -> None:
    for i, scene in enumerate(scenes):
        assert scene.rgb.shape == (480, 640, 3) and scene.rgb.dtype == np.uint8
        assert scene.rgb[10, 600].tolist() == [255, 0, 0]
        assert scene.rgb[0, 0].tolist() == [i, i, i]
        assert scene.rgb[600 % 480, 10].tolist() == [0, 0, 0]


def test_raw_depth_in_metres_with_holes_by_default(scenes, frames) -> None:
    scene = scenes[1]
    np.testing.assert_array_equal(scene.depth_m, frames[1]["raw"])
    assert scene.depth_m.dtype == np.float32
    assert not scene.valid_depth[120, 230] and scene.valid_depth[120, 300]
    assert scene.depth_m[479, 0] == pytest.approx(3.5)  # 1.5 + frame 1 + gradient 1 at the last row
    assert scene.depth_m[0, 639] == pytest.approx(2.5)


def test_inpainted_depth_on_request(mat, frames) -> None:
    scene = next(iter_frames(mat, use_raw_depth=False))
    np.testing.assert_array_equal(scene.depth_m, frames[0]["depth"])
    assert scene.valid_depth.all()


def test_labels_and_their_names(scenes, frames) -> None:
    scene = scenes[0]
    assert scene.labels.dtype == np.int32
    np.testing.assert_array_equal(scene.labels, frames[0]["labels"])
    assert scene.label_names == {1: "wall", 2: "floor", 3: "cabinet", 4: ""}
    assert scene.label_names[int(scene.labels[230, 450])] == "cabinet"
    assert scene.label_names[int(scene.labels[479, 0])] == "floor"


def test_gravity_from_the_accelerometer(scenes) -> None:
    np.testing.assert_allclose(scenes[0].gravity, [0.0, 1.0, 0.0], atol=1e-6)
    # pitched down: gravity gains a forward (+z) component
    np.testing.assert_allclose(scenes[1].gravity, [0.0, np.cos(PITCH), np.sin(PITCH)], atol=1e-6)
    # rolled: gravity leans towards +x (image right)
    np.testing.assert_allclose(scenes[2].gravity, [0.5, np.sqrt(0.75), 0.0], atol=1e-6)
    assert scenes[3].gravity is None
    assert accel_to_gravity(np.array([np.nan, 1.0, 0.0])) is None


def test_accel_data_stored_frame_major_gives_the_same_gravity(tmp_path, frames, scenes) -> None:
    # three frames: with four, (4, 4) is ambiguous and read in the MATLAB layout
    path = write_labeled_mat(tmp_path / "by_row.mat", frames[:3], accel_by_row=True)
    with h5py.File(path, "r") as f:
        assert f["accelData"].shape == (3, 4)
    for scene, expected in zip(iter_frames(path), scenes[:3], strict=True):
        np.testing.assert_allclose(scene.gravity, expected.gravity)


def test_metadata_and_intrinsics(scenes, mat) -> None:
    assert scenes[2].metadata == {
        "dataset": "nyu_depth_v2_labeled",
        "scene": "kitchen_0028",
        "frame_index": 2,
        "source": str(mat),
    }
    assert scenes[0].intrinsics == NYU_RGB_INTRINSICS
    k = scenes[0].intrinsics
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx((518.857901, 519.469611, 325.582449, 253.736166))


def test_frames_are_read_one_at_a_time(mat, monkeypatch) -> None:
    assert inspect.isgeneratorfunction(iter_frames)
    reads = []
    original = h5py.Dataset.__getitem__

    def spy(self, args, *rest):
        reads.append((self.name, args))
        return original(self, args, *rest)

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    frames = iter_frames(mat)
    assert reads == []  # nothing is opened before iteration starts
    first = next(frames)
    frames.close()
    assert first.scene_id == "nyu_kitchen_0001"
    big = [(name, args) for name, args in reads if name in ("/images", "/depths", "/rawDepths", "/labels")]
    assert sorted(name for name, _ in big) == ["/images", "/labels", "/rawDepths"]
    assert all(args == 0 for _, args in big)


def test_count_and_validate(mat) -> None:
    assert count_frames(mat) == 4
    validate_file(mat)


def test_a_bad_frame_fails_only_when_reached(tmp_path, frames) -> None:
    broken = [dict(fr) for fr in frames]
    broken[2]["raw"] = broken[2]["raw"].copy()
    broken[2]["raw"][5, 5] = np.nan
    path = write_labeled_mat(tmp_path / "nan.mat", broken)
    iterator = iter_frames(path)
    assert [next(iterator).scene_id, next(iterator).scene_id] == ["nyu_kitchen_0001", "nyu_bedroom_0001"]
    with pytest.raises(InputError, match="rawDepths of frame 2 has NaN") as error:
        next(iterator)
    assert str(path) in str(error.value)


def test_not_hdf5_is_an_input_error(tmp_path) -> None:
    path = tmp_path / "nyu_depth_v2_labeled.mat"
    path.write_bytes(b"MATLAB 5.0 MAT-file, not HDF5" + bytes(200))
    for call in (validate_file, count_frames, lambda p: next(iter_frames(p))):
        with pytest.raises(InputError, match="not a readable HDF5") as error:
            call(path)
        assert error.value.where == str(path)


def test_truncated_file_is_an_input_error(tmp_path, mat) -> None:
    path = tmp_path / "truncated.mat"
    path.write_bytes(mat.read_bytes()[: mat.stat().st_size // 2])
    with pytest.raises(InputError) as error:
        list(iter_frames(path))
    assert error.value.where == str(path)


def test_missing_file_and_missing_field(tmp_path, frames) -> None:
    with pytest.raises(InputError, match="file not found"):
        validate_file(tmp_path / "absent.mat")
    path = write_labeled_mat(tmp_path / "no_raw.mat", frames, skip="rawDepths")
    with pytest.raises(InputError, match="rawDepths") as error:
        validate_file(path)
    assert error.value.where == str(path)


def test_wrong_frame_size_is_rejected(tmp_path) -> None:
    path = write_labeled_mat(tmp_path / "small.mat", make_frames(240, 320))
    with pytest.raises(InputError, match=r"expected \(4, 3, 640, 480\)"):
        validate_file(path)


def test_cell_length_must_match_the_frames(tmp_path, frames) -> None:
    path = write_labeled_mat(tmp_path / "short.mat", frames)
    with h5py.File(path, "r+") as f:
        del f["scenes"]
        _cell(f, "scenes", SCENES[:3])
    with pytest.raises(InputError, match="'scenes' has 3 entries for 4 frames"):
        validate_file(path)


def test_label_without_a_name_is_rejected(tmp_path, frames) -> None:
    path = write_labeled_mat(tmp_path / "few_names.mat", frames, names=["wall", "floor"])
    with pytest.raises(InputError, match="'names' has 2 classes"):
        next(iter_frames(path))
