"""Detector experiments: targets and decoding, COCO evaluation, and a train -> evaluate smoke run."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from scene3d.detector import STRIDE, decode, make_targets
from scene3d.experiment import (
    TrainParams,
    evaluate,
    load_coco,
    load_model,
    predict,
    run_evaluation,
    run_training,
)
from scene3d.generate import JobConfig, generate

from tests_support import run_cli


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


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("detection")
    scenes = ("demo_kitchen_0001", "demo_dining_0001", "demo_shelf_0001")
    train = JobConfig(
        scenes=scenes, assets=("soda_can", "mug"), images=12, objects_per_image=4, previews=False
    )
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


def test_the_papers_protocols_make_their_table(datasets: tuple[Path, Path], tmp_path: Path, capsys) -> None:
    train, test = datasets
    config = tmp_path / "experiment.yaml"
    config.write_text(
        f"train_sets: {{3D: {train}}}\ntest: {test}\nreal_train: {test}\nreal_percents: [50]\n"
        f"synthetic_tests: {{3D: {train}}}\niterations: 3\nbatch: 2\n"
    )
    code, printed, _ = run_cli(capsys, "experiment", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 0
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [(r["training"], r["test"], r["images"]) for r in results] == [
        ("3D", "test", 12),
        ("3D", "3D synthetic test", 12),
        ("real 50%", "test", 2),
        ("3D + real 50%", "test", 14),
    ]
    table = (tmp_path / "out" / "table.md").read_text()
    assert (
        table.splitlines()[0] == "| training set | test set | images | can | mug | mAP@0.5 | mAP@[.5:.95] |"
    )
    assert len(table.splitlines()) == 6 and table in printed
    for row in results:
        assert 0.0 <= row["evaluation"]["ap"] <= row["evaluation"]["ap50"] <= 1.0


def test_an_experiment_with_unknown_keys_is_one_line(tmp_path: Path, capsys) -> None:
    config = tmp_path / "experiment.yaml"
    config.write_text("train_sets: {3D: a}\ntest: b\niterationz: 3\n")
    code, _, err = run_cli(capsys, "experiment", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 2 and err.count("\n") == 1 and "unknown key(s) iterationz" in err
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
