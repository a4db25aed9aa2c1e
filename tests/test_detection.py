"""Detector experiments: targets and decoding, augmentation, COCO evaluation and its bootstrap,
train -> evaluate smoke runs, and the paper's protocols."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from scene3d.detection.centernet import STRIDE, decode, focal_loss, make_targets
from scene3d.detection.data import LabelledObject, draw_transform, load_coco, transform_objects
from scene3d.detection.evaluate import (
    average_precision,
    evaluate,
    image_evals,
    paired_bootstrap,
    predict,
    run_evaluation,
    split_images,
)
from scene3d.detection.params import AugmentParams, TrainParams
from scene3d.detection.train import fingerprint, load_model, run_training
from scene3d.jobs.generate import JobConfig, generate
from scene3d.masks import tight_box

from tests_support import run_cli

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)


def test_decoding_perfect_outputs_gives_back_the_boxes() -> None:
    boxes = np.array([[10.0, 20.0, 40.0, 60.0], [150.0, 100.0, 30.0, 22.0], [200.0, 30.0, 64.0, 80.0]])
    labels = np.array([0, 2, 1])
    targets = make_targets(boxes, labels, 3, (240, 320))
    assert targets.heatmap.shape == (3, 60, 80) and targets.valid.sum() == 3
    for (x, y, w, h), label, index in zip(boxes, labels, targets.indices, strict=False):
        row, col = divmod(int(index), 80)
        assert targets.heatmap[label, row, col] == 1.0
        assert (col, row) == (int((x + w / 2) // STRIDE), int((y + h / 2) // STRIDE))
    heat = torch.full((1, 3, 60, 80), -20.0)
    heat[0][torch.from_numpy(targets.heatmap) == 1.0] = 20.0
    size, offset = torch.zeros(1, 2, 60, 80), torch.zeros(1, 2, 60, 80)
    for k in range(3):
        row, col = divmod(int(targets.indices[k]), 80)
        size[0, :, row, col] = torch.from_numpy(targets.size[k])
        offset[0, :, row, col] = torch.from_numpy(targets.offset[k])
    found, scores, found_labels = decode((heat, size, offset), top_k=3)[0]
    order = np.argsort(found[:, 0])
    np.testing.assert_allclose(found[order], boxes[np.argsort(boxes[:, 0])], atol=1e-4)
    assert sorted(found_labels.tolist()) == [0, 1, 2] and np.all(scores > 0.99)


def ground_truth(tmp_path: Path) -> COCO:
    images = [{"id": i, "file_name": f"{i}.png", "width": 100, "height": 100} for i in range(4)]
    rng = np.random.default_rng(0)
    annotations = []
    for i in range(4):
        for c in (1, 2):
            x, y = rng.integers(0, 60, size=2)
            box = [int(x), int(y), 30, 25]
            annotations.append(
                {
                    "id": len(annotations) + 1,
                    "image_id": i,
                    "category_id": c,
                    "bbox": box,
                    "area": 750,
                    "iscrowd": 0,
                }
            )
    spec = {
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": "can"}, {"id": 2, "name": "mug"}],
    }
    (tmp_path / "coco.json").write_text(json.dumps(spec))
    return load_coco(tmp_path)


def test_evaluation_is_pycocotools_exactly(tmp_path: Path) -> None:
    coco = ground_truth(tmp_path)
    rng = np.random.default_rng(1)
    detections = []
    for annotation in coco.loadAnns(coco.getAnnIds()):
        x, y, w, h = annotation["bbox"]
        shift = rng.normal(0, 3, 2)
        detections.append(
            {"image_id": annotation["image_id"], "category_id": annotation["category_id"],
             "bbox": [x + shift[0], y + shift[1], w, h], "score": float(rng.random())}
        )  # fmt: skip
        stray = [float(rng.integers(0, 70)), float(rng.integers(0, 70)), 20, 20]
        detections.append(
            {"image_id": annotation["image_id"], "category_id": annotation["category_id"],
             "bbox": stray, "score": float(rng.random())}
        )  # fmt: skip
    ours = evaluate(coco, detections, ("can", "mug", "bowl"))

    def reference(category_ids: list[int]) -> tuple[float, float]:
        with contextlib.redirect_stdout(io.StringIO()):
            evaluator = COCOeval(coco, coco.loadRes(detections), "bbox")
            evaluator.params.catIds = category_ids
            evaluator.evaluate()
            evaluator.accumulate()
            evaluator.summarize()
        return float(evaluator.stats[1]), float(evaluator.stats[0])

    assert (ours.ap50, ours.ap) == reference([1, 2])
    assert (ours.per_category_ap50["can"], ours.per_category_ap["can"]) == reference([1])
    assert (ours.per_category_ap50["mug"], ours.per_category_ap["mug"]) == reference([2])
    assert "bowl" not in ours.per_category_ap50  # the test set has no bowls
    assert 0.0 < ours.ap < ours.ap50 < 1.0


def test_per_category_ap_follows_the_category_ids_not_the_names(tmp_path: Path) -> None:
    # a user's COCO set whose ids are not in name order: 1 is zebra, 2 is apple
    images = [{"id": i, "file_name": f"{i}.png", "width": 100, "height": 100} for i in range(3)]
    annotations = [
        {"id": 2 * i + c, "image_id": i, "category_id": c, "bbox": [10 + 40 * (c - 1), 10, 30, 30],
         "area": 900, "iscrowd": 0}
        for i in range(3)
        for c in (1, 2)
    ]  # fmt: skip
    spec = {"images": images, "annotations": annotations,
            "categories": [{"id": 1, "name": "zebra"}, {"id": 2, "name": "apple"}]}  # fmt: skip
    (tmp_path / "coco.json").write_text(json.dumps(spec))
    coco = load_coco(tmp_path)
    zebras_only = [
        {"image_id": a["image_id"], "category_id": 1, "bbox": a["bbox"], "score": 0.9}
        for a in annotations
        if a["category_id"] == 1
    ]
    ours = evaluate(coco, zebras_only, ("apple", "zebra"))
    assert ours.per_category_ap50 == {"zebra": 1.0, "apple": 0.0}
    assert ours.per_category_ap["zebra"] == 1.0


def scored_ground_truth(tmp_path: Path) -> tuple[COCO, list[dict]]:
    """A test set of 12 images in two rooms with crowd and ignore annotations, and noisy detections."""
    rng = np.random.default_rng(4)
    images = [
        {"id": i, "file_name": f"{i}.png", "width": 200, "height": 150, "scene_id": f"room{i % 2}_{i:02d}"}
        for i in range(12)
    ]
    annotations, detections = [], []
    for image in images:
        for c in (1, 2, 3):
            for _ in range(int(rng.integers(0, 4))):
                x, y = rng.uniform(0, 150), rng.uniform(0, 100)
                box = [float(x), float(y), float(rng.uniform(10, 50)), float(rng.uniform(10, 50))]
                crowd = int(rng.random() < 0.15)
                annotations.append(
                    {"id": len(annotations) + 1, "image_id": image["id"], "category_id": c, "bbox": box,
                     "area": box[2] * box[3], "iscrowd": crowd, "ignore": bool(crowd)}
                )  # fmt: skip
                if rng.random() < 0.8:
                    shifted = [box[0] + rng.normal(0, 4), box[1] + rng.normal(0, 4), box[2], box[3]]
                    detections.append({"image_id": image["id"], "category_id": c, "bbox": shifted,
                                       "score": round(float(rng.random()), 3)})  # fmt: skip
            for _ in range(int(rng.integers(0, 3))):
                stray = [float(rng.uniform(0, 150)), float(rng.uniform(0, 100)), 20.0, 20.0]
                detections.append({"image_id": image["id"], "category_id": c, "bbox": stray,
                                   "score": round(float(rng.random()), 3)})  # fmt: skip
    categories = [{"id": 3, "name": "bowl"}, {"id": 1, "name": "can"}, {"id": 2, "name": "mug"}]
    spec = {"images": images, "annotations": annotations, "categories": categories}
    (tmp_path / "coco.json").write_text(json.dumps(spec))
    return load_coco(tmp_path), detections


def cocoeval_stats(
    coco: COCO, detections: list[dict], image_ids: list[int] | None = None
) -> tuple[float, float]:
    with contextlib.redirect_stdout(io.StringIO()):
        evaluator = COCOeval(coco, coco.loadRes([dict(d) for d in detections]), "bbox")
        if image_ids is not None:
            evaluator.params.imgIds = image_ids
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    return float(evaluator.stats[1]), float(evaluator.stats[0])


def test_accumulated_matches_are_cocoeval_exactly_on_the_set_and_on_a_split(tmp_path: Path) -> None:
    coco, detections = scored_ground_truth(tmp_path)
    evals = image_evals(coco, detections, ("can", "mug", "bowl"))
    assert evals.categories == ("can", "mug", "bowl")  # in the order of their ids
    whole = average_precision(evals)
    assert (whole.ap50, whole.ap) == cocoeval_stats(coco, detections)
    room0 = split_images(evals, ("room0_*",), "split")
    assert room0 == [0, 2, 4, 6, 8, 10]
    part = average_precision(evals, room0)
    assert (part.ap50, part.ap) == cocoeval_stats(coco, detections, room0)
    assert part.ap50 != whole.ap50
    assert average_precision(evals, ap50_only=True).ap50 == whole.ap50
    assert 0.1 < whole.ap < whole.ap50 < 0.95


def test_the_paired_bootstrap_finds_a_real_difference_and_none_between_equals(tmp_path: Path) -> None:
    coco, detections = scored_ground_truth(tmp_path)
    noisy = image_evals(coco, detections, ("can", "mug", "bowl"))
    perfect = [
        {"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 0.9}
        for a in coco.loadAnns(coco.getAnnIds())
    ]
    exact = image_evals(coco, perfect, ("can", "mug", "bowl"))
    better = paired_bootstrap("exact", [exact, exact], "noisy", [noisy, noisy], 200, 0)
    assert better.verdict == "exact better" and 0 < better.low <= better.observed <= better.high
    assert better.observed == pytest.approx(average_precision(exact).ap50 - average_precision(noisy).ap50)
    same = paired_bootstrap("a", [noisy], "b", [noisy], 200, 0)
    assert (same.observed, same.low, same.high, same.verdict) == (0.0, 0.0, 0.0, "not established")
    worse = paired_bootstrap("noisy", [noisy], "exact", [exact], 200, 0)
    assert worse.verdict == "exact better" and worse.high < 0


def test_ignore_regions_are_left_out_of_the_heatmap_loss() -> None:
    boxes, labels = np.array([[8.0, 8.0, 16.0, 16.0]]), np.array([0])
    ignore, ignore_labels = np.array([[36.0, 36.0, 20.0, 20.0]]), np.array([1])
    targets = make_targets(boxes, labels, 2, (64, 64), ignore, ignore_labels)
    assert targets.ignore[1, 9:14, 9:14].all() and not targets.ignore[0].any()
    assert targets.ignore[1][targets.heatmap[1] > 0].sum() == 0
    logits = torch.full((1, 2, 16, 16), -6.0)
    logits[0, 0, 4, 4] = 6.0
    found_there = logits.clone()
    found_there[0, 1, 9:14, 9:14] = 6.0  # a confident detection inside the ignore region costs nothing
    heat, mask = torch.from_numpy(targets.heatmap[None]), torch.from_numpy(targets.ignore[None])
    assert focal_loss(found_there, heat, mask) == focal_loss(logits, heat, mask)
    assert focal_loss(found_there, heat) > focal_loss(logits, heat)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.integers(40, 160), st.integers(40, 160), st.integers(0, 2**31 - 1),
    st.tuples(st.integers(16, 96), st.integers(16, 96)), st.floats(0.3, 2.0),
)  # fmt: skip
def test_augmentation_keeps_every_box_the_tight_box_of_its_warped_pixels(
    height: int, width: int, seed: int, input_size: tuple[int, int], top_scale: float
) -> None:
    rng = np.random.default_rng(seed)
    instances = np.zeros((height, width), np.uint8)
    for k in range(1, int(rng.integers(1, 6)) + 1):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        axes = (int(rng.integers(2, 30)), int(rng.integers(2, 30)))
        cv2.ellipse(instances, centre, axes, float(rng.uniform(0, 180)), 0, 360, k, -1)
    objects = []
    for k in np.unique(instances[instances > 0]):
        mask = instances == k
        rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
        objects.append(LabelledObject(int(k) % 3, np.array(tight_box(mask), float), rle, bool(k == 4)))
    params = AugmentParams(input_size=input_size, scale=(0.3, top_scale), min_kept=0.5)
    transform = draw_transform((height, width), tuple(objects), rng, params)
    boxes, labels, ignore_boxes, ignore_labels = transform_objects(tuple(objects), transform, params.min_kept)
    warped = transform.warp(instances, nearest=True)
    expected_boxes, expected_ignored = [], []
    for item, k in zip(objects, np.unique(instances[instances > 0]), strict=True):
        seen = warped == k
        if not seen.any():
            continue
        kept = seen.sum() / (transform.scale**2 * (instances == k).sum())
        target = expected_ignored if item.ignore or kept < params.min_kept else expected_boxes
        target.append((tight_box(seen), item.label))
    assert [
        (tuple(int(v) for v in b), int(lab)) for b, lab in zip(boxes, labels, strict=True)
    ] == expected_boxes
    assert [
        (tuple(int(v) for v in b), int(lab)) for b, lab in zip(ignore_boxes, ignore_labels, strict=True)
    ] == expected_ignored
    for x, y, w, h in boxes:  # every box lies inside the crop
        assert x >= 0 and y >= 0 and x + w <= input_size[0] and y + h <= input_size[1]


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("detection")
    scenes = ("demo_kitchen_0001", "demo_dining_0001", "demo_shelf_0001")
    train = JobConfig(scenes=scenes, assets=("soda_can", "mug"), images=12, per_image=4, previews=False)
    test = JobConfig(
        scenes=("demo_office_0001",), assets=("soda_can", "mug"), images=4, seed=9, previews=False
    )
    generate(train, root / "train")
    generate(test, root / "test")
    return root / "train", root / "test"


def test_train_then_evaluate_smoke(datasets: tuple[Path, Path], tmp_path: Path, capsys) -> None:
    train, test = datasets
    log = run_training([train], tmp_path / "run", TrainParams(iterations=30, batch=4, seed=3))
    assert log["categories"] == ["can", "mug"] and log["images"] == 12
    assert log["loss_last_10"] < 0.8 * log["loss_first_10"], "the loss must fall"
    evaluation = run_evaluation(tmp_path / "run" / "model.pt", test, tmp_path)
    assert 0.0 <= evaluation.ap <= evaluation.ap50 <= 1.0
    assert set(evaluation.per_category_ap50) == {"can", "mug"}
    assert json.loads((tmp_path / "metrics.json").read_text())["ap50"] == evaluation.ap50
    # the checkpoint holds the model: its detections are those written
    model = load_model(tmp_path / "run" / "model.pt")
    assert predict(model, test) == json.loads((tmp_path / "detections.json").read_text())
    code, out, _ = run_cli(
        capsys, "evaluate", "--model", str(tmp_path / "run" / "model.pt"), "--test", str(test)
    )
    assert code == 0 and f"mAP@0.5 {evaluation.ap50:.3f}" in out


def test_same_seed_same_model(datasets: tuple[Path, Path], tmp_path: Path) -> None:
    train, _ = datasets
    first = run_training([train], tmp_path / "a", TrainParams(iterations=3, batch=2, seed=5))
    second = run_training([train], tmp_path / "b", TrainParams(iterations=3, batch=2, seed=5))
    assert first["losses"] == second["losses"]


def test_bad_inputs_get_one_line(capsys, tmp_path: Path) -> None:
    code, _, err = run_cli(capsys, "train", "--train", str(tmp_path), "--out", str(tmp_path / "run"))
    assert code == 2 and err.count("\n") == 1 and "has no coco.json" in err
    (tmp_path / "model.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "coco.json").write_text("{}")
    code, _, err = run_cli(capsys, "evaluate", "--model", str(tmp_path / "model.pt"), "--test", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "is not a scene3d detector checkpoint" in err


def test_the_papers_protocols_make_their_table_over_seeds_splits_and_the_difference(
    datasets: tuple[Path, Path], tmp_path: Path, capsys
) -> None:
    train, test = datasets
    config = tmp_path / "experiment.yaml"
    config.write_text(
        f"train_sets: {{3D: {train}, other: {train}}}\ntests: {{test: {test}}}\n"
        "splits: {office: ['demo_office_*'], none: ['nothing_*']}\n"
        f"real_train: {test}\nreal_percents: [50]\nreal_with: [3D]\nsynthetic_tests: {{3D: {train}}}\n"
        "seeds: [0, 1]\ntraining: {iterations: 3, batch: 2, augment: {input_size: [64, 48]}}\n"
        "difference: [3D, other]\nbootstrap_resamples: 20\n"
    )
    out = tmp_path / "out"
    code, printed, _ = run_cli(capsys, "experiment", "--config", str(config), "--out", str(out))
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    rows = [(r["training"], r["seed"], r["test"], r["images"]) for r in results]
    for seed in (0, 1):
        assert ("3D", seed, "test", 12) in rows and ("3D", seed, "test / office", 12) in rows
        assert ("3D", seed, "3D synthetic test", 12) in rows and ("other", seed, "test", 12) in rows
        assert ("real 50%", seed, "test", 2) in rows and ("3D + real 50%", seed, "test", 14) in rows
    assert ("other + real 50%", 0, "test", 14) not in rows  # only real_with gets the combined rows
    assert ("other", 0, "other synthetic test", 12) not in rows
    by_key = {(r["training"], r["seed"], r["test"]): r["evaluation"] for r in results}
    # the office split is every test image here; the split matching nothing has no ground truth
    assert by_key[("3D", 0, "test / office")] == by_key[("3D", 0, "test")]
    assert by_key[("3D", 0, "test / none")]["ap50"] == -1.0
    table = (out / "table.md").read_text()
    assert table.splitlines()[0] == (
        "| training set | test set | images | seeds | can | mug | mAP@0.5 | mAP@0.5 per seed | mAP@[.5:.95] |"
    )
    assert "| 3D | test | 12 | 2 |" in table and table in printed
    difference = json.loads((out / "difference.json").read_text())
    assert difference["a"] == "3D" and difference["resamples"] == 20 and len(difference["per_seed"]) == 2
    assert difference["low"] <= difference["high"]
    assert "paired bootstrap" in table and difference["verdict"] in table
    for row in results:
        assert row["evaluation"]["ap"] <= row["evaluation"]["ap50"] <= 1.0
    # resuming reuses every model trained with the same settings on the same data
    model = out / "models" / "3D" / "seed_1" / "model.pt"
    before = model.stat().st_mtime_ns
    code, _, _ = run_cli(capsys, "experiment", "--config", str(config), "--out", str(out), "--resume")
    assert code == 0 and model.stat().st_mtime_ns == before
    assert json.loads((out / "results.json").read_text()) == results


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("train_sets: {3D: a}\ntests: {t: b}\niterationz: 3\n", "unknown key(s) iterationz"),
        (
            "train_sets: {3D: a}\ntests: {t: b}\ntraining: {iterationz: 3}\n",
            "unknown key(s) training.iterationz",
        ),
        ("train_sets: {3D: a}\ntests: {t: b}\nseeds: [0, zero]\n", "seeds[1]: expected an integer"),
        ("train_sets: {3D: a}\n", "tests: missing"),
        ("train_sets: {3D: a}\ntests: {t: b}\ndifference: [3D, 2D]\n", "difference: 2D is not among"),
        ("train_sets: {3D: a}\ntests: {t: b}\ntraining: {augment: {input_size: [64]}}\n", "input_size"),
    ],
)
def test_a_bad_experiment_is_one_line(tmp_path: Path, capsys, text: str, message: str) -> None:
    config = tmp_path / "experiment.yaml"
    config.write_text(text)
    code, _, err = run_cli(capsys, "experiment", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("model", ["fasterrcnn_mobilenet_v3_large_320_fpn", "ssdlite320_mobilenet_v3_large"])
def test_torchvision_detectors_train_and_evaluate(
    datasets: tuple[Path, Path], tmp_path: Path, model: str
) -> None:
    if importlib.util.find_spec("torchvision") is None:
        pytest.skip("torchvision is not installed (the train extra)")
    train, test = datasets
    params = TrainParams(iterations=2, batch=2, seed=1, model=model, lr=1e-3)
    log = run_training([train], tmp_path / "run", params)
    assert log["params"]["model"] == model and len(log["losses"]) == 2 and all(np.isfinite(log["losses"]))
    evaluation = run_evaluation(tmp_path / "run" / "model.pt", test)
    assert 0.0 <= evaluation.ap <= evaluation.ap50 <= 1.0
    # a weights file starts a new model where names and shapes fit
    start = TrainParams(iterations=1, batch=2, seed=1, model=model, init_weights=str(tmp_path / "weights.pt"))
    torch.save(torch.load(tmp_path / "run" / "model.pt", weights_only=True)["state"], tmp_path / "weights.pt")
    assert len(run_training([train], tmp_path / "again", start)["losses"]) == 1


def test_a_training_set_whose_pixels_change_under_the_same_boxes_is_trained_again(tmp_path: Path) -> None:
    """The fingerprint a trained model is reused by holds the images' bytes, not only the boxes."""
    (tmp_path / "images").mkdir()
    image = np.full((8, 8, 3), 100, np.uint8)
    cv2.imwrite(str(tmp_path / "images" / "000000.png"), image)
    coco = {"images": [{"id": 0, "file_name": "images/000000.png", "width": 8, "height": 8}],
            "annotations": [], "categories": [{"id": 1, "name": "can"}]}  # fmt: skip
    (tmp_path / "coco.json").write_text(json.dumps(coco))
    params = TrainParams(iterations=1)
    before = fingerprint(params, ["set"], [tmp_path])
    assert fingerprint(params, ["set"], [tmp_path]) == before
    image[2, 3] = 101  # one pixel brighter: a shadow changed, the boxes did not
    cv2.imwrite(str(tmp_path / "images" / "000000.png"), image)
    assert fingerprint(params, ["set"], [tmp_path]) != before
