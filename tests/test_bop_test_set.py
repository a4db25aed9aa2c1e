"""BOP test splits read as COCO detection test sets: exact boxes, BOP's 10% rule, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from scene3d.detection.data import load_coco, read_detection_set
from scene3d.detection.evaluate import evaluate
from scene3d.errors import InputError
from scene3d.io.bop import IMAGE_ID_STRIDE, is_bop_folder, read_bop_test

from tests_support import run_cli

WIDTH, HEIGHT = 64, 48
K = [50.0, 0.0, 32.0, 0.0, 50.0, 24.0, 0.0, 0.0, 1.0]
POSE = {"cam_R_m2c": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], "cam_t_m2c": [0.0, 0.0, 500.0]}
# per image id: (obj_id, bbox_visib, visib_fract); one object under 10% visible, one invisible
OBJECTS = {
    0: [(1, [5, 5, 20, 10], 0.9), (2, [30, 20, 10, 10], 0.05)],
    1: [(1, [0, 0, 64, 48], 0.5), (2, [10, 10, 15, 15], 0.8), (1, [-1, -1, -1, -1], 0.0)],
}


def write_json(path: Path, value: object) -> None:
    path.write_text(json.dumps(value))


def make_bop(root: Path, objects: dict = OBJECTS) -> Path:
    """A BOP dataset root: test/000001/ with two 64x48 images, and models/ for objects 1 and 2."""
    scene = root / "test" / "000001"
    (scene / "rgb").mkdir(parents=True)
    (root / "models").mkdir()
    for obj_id in (1, 2):
        (root / "models" / f"obj_{obj_id:06d}.ply").write_text("ply\n")
    rng = np.random.default_rng(0)
    gt, info, camera = {}, {}, {}
    for im_id, entries in objects.items():
        image = rng.integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8)
        cv2.imwrite(str(scene / "rgb" / f"{im_id:06d}.png"), image)
        gt[str(im_id)] = [{**POSE, "obj_id": obj_id} for obj_id, _, _ in entries]
        info[str(im_id)] = [
            {"bbox_obj": box, "bbox_visib": box, "px_count_visib": 10, "visib_fract": fract}
            for _, box, fract in entries
        ]
        camera[str(im_id)] = {"cam_K": K, "depth_scale": 1.0}
    write_json(scene / "scene_gt.json", gt)
    write_json(scene / "scene_gt_info.json", info)
    write_json(scene / "scene_camera.json", camera)
    return root


@pytest.fixture
def bop(tmp_path: Path) -> Path:
    return make_bop(tmp_path / "bop")


def test_a_bop_split_reads_as_coco_with_exact_boxes_and_the_ten_percent_rule(bop: Path) -> None:
    dataset = read_bop_test(bop)
    images = dataset["images"]
    assert [i["id"] for i in images] == [1 * IMAGE_ID_STRIDE + 0, 1 * IMAGE_ID_STRIDE + 1]
    assert [i["file_name"] for i in images] == ["test/000001/rgb/000000.png", "test/000001/rgb/000001.png"]
    assert all((i["width"], i["height"], i["scene_id"], i["cam_K"]) == (64, 48, "000001", K) for i in images)
    assert dataset["categories"] == [
        {"id": 1, "name": "obj_000001", "supercategory": "bop"},
        {"id": 2, "name": "obj_000002", "supercategory": "bop"},
    ]
    got = [(a["image_id"] % IMAGE_ID_STRIDE, a["category_id"], a["bbox"], a["iscrowd"], a["ignore"])
           for a in dataset["annotations"]]  # fmt: skip
    assert got == [
        (0, 1, [5, 5, 20, 10], 0, 0),
        (0, 2, [30, 20, 10, 10], 1, 1),  # 5% visible: an ignore region
        (1, 1, [0, 0, 64, 48], 0, 0),
        (1, 2, [10, 10, 15, 15], 0, 0),
        (1, 1, [0, 0, 0, 0], 1, 1),  # an empty visible box: ignored too
    ]
    first = dataset["annotations"][0]
    assert first["area"] == 200.0 and first["visib_fract"] == 0.9 and first["bbox_obj"] == [5, 5, 20, 10]
    assert first["cam_t_m2c"] == [0.0, 0.0, 500.0] and dataset["annotations"][4]["bbox_visib"] == [-1] * 4
    assert len({a["id"] for a in dataset["annotations"]}) == 5


def test_the_split_and_a_scene_folder_read_the_same_with_names_relative_to_them(bop: Path) -> None:
    whole = read_bop_test(bop)
    for folder, prefix in ((bop / "test", "000001/"), (bop / "test" / "000001", "")):
        dataset = read_bop_test(folder)
        assert [i["file_name"] for i in dataset["images"]] == [f"{prefix}rgb/00000{n}.png" for n in (0, 1)]
        assert dataset["annotations"] == whole["annotations"]
        assert all((folder / i["file_name"]).is_file() for i in dataset["images"])
    assert is_bop_folder(bop) and is_bop_folder(bop / "test") and is_bop_folder(bop / "test" / "000001")
    assert not is_bop_folder(bop / "models")


def test_the_targets_file_picks_the_images(bop: Path) -> None:
    targets = [{"scene_id": 1, "im_id": i, "obj_id": 1, "inst_count": 1} for i in (1, 9)]
    write_json(bop / "test_targets_bop19.json", targets)
    assert [i["bop_im_id"] for i in read_bop_test(bop)["images"]] == [1]  # image 9 is not in the split
    assert [i["bop_im_id"] for i in read_bop_test(bop, targets=False)["images"]] == [0, 1]
    write_json(bop / "test_targets_bop19.json", [{"scene_id": 3, "im_id": 0, "obj_id": 1, "inst_count": 1}])
    with pytest.raises(InputError, match="names none of the images"):
        read_bop_test(bop)


def perfect(coco) -> list[dict]:
    return [
        {"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 0.9}
        for a in coco.dataset["annotations"]
        if not a["iscrowd"]
    ]


def test_objects_under_ten_percent_visible_are_neither_required_nor_penalised(bop: Path) -> None:
    coco = load_coco(bop)  # no coco.json: the BOP folder is read directly
    categories = ("obj_000001", "obj_000002")
    detections = perfect(coco)
    assert evaluate(coco, detections, categories).ap50 == 1.0  # the hidden objects missed
    on_hidden = {"image_id": IMAGE_ID_STRIDE, "category_id": 2, "bbox": [30, 20, 10, 10], "score": 0.95}
    result = evaluate(coco, [*detections, on_hidden], categories)
    assert result.ap50 == 1.0 and result.ap == 1.0  # found anyway: no false positive
    false_positive = {**on_hidden, "bbox": [40, 2, 10, 10]}
    assert evaluate(coco, [*detections, false_positive], categories).per_category_ap50["obj_000002"] < 1.0
    # were the hidden object counted, missing it would cost AP: the flag is what spares it
    for annotation in coco.dataset["annotations"]:
        annotation["iscrowd"] = 0
    coco.createIndex()
    assert evaluate(coco, detections, categories).per_category_ap50["obj_000002"] < 1.0


def test_the_detector_reads_a_bop_folder_as_a_test_set(bop: Path) -> None:
    data = read_detection_set(bop, ("obj_000001", "obj_000002"))
    assert [d.rgb.shape for d in data.images] == [(HEIGHT, WIDTH, 3)] * 2
    assert [[(o.label, o.ignore) for o in d.objects] for d in data.images] == [
        [(0, False), (1, True)],
        [(0, False), (1, False), (0, True)],
    ]


def test_a_test_set_without_objects_that_count_is_refused_for_scoring(tmp_path: Path) -> None:
    coco_json = {
        "images": [{"id": 1, "file_name": "a.png", "width": 10, "height": 10}],
        "annotations": [
            {"id": 1, "image_id": 1, "category_id": 1, "bbox": [1, 1, 4, 4], "area": 16, "iscrowd": 1}
        ],
        "categories": [{"id": 1, "name": "can"}, {"id": 2, "name": "mug"}],
    }
    write_json(tmp_path / "coco.json", coco_json)
    coco = load_coco(tmp_path)
    for categories in (("can",), ("mug",)):
        with pytest.raises(InputError, match="has no objects to score"):
            evaluate(coco, [], categories)


def test_import_bop_test_writes_a_coco_folder_with_the_images_unchanged(
    bop: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "coco"
    code, printed, _ = run_cli(capsys, "import", "bop-test", str(bop), "--out", str(out))
    assert code == 0 and "wrote 2 images, 5 objects (2 ignored)" in printed
    written = json.loads((out / "coco.json").read_text())
    source = read_bop_test(bop)
    assert written["annotations"] == source["annotations"]
    for image, original in zip(written["images"], source["images"], strict=True):
        assert image["file_name"] == f"images/{original['file_name']}"
        assert (out / image["file_name"]).read_bytes() == (bop / original["file_name"]).read_bytes()
    assert load_coco(out).getImgIds() == load_coco(bop).getImgIds()
    code, _, err = run_cli(capsys, "import", "bop-test", str(bop), "--out", str(out))
    assert code == 2 and "already exists" in err
    code, _, err = run_cli(capsys, "import", "bop-test", str(bop), "--out", str(bop / "coco"))
    assert code == 2 and err.count("\n") == 1 and "lies inside the input" in err
    assert not (bop / "coco").exists()


def _edit(path: Path, change) -> None:
    value = json.loads(path.read_text())
    change(value)
    write_json(path, value)


SCENE = Path("test/000001")


def _set_all_visib(value: dict) -> None:
    for entries in value.values():
        for entry in entries:
            entry["visib_fract"] = 0.01


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:200])


INFO, GT, CAMERA, RGB = (
    SCENE / n for n in ("scene_gt_info.json", "scene_gt.json", "scene_camera.json", "rgb")
)
BAD = {  # case: (spoil the root, the file the message names, the reason)
    "no scene_gt_info": (lambda r: (r / INFO).unlink(), "bop", "has no scene_gt_info.json"),
    "list lengths": (
        lambda r: _edit(r / GT, lambda v: v["1"].pop()),
        "scene_gt_info.json",
        "image 1 lists 3 objects, but scene_gt.json lists 2",
    ),
    "no model": (
        lambda r: _edit(r / GT, lambda v: v["0"][0].update(obj_id=7)),
        "obj_000007.ply",
        "object 7 is annotated but has no model",
    ),
    "no cam_K": (
        lambda r: _edit(r / CAMERA, lambda v: v["1"].pop("cam_K")),
        "scene_camera.json",
        "image 1 has no cam_K",
    ),
    "box outside": (
        lambda r: _edit(r / INFO, lambda v: v["0"][0].update(bbox_visib=[50, 5, 20, 10])),
        "scene_gt_info.json: image 0 object 0",
        "reaches outside the 64x48 image",
    ),
    "bad json": (lambda r: (r / GT).write_text('{"0": [}'), "scene_gt.json", "not valid JSON"),
    "no rgb": (lambda r: (r / RGB / "000001.png").unlink(), "000001.png", "file not found"),
    "bad rgb": (
        lambda r: (r / RGB / "000001.png").write_bytes(b"\x89PNG not really"),
        "000001.png",
        "not a readable image",
    ),
    "truncated rgb": (lambda r: _truncate(r / RGB / "000001.png"), "000001.png", "not a readable image"),
    "no objects": (lambda r: _edit(r / INFO, _set_all_visib), "bop", "has no objects to score"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_bop_input_gets_one_line_and_nothing_written(
    case: str, bop: Path, tmp_path: Path, capsys
) -> None:
    spoil, where, reason = BAD[case]
    spoil(bop)
    with pytest.raises(InputError) as raised:
        read_bop_test(bop)
    assert where in raised.value.where and reason in raised.value.reason
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "import", "bop-test", str(bop), "--out", str(out))
    assert code == 2 and err.count("\n") == 1 and reason in err
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_a_folder_that_is_neither_coco_nor_bop_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"has no coco\.json"):
        load_coco(tmp_path)
    with pytest.raises(InputError, match=r"has no scene_gt_info\.json"):
        read_bop_test(tmp_path)


def test_lmo_dev_reads_as_a_coco_test_set_exactly(realdata: Path) -> None:
    root = realdata / "bop" / "lmo_dev"
    dataset = read_bop_test(root)
    assert len(dataset["images"]) == 100
    assert dataset["categories"] == [
        {"id": i, "name": f"obj_{i:06d}", "supercategory": "bop"} for i in (1, 5, 6, 8, 9, 10, 11, 12)
    ]
    info = json.loads((root / "test" / "000002" / "scene_gt_info.json").read_text())
    by_image: dict[int, list[dict]] = {}
    for annotation in dataset["annotations"]:
        by_image.setdefault(annotation["image_id"], []).append(annotation)
    assert sum(len(info[str(i["bop_im_id"])]) for i in dataset["images"]) == len(dataset["annotations"])
    for image in dataset["images"]:
        assert image["id"] == 2 * IMAGE_ID_STRIDE + image["bop_im_id"] and image["scene_id"] == "000002"
        assert image["file_name"] == f"test/000002/rgb/{image['bop_im_id']:06d}.png"
        with Image.open(root / image["file_name"]) as opened:
            assert opened.size == (image["width"], image["height"]) == (640, 480)
        truth = info[str(image["bop_im_id"])]
        got = by_image.get(image["id"], [])
        assert [a["gt_index"] for a in got] == list(range(len(truth)))
        for annotation, gt in zip(got, truth, strict=True):
            assert annotation["bbox_visib"] == gt["bbox_visib"]
            empty = min(gt["bbox_visib"][2:]) <= 0
            assert annotation["bbox"] == ([0, 0, 0, 0] if empty else gt["bbox_visib"])
            assert annotation["iscrowd"] == annotation["ignore"] == int(gt["visib_fract"] < 0.1 or empty)
    coco = load_coco(root)
    names = tuple(c["name"] for c in dataset["categories"])
    result = evaluate(coco, perfect(coco), names)
    assert result.ap50 == 1.0 and set(result.per_category_ap50) == set(names)


def test_lmo_dev_imports_as_a_coco_folder(realdata: Path, tmp_path: Path, capsys) -> None:
    root = realdata / "bop" / "lmo_dev"
    out = tmp_path / "lmo_coco"
    code, printed, _ = run_cli(capsys, "import", "bop-test", str(root / "test"), "--out", str(out))
    ignored = sum(a["iscrowd"] for a in read_bop_test(root)["annotations"])
    assert code == 0 and printed.startswith(f"wrote 100 images, 778 objects ({ignored} ignored)")
    written = json.loads((out / "coco.json").read_text())
    for image in written["images"]:
        relative = image["file_name"].removeprefix("images/")
        assert (out / image["file_name"]).read_bytes() == (root / "test" / relative).read_bytes()


def test_scene3d_evaluate_scores_a_model_on_a_bop_folder(bop: Path, tmp_path: Path, capsys) -> None:
    from scene3d.detection.params import AugmentParams, TrainParams
    from scene3d.detection.train import run_training

    assert run_cli(capsys, "import", "bop-test", str(bop), "--out", str(tmp_path / "coco"))[0] == 0
    params = TrainParams(iterations=2, batch=2, augment=AugmentParams(input_size=(64, 48)))
    run_training([tmp_path / "coco"], tmp_path / "run", params)
    model = str(tmp_path / "run" / "model.pt")
    code, printed, err = run_cli(capsys, "evaluate", "--model", model, "--test", str(bop / "test"))
    assert code == 0 and "mAP@0.5" in printed and "obj_000001" in printed and "obj_000002" in printed, err
    _edit(bop / INFO, _set_all_visib)
    code, _, err = run_cli(capsys, "evaluate", "--model", model, "--test", str(bop))
    assert code == 2 and err.count("\n") == 1 and "has no objects to score" in err
