"""The RSS 2017 paper's experiment protocols over COCO folders, and their table.

An experiment (a YAML file, see ``read_experiment``) names synthetic training sets, a test
set, and optionally a real training set and synthetic test sets. It runs, with the same
training budget and seed for every model:

- synthetic -> test: each synthetic set alone;
- synthetic + X% real -> test, for each X of ``real_percents``, and real X% alone;
- synthetic -> synthetic: each model trained on a synthetic set, on that set's own held-out
  synthetic test (the over-fitting check), where one is given.

Every row of the table gives AP at IoU 0.5 per category, their mean (mAP@0.5) and mAP@[.5:.95].
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

from scene3d.errors import InputError
from scene3d.experiment import (
    DetectionSet,
    Evaluation,
    TrainParams,
    concatenate,
    dataset_categories,
    evaluate,
    load_coco,
    load_model,
    predict,
    read_detection_set,
    subset,
    train_and_save,
)
from scene3d.io.files import json_bytes, read_settings, write_bytes_atomic


@dataclass(frozen=True)
class Experiment:
    """One experiment; paths are COCO dataset folders.

    Attributes:
        train_sets: synthetic training sets by name (e.g. "3D", "SP-BL-SS").
        test: the test set (real images in the paper; any COCO folder).
        real_train: real training images for the "+ X% real" rows, if any.
        real_percents: the X of those rows.
        synthetic_tests: per training-set name, its own held-out synthetic test set.
        iterations, batch, lr, seed: the training budget, the same for every model.
    """

    train_sets: dict[str, Path]
    test: Path
    real_train: Path | None = None
    real_percents: tuple[float, ...] = (1.0, 10.0, 50.0, 100.0)
    synthetic_tests: dict[str, Path] = field(default_factory=dict)
    iterations: int = 2000
    batch: int = 8
    lr: float = 2e-3
    seed: int = 0


def read_experiment(path: Path) -> Experiment:
    """An Experiment from YAML (keys as the fields; relative paths from the file's folder)."""
    values = read_settings(path, {f.name for f in dataclasses.fields(Experiment)}, "experiment settings")
    for key in ("train_sets", "test"):
        if key not in values:
            raise InputError(path, f"{key}: missing")
    root = Path(path).parent

    def folder(value: object, key: str) -> Path:
        if not isinstance(value, str):
            raise InputError(path, f"{key}: expected a folder path, got {value!r}")
        return root / value

    for key in ("train_sets", "synthetic_tests"):
        if not isinstance(values.get(key, {}), dict):
            raise InputError(path, f"{key}: expected a mapping of name -> folder")
    try:
        return Experiment(
            train_sets={str(k): folder(v, f"train_sets.{k}") for k, v in values["train_sets"].items()},
            test=folder(values["test"], "test"),
            real_train=None
            if values.get("real_train") is None
            else folder(values["real_train"], "real_train"),
            real_percents=tuple(float(x) for x in values.get("real_percents", (1, 10, 50, 100))),
            synthetic_tests={
                str(k): folder(v, f"synthetic_tests.{k}")
                for k, v in values.get("synthetic_tests", {}).items()
            },
            iterations=int(values.get("iterations", 2000)),
            batch=int(values.get("batch", 8)),
            lr=float(values.get("lr", 2e-3)),
            seed=int(values.get("seed", 0)),
        )
    except (TypeError, ValueError) as error:
        raise InputError(path, f"a value has the wrong type ({error})") from None


@dataclass(frozen=True)
class Row:
    """One trained model on one test set."""

    training: str
    test: str
    images: int
    evaluation: Evaluation


def _run(
    name: str,
    data: DetectionSet,
    tests: list[tuple[str, Path]],
    params: TrainParams,
    out: Path,
    progress: bool,
) -> list[Row]:
    folder = out / name.replace("/", "_").replace(" ", "_")
    train_and_save(data, folder, params, [name], progress)
    model = load_model(folder / "model.pt")
    rows = []
    for test_name, test_folder in tests:
        evaluation = evaluate(load_coco(test_folder), predict(model, test_folder), model.categories)
        rows.append(Row(name, test_name, len(data.images), evaluation))
    return rows


def run_experiment(experiment: Experiment, out: Path, progress: bool = False) -> list[Row]:
    """Run every protocol of ``experiment`` (see the module docstring); write ``out/results.json``,
    ``out/table.md`` and each model's folder."""
    folders = [*experiment.train_sets.values(), experiment.test]
    if experiment.real_train is not None:
        folders.append(experiment.real_train)
    categories = dataset_categories(folders)
    params = TrainParams(experiment.iterations, experiment.batch, experiment.lr, experiment.seed)
    synthetic = {name: read_detection_set(f, categories) for name, f in experiment.train_sets.items()}
    real = None if experiment.real_train is None else read_detection_set(experiment.real_train, categories)
    rows: list[Row] = []
    for name, data in synthetic.items():
        tests = [("test", experiment.test)]
        if name in experiment.synthetic_tests:
            tests.append((f"{name} synthetic test", experiment.synthetic_tests[name]))
        rows += _run(name, data, tests, params, out, progress)
    if real is not None:
        for percent in experiment.real_percents:
            part = subset(real, percent, experiment.seed)
            rows += _run(f"real {percent:g}%", part, [("test", experiment.test)], params, out, progress)
            for name, data in synthetic.items():
                label = f"{name} + real {percent:g}%"
                rows += _run(
                    label, concatenate([data, part]), [("test", experiment.test)], params, out, progress
                )
    write_bytes_atomic(out / "results.json", json_bytes([{**asdict(r)} for r in rows]))
    write_bytes_atomic(out / "table.md", table_markdown(rows).encode())
    return rows


def table_markdown(rows: list[Row]) -> str:
    """The paper-style table: one row per (training set, test set), AP@0.5 per category, mAPs."""
    names = sorted({n for r in rows for n in r.evaluation.per_category_ap50})
    header = "| training set | test set | images | " + " | ".join(names) + " | mAP@0.5 | mAP@[.5:.95] |"
    lines = [header, "|" + "---|" * (len(names) + 5)]
    for r in rows:
        per = " | ".join(f"{100 * r.evaluation.per_category_ap50.get(n, -1):.1f}" for n in names)
        lines.append(
            f"| {r.training} | {r.test} | {r.images} | {per} | {100 * r.evaluation.ap50:.1f} | "
            f"{100 * r.evaluation.ap:.1f} |"
        )
    return "\n".join(lines) + "\n"
