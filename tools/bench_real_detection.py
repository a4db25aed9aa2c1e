"""Do detectors trained on scene3d's 3D composites find REAL objects better than the 2D method's?

    .venv/bin/python tools/bench_real_detection.py --real-test ../shared/realdata/bop/lmo_dev
        [--realdata ../shared/realdata] [--out out/bench_real] [--quick | --full]

The test set is any BOP dataset folder laid out as Linemod-Occluded's (``test/<scene>/rgb``,
``scene_gt*.json``, ``scene_camera.json`` and ``models/`` with ``models_info.json``): its real
photographs, scored on their visible boxes by BOP's 2D detection rule (objects under 10%
visible neither required nor penalised), per class and overall.

Training data never comes from the test's place: the BOP models (millimetre PLY meshes with
vertex colours) are imported into a library of the run's own; the backgrounds are every real
RGB-D frame of tables, desks and rooms under ``--realdata`` (scenes/ and backgrounds/, see
tools/real_backgrounds.py) that has a support surface, plus the four built-in rooms. Every
method gets the same backgrounds, objects, image count, objects per image and seeds:

- 3D: scene3d's default compositor;
- SP-BL-SF: the strongest 2D variant (support-surface pixels, Poisson blending, depth scale with
  the focal lengths corrected), pasting one of 72 rendered views per object;
- ``--full`` adds RP-SI-RS (random position and scale, plain paste: objects rendered and
  pasted on photographs), one ablation row per part of the 3D compositor (scene occlusion off,
  contact shadows off, colour matching off, sensor blur and noise off) and one row per option
  the 3D compositor offers beyond its defaults: occlusion on request (every object 30-100%
  visible) and distractors (three of the YCB groceries of ``--realdata``'s meshes/ per image,
  unannotated). ``--methods NAME ...`` runs only those rows (and 3D, which every row is
  compared with), with ``--seeds`` for 3D.

Every model is the same detector with the same budget: CenterNet on an ImageNet-pretrained
EfficientNet-Lite0 (scene3d.detection.lite0), at half the images' resolution, trained with
strong photometric and geometric augmentation. ``OUT/report.md`` holds the table (per class
AP50, mAP@0.5 per seed, mAP@[.5:.95]), the paired bootstrap interval of AP50(3D) - AP50(each
other method) over the test images, and where the time went. Renders, imports, training sets
and models are cached under OUT and reused while their settings and scene3d's source are
unchanged. ``--quick`` runs the whole chain on a few test images with tiny sets (CI).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from bench_detection import CODE, Clock, cached
from real_backgrounds import import_real_backgrounds

from scene3d.cli import main as scene3d
from scene3d.detection.experiment import Experiment, run_experiment
from scene3d.detection.params import AugmentParams, TrainParams
from scene3d.errors import InputError
from scene3d.io.bop import read_bop_test
from scene3d.jobs.generate import Execution, generate, make_config
from scene3d.store.atomic import write_bytes_atomic
from scene3d.synth.demo_rooms import DINING_ID, KITCHEN_ID, OFFICE_ID, SHELF_ID

BUILT_IN_ROOMS = (KITCHEN_ID, DINING_ID, OFFICE_ID, SHELF_ID)
REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
"""The shared real data beside the repository."""

YCB_DISTRACTORS = {
    "ycb_cracker_box": "ycb_household/003_cracker_box/model.gltf",
    "ycb_sugar_box": "ycb_household/004_sugar_box/model.gltf",
    "ycb_tomato_soup_can": "ycb_household/005_tomato_soup_can/model.gltf",
    "ycb_mustard_bottle": "ycb_household/006_mustard_bottle/model.gltf",
    "ycb_gelatin_box": "ycb_household/009_gelatin_box/model.gltf",
    "ycb_potted_meat_can": "ycb_household/010_potted_meat_can/model.gltf",
    "ycb_banana": "ycb_banana/textured_simple_reoriented.obj",
}
"""Real scanned groceries of ``--realdata``'s meshes/ (YCB, metres), imported as distractors."""
DISTRACTORS = sorted(YCB_DISTRACTORS)

# name -> how its training sets differ from the default 3D job (job-file settings)
METHODS = {
    "3D": {},
    "SP-BL-SF": {"method": "SP-BL-SF"},
    "RP-SI-RS": {"method": "RP-SI-RS"},
    "3D, no scene occlusion": {"composite": {"occlusion": {"scene_occlusion": False}}},
    "3D, no contact shadows": {"composite": {"shadow": 0.0}},
    "3D, no colour match": {"composite": {"colour_match": 0.0}},
    "3D, no sensor blur/noise": {"composite": {"blur_noise": False}},
    "3D, visibility 0.3-1.0": {"composite": {"visibility": [0.3, 1.0]}},
    "3D, distractors": {"distractors": DISTRACTORS, "composite": {"distractors_per_image": 3}},
    "3D, light auto": {"composite": {"light": "auto"}},
    "3D, light 0,60": {"composite": {"light": "0,60"}},
}
HEADLINE_METHODS = ("3D", "SP-BL-SF")

