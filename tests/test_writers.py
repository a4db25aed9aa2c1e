"""YOLO, VOC and BOP outputs agree with the COCO annotations they are written beside; COCO is
streamed as the indented JSON of its content."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st
from pycocotools.coco import COCO

from scene3d.io.files import json_bytes
from scene3d.io.images import read_image
from scene3d.writers.coco import coco_json_chunks

from tests_support import run_cli


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    from scene3d.cli import main

    out = tmp_path_factory.mktemp("formats") / "out"
    code = main(
        [
            "place",
            "--scene",
            "demo_shelf_0001",
            "--per-image",
            "5",
            "--images",
            "2",
            "--assets",
            "soda_can,mug,bottle",
            "--formats",
            "coco,yolo,voc,bop",
            "--no-compare",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return out


def coco_boxes(out: Path) -> tuple[dict, dict[int, list]]:
    coco = json.loads((out / "coco.json").read_text())
    boxes: dict[int, list] = {}
    for annotation in coco["annotations"]:
        boxes.setdefault(annotation["image_id"], []).append(annotation)
    return coco, boxes


@pytest.mark.slow
def test_yolo_labels_are_the_normalised_visible_boxes(dataset: Path) -> None:
    coco, boxes = coco_boxes(dataset)
    names = [c["name"] for c in coco["categories"]]
    data = (dataset / "data.yaml").read_text()
    for index, name in enumerate(names):
        assert f"  {index}: {name}\n" in data
    for image in coco["images"]:
        lines = (
            (dataset / "labels" / Path(image["file_name"]).with_suffix(".txt").name).read_text().splitlines()
        )
        expected = boxes.get(image["id"], [])
        assert len(lines) == len(expected)
        for line, annotation in zip(lines, expected, strict=True):
            cls, cx, cy, w, h = line.split()
            x, y, bw, bh = annotation["bbox"]
            category = next(c["name"] for c in coco["categories"] if c["id"] == annotation["category_id"])
            assert names[int(cls)] == category
            assert float(cx) == pytest.approx((x + bw / 2) / 640, abs=1e-6)
            assert float(cy) == pytest.approx((y + bh / 2) / 480, abs=1e-6)
            assert float(w) == pytest.approx(bw / 640, abs=1e-6) and float(h) == pytest.approx(
                bh / 480, abs=1e-6
            )


def test_voc_boxes_are_one_based_inclusive(dataset: Path) -> None:
    coco, boxes = coco_boxes(dataset)
    for image in coco["images"]:
        root = ElementTree.parse(
            dataset / "voc" / Path(image["file_name"]).with_suffix(".xml").name
        ).getroot()
        objects = root.findall("object")
        assert len(objects) == len(boxes.get(image["id"], []))
        for item, annotation in zip(objects, boxes.get(image["id"], []), strict=True):
            box = {child.tag: int(child.text) for child in item.find("bndbox")}
            x, y, w, h = annotation["bbox"]
            assert (box["xmin"], box["ymin"], box["xmax"], box["ymax"]) == (x + 1, y + 1, x + w, y + h)
            ax, ay, aw, ah = annotation["amodal_bbox"]
            truncated = ax < 0 or ay < 0 or ax + aw > 640 or ay + ah > 480
            assert item.find("truncated").text == str(int(truncated))
            assert item.find("occluded").text == str(int(annotation["visib_fract"] < 1.0 and not truncated))


def test_ultralytics_accepts_the_yolo_dataset(dataset: Path) -> None:
    check = pytest.importorskip(
        "ultralytics.data.utils", reason="ultralytics is not installed (optional, AGPL)"
    )
    info = check.check_det_dataset(str(dataset / "data.yaml"))
    assert info["nc"] == 3


def test_unknown_format_is_one_line(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(
        capsys,
        "place",
        "--scene",
        "demo_kitchen_0001",
        "--formats",
        "coco,kitti",
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 2 and err.count("\n") == 1 and "unknown format(s) kitti" in err
    assert not (tmp_path / "o").exists()


def test_bop_ground_truth_matches_coco(dataset: Path) -> None:
    coco_json, boxes = coco_boxes(dataset)
    coco = COCO(str(dataset / "coco.json"))
    scene = dataset / "bop" / "train" / "000000"
    gt = json.loads((scene / "scene_gt.json").read_text())
    info = json.loads((scene / "scene_gt_info.json").read_text())
    camera = json.loads((scene / "scene_camera.json").read_text())
    models = json.loads((dataset / "bop" / "models" / "models_info.json").read_text())
    assert sorted(gt, key=int) == [str(image["id"]) for image in coco_json["images"]]
    seen = 0
    for image in coco_json["images"]:
        key, stem = str(image["id"]), f"{image['id']:06d}"
        assert (scene / "rgb" / f"{stem}.png").read_bytes() == (dataset / image["file_name"]).read_bytes()
        assert (scene / "depth" / f"{stem}.png").read_bytes() == (dataset / image["depth_file"]).read_bytes()
        k = np.array(camera[key]["cam_K"]).reshape(3, 3)
        expected = boxes.get(image["id"], [])
        assert len(gt[key]) == len(info[key]) == len(expected)
        for number, (entry, gt_info, annotation) in enumerate(zip(gt[key], info[key], expected, strict=True)):
            assert entry["cam_R_m2c"] == annotation["pose"]["R"]
            np.testing.assert_allclose(
                entry["cam_t_m2c"], np.array(annotation["pose"]["t_m"]) * 1000, atol=1e-5
            )
            visib = read_image(scene / "mask_visib" / f"{stem}_{number:06d}.png") > 0
            amodal = read_image(scene / "mask" / f"{stem}_{number:06d}.png") > 0
            np.testing.assert_array_equal(visib, coco.annToMask(annotation).astype(bool))
            assert not np.any(visib & ~amodal)
            assert gt_info["bbox_visib"] == annotation["bbox"]
            assert gt_info["bbox_obj"] == annotation["amodal_bbox"]
            assert gt_info["px_count_visib"] == visib.sum() == annotation["area"]
            assert gt_info["px_count_all"] >= amodal.sum()
            assert gt_info["visib_fract"] == round(gt_info["px_count_visib"] / gt_info["px_count_all"], 6)
            # the millimetre model, projected with the pose and camera, spans the amodal box
            model = trimesh.load(dataset / "bop" / "models" / f"obj_{entry['obj_id']:06d}.ply", process=False)
            rotation = np.array(entry["cam_R_m2c"]).reshape(3, 3)
            points = model.vertices @ rotation.T + np.array(entry["cam_t_m2c"])
            uv = points[:, :2] / points[:, 2:] * np.diag(k)[:2] + k[:2, 2]
            x, y, w, h = gt_info["bbox_obj"]
            # (pixel centres covered lie inside the projection, within 2 px of its extremes)
            assert np.all(uv.min(axis=0) <= np.array([x, y]) + 1e-3)
            assert np.all(uv.max(axis=0) >= np.array([x + w - 1, y + h - 1]) - 1e-3)
            assert np.all(np.array([x, y]) - uv.min(axis=0) < 2)
            assert np.all(uv.max(axis=0) - np.array([x + w - 1, y + h - 1]) < 2)
            size = np.array([models[str(entry["obj_id"])][f"size_{a}"] for a in "xyz"])
            assert size.max() <= models[str(entry["obj_id"])]["diameter"] <= np.linalg.norm(size) + 1e-6
            seen += 1
    assert seen >= 5


@given(st.lists(st.integers(0, 3), max_size=5), st.lists(st.sampled_from(["can", "mug", "box"]), unique=True))
def test_streamed_coco_json_is_the_indented_json_of_its_content(
    per_image: list[int], categories: list[str]
) -> None:
    images = [{"id": i, "file_name": f"images/{i:06d}.png", "seed": [3, i]} for i in range(len(per_image))]
    annotations = [
        [{"id": 0, "image_id": i, "bbox": [1, 2, 3, 4], "pose": {"R": [0.5] * 9}} for _ in range(n)]
        for i, n in enumerate(per_image)
    ]
    streamed = b"".join(coco_json_chunks(images, annotations, categories, "test"))
    content = json.loads(streamed)
    assert streamed == json_bytes(content)
    assert [a["id"] for a in content["annotations"]] == list(range(1, sum(per_image) + 1))
    assert [c["name"] for c in content["categories"]] == categories
    assert content["images"] == images


@pytest.mark.parametrize("fast", [True, False], ids=["fpng-isal", "opencv"])
@given(
    st.sampled_from([(np.uint8, 3), (np.uint8, 4), (np.uint8, 0), (np.uint16, 0), (np.uint16, 3)]),
    st.integers(1, 40),
    st.integers(1, 40),
    st.integers(0, 2**32 - 1),
)
def test_png_encoding_is_lossless_with_either_encoder(
    fast: bool, kind, height: int, width: int, seed: int
) -> None:
    """encode_png's bytes decode to the very pixels given (RGB/RGBA channel order kept), by OpenCV
    and by Pillow, whether fpng and scene3d's grey writer or OpenCV write them; with the fast
    encoders, 8-bit colour really is fpng's and grey scene3d's."""
    import io

    import cv2
    from PIL import Image

    from scene3d.io import images

    dtype, channels = kind
    shape = (height, width, channels) if channels else (height, width)
    pixels = (
        np.random.default_rng(seed).integers(0, np.iinfo(dtype).max, size=shape, endpoint=True).astype(dtype)
    )
    encoder, deflate = images.fpng, images.isal_zlib
    try:
        images.fpng, images.isal_zlib = (encoder, deflate) if fast else (None, None)
        data = images.encode_png(pixels[:, ::-1])  # a strided view, as callers may pass
    finally:
        images.fpng, images.isal_zlib = encoder, deflate
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if channels:
        decoded = cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB if channels == 3 else cv2.COLOR_BGRA2RGBA)
    assert decoded.dtype == dtype
    assert np.array_equal(decoded, pixels[:, ::-1])
    if dtype == np.uint8 or not channels:  # Pillow reads 16-bit colour as 8-bit
        with Image.open(io.BytesIO(data)) as opened:
            assert np.array_equal(np.asarray(opened).astype(dtype), pixels[:, ::-1])
    if fast and dtype == np.uint8 and channels:
        assert data == encoder.from_ndarray(np.ascontiguousarray(pixels[:, ::-1]))
    if fast and not channels:
        assert data == images.grey_png(np.ascontiguousarray(pixels[:, ::-1]))


@pytest.mark.parametrize(
    "pixels",
    [
        np.zeros((4, 4), np.int32),
        np.array([[-5, 5]], np.int16),
        np.zeros((4, 4), np.float32),
        np.array([[True, False]]),
        np.zeros((0, 5), np.uint16),
        np.zeros(5, np.uint8),
        np.zeros((3, 3, 2), np.uint8),
    ],
    ids=["int32", "int16", "float32", "bool", "empty", "1-D", "2 channels"],
)
def test_png_encoding_refuses_what_it_cannot_write_exactly(pixels: np.ndarray) -> None:
    """Not uint8/uint16, not (H, W) or (H, W, 1/3/4), or no pixel: an error, never a PNG of other
    values (OpenCV would clip or scale them)."""
    from scene3d.io import images

    for encode in (images.encode_png, images.grey_png):
        with pytest.raises(ValueError):
            encode(pixels)


def test_big_endian_16_bit_pixels_are_written_as_they_are() -> None:
    import cv2

    from scene3d.io import images

    pixels = np.arange(0, 65535, 4099, dtype=">u2").reshape(2, 8)
    data = images.encode_png(pixels)
    assert data == images.grey_png(pixels.astype(np.uint16))
    assert np.array_equal(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED), pixels)