AUGMENT = AugmentParams(
    input_size=(320, 240), scale=(0.7, 2.0), brightness=0.35, contrast=0.35, saturation=0.35,
    noise_sigma=0.03, hue=8.0, blur_sigma=1.2, resolution=1.0,
)  # fmt: skip
"""Detector-side augmentation shared by every method: the same for all, strong, as
synthetic-only detectors need to reach real photographs."""


@dataclass(frozen=True)
class Plan:
    """How big a run is.

    Attributes:
        train_images, per_image: composites per training set, objects asked for in each.
        seeds: the headline methods' seeds (each seed its own training set and model).
        ablation_seeds: the other methods' seeds (``--full``).
        iterations, batch: each model's training budget.
        methods: the training sets, names of METHODS.
        test_images: use only the first this many test images (0: all).
        max_backgrounds: use at most this many real frames (0: all), for quick runs.
        resamples: bootstrap resamples.
    """

    train_images: int
    per_image: int
    seeds: tuple[int, ...]
    iterations: int
    batch: int = 8
    methods: tuple[str, ...] = HEADLINE_METHODS
    ablation_seeds: tuple[int, ...] = (0,)
    test_images: int = 0
    max_backgrounds: int = 0
    resamples: int = 1000
    workers: int = 2
    lr: float = 2e-3
    width: int = 64
    augment: AugmentParams = field(default=AUGMENT)


HEADLINE = Plan(train_images=1000, per_image=6, seeds=(0, 1, 2), iterations=600)
FULL = dataclasses.replace(HEADLINE, methods=tuple(METHODS))
QUICK = Plan(
    train_images=6, per_image=3, seeds=(0,), iterations=4, test_images=4, max_backgrounds=1,
    resamples=20, batch=2,
)  # fmt: skip


def run(*args: str) -> None:
    """``scene3d ARGS``; exits with its message when it fails."""
    code = scene3d(list(args))
    if code != 0:
        sys.exit(f"scene3d {' '.join(args)} failed ({code})")


def bop_object_ids(test: Path) -> list[int]:
    """The object ids annotated anywhere in a BOP dataset's test split, sorted."""
    ids: set[int] = set()
    for gt in sorted((test / "test").glob("*/scene_gt.json")):
        for objects in json.loads(gt.read_text()).values():
            ids.update(int(o["obj_id"]) for o in objects)
    if not ids:
        raise InputError(test / "test", "has no scene_gt.json with objects (not a BOP dataset folder)")
    return sorted(ids)


def first_images(test: Path, count: int, out: Path) -> Path:
    """A BOP dataset folder at ``out`` holding the first ``count`` images of each test scene of
    ``test`` (with their ground truth) and its models; ``test`` itself if ``count`` is 0."""
    if count <= 0:
        return test
    if out.exists():
        shutil.rmtree(out)
    for scene in sorted(p for p in (test / "test").iterdir() if p.is_dir()):
        keep = sorted(json.loads((scene / "scene_gt.json").read_text()), key=int)[:count]
        target = out / "test" / scene.name
        (target / "rgb").mkdir(parents=True)
        for name in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
            table = json.loads((scene / name).read_text())
            (target / name).write_text(json.dumps({k: table[k] for k in keep}))
        for key in keep:
            shutil.copyfile(scene / "rgb" / f"{int(key):06d}.png", target / "rgb" / f"{int(key):06d}.png")
    shutil.copytree(test / "models", out / "models")
    return out


def commit() -> str:
    """The repository's commit (with "+changes" when the tree differs from it), or "unknown"."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "scene3d", "tools"], capture_output=True, text=True
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--real-test", type=Path, required=True, help="a BOP dataset folder (test/ and models/)"
    )
    parser.add_argument(
        "--realdata", type=Path, default=REALDATA, help="real backgrounds (default: %(default)s)"
    )
    parser.add_argument("--out", type=Path, default=Path("out/bench_real"))
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="the whole chain on a few test images (CI)")
    size.add_argument("--full", action="store_true", help="add RP-SI-RS and the 3D ablations")
    parser.add_argument(
        "--seeds", type=int, nargs="+", help="the headline methods' seeds (default: the plan's)"
    )
    parser.add_argument("--iterations", type=int, help="training iterations per model (default: the plan's)")
    parser.add_argument("--images", type=int, help="composites per training set (default: the plan's)")
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), help="only these rows (and 3D)")
    args = parser.parse_args()
    plan = QUICK if args.quick else FULL if args.full else HEADLINE
    if args.methods:
        plan = dataclasses.replace(plan, methods=("3D", *(m for m in args.methods if m != "3D")))
    overrides = {"seeds": tuple(args.seeds or ()), "iterations": args.iterations, "train_images": args.images}
    plan = dataclasses.replace(plan, **{k: v for k, v in overrides.items() if v})
    out, clock = args.out, Clock()
    data = out / "data"
    if not (args.realdata / "scenes").is_dir():
        raise InputError(args.realdata, "has no scenes/ folder of real RGB-D frames (give --realdata)")
    try:
        read_bop_test(args.real_test)  # every check of the reader, before anything is written
        ids = bop_object_ids(args.real_test)
    except (InputError, OSError, ValueError, KeyError) as error:
        sys.exit(f"{args.real_test}: not a BOP dataset folder laid out as lmo_dev ({error})")
    test = first_images(args.real_test, plan.test_images, out / "real_test_subset")

    start = time.perf_counter()
    objects = [f"obj_{i:06d}" for i in ids]
    id_list = ",".join(str(i) for i in ids)
    cached(out, "objects", {"models": str((args.real_test / "models").resolve()), "ids": ids},
           lambda: run("--data-dir", str(data), "objects", "import", "bop", str(args.real_test / "models"),
                       "--ids", id_list, "--overwrite"))  # fmt: skip
    if any("distractors" in METHODS[name] for name in plan.methods):
        meshes = args.realdata / "meshes"
        for name, relative in YCB_DISTRACTORS.items():
            cached(out, f"distractor_{name}", {"mesh": str((meshes / relative).resolve())},
                   lambda n=name, r=relative: run("--data-dir", str(data), "objects", "import", "mesh",
                                                  str(meshes / r), "--unit", "m", "--name", n,
                                                  "--category", n, "--overwrite"))  # fmt: skip
    with tempfile.TemporaryDirectory() as temp:
        real, skipped = import_real_backgrounds(args.realdata, data, Path(temp))
    if plan.max_backgrounds:
        real = real[: plan.max_backgrounds]
    scenes = (*real, *(BUILT_IN_ROOMS[:1] if args.quick else BUILT_IN_ROOMS))
    clock.phase(
        f"imports ({len(objects)} objects, {len(real)} real backgrounds, {len(skipped)} skipped)", start
    )

    start = time.perf_counter()
    train_sets = {}
    for name in plan.methods:
        seeds = plan.seeds if name in HEADLINE_METHODS else plan.ablation_seeds
        for seed in seeds:
            folder = out / "train" / f"{_slug(name)}_s{seed}"
            job = make_config(
                {"scenes": list(scenes), "assets": objects, "images": plan.train_images,
                 "per_image": plan.per_image, "seed": seed, "previews": False, **METHODS[name]},
                f"method {name}",
            )  # fmt: skip
            cached(out, f"train_{folder.name}", job.to_json(),
                   lambda j=job, f=folder:
                   generate(j, f, Execution(plan.workers), overwrite=True, data=data))  # fmt: skip
        train_sets[name] = out / "train" / f"{_slug(name)}_s{{seed}}"
    clock.phase("training sets (composites)", start)

    start = time.perf_counter()
    training = TrainParams(iterations=plan.iterations, batch=plan.batch, lr=plan.lr, model="centernet_lite0",
                           width=plan.width, augment=plan.augment)  # fmt: skip
    others = tuple(n for n in plan.methods if n != "3D")
    if not others:
        sys.exit("--methods: name at least one row besides 3D")
    experiment = Experiment(
        train_sets=train_sets,
        tests={"real photos": test},
        seeds=plan.seeds,
        seeds_of={n: plan.ablation_seeds for n in plan.methods if n not in HEADLINE_METHODS},
        training=training,
        difference=("3D", others[0]),
        against=others[1:],
        bootstrap_resamples=plan.resamples,
    )
    experiment.validate("bench")
    run_experiment(experiment, out / "experiment")
    clock.phase("training and evaluation", start)
    seconds = [
        json.loads(p.read_text())["seconds_per_iteration"]
        for p in (out / "experiment").rglob("training.json")
    ]
    images = f"first {plan.test_images} images of each scene" if plan.test_images else "all images"
    report = (
        f"Real test: {args.real_test} ({images}); commit {commit()}; scene3d source {CODE[:12]}.\n"
        f"Backgrounds: {len(real)} real frames + {len(scenes) - len(real)} built-in rooms; "
        f"objects: {', '.join(objects)}; {plan.train_images} composites per set, "
        f"{plan.per_image} objects each.\n"
        f"Detector: centernet_lite0, {plan.iterations} iterations of {plan.batch}, lr {plan.lr}, "
        f"resolution {plan.augment.resolution}.\n\n"
        + (out / "experiment" / "table.md").read_text()
        + "\nTime (s): "
        + ", ".join(f"{name} {value:.0f}" for name, value in clock.phases.items())
        + f"; total {time.perf_counter() - clock.started:.0f}; training "
        f"{sum(seconds) / max(len(seconds), 1):.3f} s per iteration of {plan.batch} "
        f"({len(seconds)} models).\n"
    )
    if skipped:
        report += "\nBackgrounds left out:\n" + "".join(f"- {line}\n" for line in skipped)
    write_bytes_atomic(out / "report.md", report.encode())
    print(report, end="")


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")


if __name__ == "__main__":
    try:
        main()
    except InputError as error:
        sys.exit(str(error))
