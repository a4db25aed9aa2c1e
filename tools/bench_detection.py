"""Does training on 3D composites beat the paper's 2D method? A detection benchmark that can tell.

    .venv/bin/python tools/bench_detection.py [--out out/bench_detection] [--quick | --full]

Everything is a simulation of the RSS 2017 paper's protocol (GMU-Kitchens is not here), built
from the four procedural rooms (scene3d.synth):

- Test set (instance level, as the paper's): tabletop views of all four rooms (the office is
  never a training background), objects in the training texture variants stood by an
  independent sampler and ray traced with the room (scene3d.synth.tabletop); reported overall
  and per split (the three training rooms from new viewpoints, the held-out office).
- Training sets, one per method and seed, of the same size from the same empty tabletop views
  of the kitchen, dining room and shelf room, with the same objects: the 3D compositor and the
  best 2D variant, SP-BL-SF (the paper's SP-BL-SS with the cameras' focal lengths corrected),
  its pastes drawn from 72 rendered views per object.
- The default detector trained on each at native resolution (random crops, scale 0.7-1.4,
  colour and noise jitter; evaluation on whole frames) with the same budget, three seeds per
  method; COCO AP, and the paired bootstrap's 95% interval of mAP@0.5(3D) - mAP@0.5(SP-BL-SF).

``--full`` adds SP-BL-SS and RP-SI-RS, a lying split and a held-out-texture split of the test
set, the paper's "+ 10% real" rows with a stand-in for real data (tabletop views of the training
rooms with objects ray traced in, named "real (ray traced)"), and the synthetic -> synthetic
rows. ``--quick`` is a smoke run of the whole chain (CI). Renders, training sets and trained
models are cached under OUT and reused when their settings are unchanged, so a rerun only does
what changed; OUT/report.md holds the table, the difference and where the time went.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import scene3d
from scene3d.detection.experiment import Experiment, difference_markdown, run_experiment, table_markdown
from scene3d.detection.params import AugmentParams, TrainParams
from scene3d.io.files import json_bytes
from scene3d.jobs.generate import Execution, JobConfig, generate
from scene3d.pipeline import CompositeParams
from scene3d.store.atomic import write_bytes_atomic
from scene3d.synth.demo_rooms import DINING_ID, KITCHEN_ID, OFFICE_ID, SHELF_ID
from scene3d.synth.tabletop import view_tasks, write_backgrounds, write_test_set

TRAIN_ROOMS = [KITCHEN_ID, DINING_ID, SHELF_ID]
ALL_ROOMS = [KITCHEN_ID, DINING_ID, OFFICE_ID, SHELF_ID]
OBJECTS = ("soda_can_0", "soda_can_1", "mug_0", "mug_1", "bottle_0", "bottle_1")
HELD_OUT_TEXTURES = ("soda_can_2", "mug_2", "bottle_2")
SPLITS = {
    "training rooms": ("tabletop_kitchen_*", "tabletop_dining_*", "tabletop_shelf_*"),
    "held-out room": ("tabletop_office_*",),
}


@dataclass(frozen=True)
class Plan:
    """How big a run is (counts of views and images, the training budget)."""

    backgrounds: int
    test_views: int
    per_view: int
    train_images: int
    seeds: tuple[int, ...]
    iterations: int
    methods: dict[str, str]
    resamples: int
    lying_views: int = 0
    texture_views: int = 0
    real_views: int = 0
    real_percents: tuple[float, ...] = ()
    synthetic_test_images: int = 0
    objects: tuple[str, ...] = OBJECTS
    workers: int = 2


HEADLINE = Plan(
    backgrounds=30, test_views=40, per_view=6, train_images=400, seeds=(0, 1, 2), iterations=600,
    methods={"3D": "3d", "SP-BL-SF": "SP-BL-SF"}, resamples=1000,
)  # fmt: skip
FULL = dataclasses.replace(
    HEADLINE, methods={**HEADLINE.methods, "SP-BL-SS": "SP-BL-SS", "RP-SI-RS": "RP-SI-RS"},
    lying_views=20, texture_views=20, real_views=40, real_percents=(10.0,), synthetic_test_images=100,
)  # fmt: skip
QUICK = Plan(
    backgrounds=2, test_views=2, per_view=4, train_images=8, seeds=(0,), iterations=20,
    methods={"3D": "3d", "SP-BL-SF": "SP-BL-SF"}, resamples=50, objects=("soda_can_0", "mug_0"),
)  # fmt: skip


@dataclass
class Clock:
    """Seconds spent per phase, printed as they end."""

    started: float = field(default_factory=time.perf_counter)
    phases: dict[str, float] = field(default_factory=dict)

    def phase(self, name: str, since: float) -> None:
        now = time.perf_counter()
        self.phases[name] = self.phases.get(name, 0.0) + now - since
        print(f"[{now - self.started:7.1f} s] {name}: {now - since:.1f} s", flush=True)


def code_fingerprint() -> str:
    """A hash of scene3d's source: cached renders and datasets are remade when the code changes."""
    digest = hashlib.sha256()
    for path in sorted(Path(scene3d.__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


CODE = code_fingerprint()


def cached(out: Path, name: str, key: dict, make) -> None:
    """Run ``make()`` unless the cache at ``out/cache/<name>.json`` says it ran with ``key``
    and the same scene3d code."""
    stamp = out / "cache" / f"{name}.json"
    digest = hashlib.sha256(json_bytes({**key, "code": CODE})).hexdigest()
    if stamp.is_file() and json.loads(stamp.read_text()).get("key") == digest:
        return
    make()
    write_bytes_atomic(stamp, json_bytes({"key": digest, "settings": key}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench_detection"))
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a smoke run of the whole chain (CI)")
    size.add_argument("--full", action="store_true", help="every method, split and protocol (see above)")
    args = parser.parse_args()
    plan = QUICK if args.quick else FULL if args.full else HEADLINE
    out, clock = args.out, Clock()
    data = out / "data"

    start = time.perf_counter()
    backgrounds = view_tasks(TRAIN_ROOMS, plan.backgrounds, 1, "background")
    cached(out, "backgrounds", {"tasks": [asdict(t) for t in backgrounds]},
           lambda: write_backgrounds(backgrounds, data / "scenes", plan.workers))  # fmt: skip
    tests = {"instance": (view_tasks(ALL_ROOMS, plan.test_views, 2, "tabletop"), plan.objects, False)}
    if plan.lying_views:
        tests["lying"] = (view_tasks(ALL_ROOMS, plan.lying_views, 3, "tabletop"), plan.objects, True)
    if plan.texture_views:
        tests["held-out textures"] = (
            view_tasks(ALL_ROOMS, plan.texture_views, 4, "tabletop"),
            HELD_OUT_TEXTURES,
            False,
        )
    if plan.real_views:
        tests["real"] = (view_tasks(TRAIN_ROOMS, plan.real_views, 5, "real"), plan.objects, False)
    for name, (tasks, objects, lying) in tests.items():
        folder = out / "test" / name.replace(" ", "_")
        key = {
            "tasks": [asdict(t) for t in tasks],
            "objects": objects,
            "per_view": plan.per_view,
            "lying": lying,
        }
        cached(out, f"test_{name}", key,
               lambda t=tasks, o=objects, ly=lying, f=folder:
               write_test_set(t, o, plan.per_view, f, ly, plan.workers))  # fmt: skip
    clock.phase("renders (ray traced views)", start)

    start = time.perf_counter()
    scenes = tuple(t.scene_id for t in backgrounds)
    train_sets, synthetic_tests = {}, {}
    for name, method in plan.methods.items():
        for seed in plan.seeds:
            sets = [(out / "train" / f"{name}_s{seed}", seed, plan.train_images)]
            if plan.synthetic_test_images and name in ("3D", "SP-BL-SF"):
                sets.append(
                    (out / "synthetic_test" / f"{name}_s{seed}", 1000 + seed, plan.synthetic_test_images)
                )
            for folder, job_seed, images in sets:
                # anti-aliased as when the README's result was measured (before 0.3.0 made
                # single-sampled rendering the default for speed)
                job = JobConfig(scenes=scenes, assets=plan.objects, images=images, per_image=5,
                                seed=job_seed, method=method, previews=False,
                                composite=CompositeParams(antialias=method == "3d"))  # fmt: skip
                cached(out, f"{folder.parent.name}_{folder.name}", job.to_json(),
                       lambda j=job, f=folder:
                       generate(j, f, Execution(plan.workers), overwrite=True, data=data))  # fmt: skip
        train_sets[name] = out / "train" / f"{name}_s{{seed}}"
        if plan.synthetic_test_images and name in ("3D", "SP-BL-SF"):
            synthetic_tests[name] = out / "synthetic_test" / f"{name}_s{{seed}}"
    clock.phase("training sets (composites)", start)

    start = time.perf_counter()
    experiment = Experiment(
        train_sets=train_sets,
        tests={n: out / "test" / n.replace(" ", "_") for n in tests if n != "real"},
        splits=SPLITS,
        real_train=out / "test" / "real" if "real" in tests else None,
        real_percents=plan.real_percents,
        real_with=("3D", "SP-BL-SF"),
        synthetic_tests=synthetic_tests,
        seeds=plan.seeds,
        training=TrainParams(iterations=plan.iterations, batch=8, augment=AugmentParams()),
        difference=("3D", "SP-BL-SF"),
        bootstrap_resamples=plan.resamples,
    )
    experiment.validate("bench")
    rows, difference = run_experiment(experiment, out / "experiment")
    clock.phase("training and evaluation", start)
    seconds = [
        json.loads(p.read_text())["seconds_per_iteration"]
        for p in (out / "experiment").rglob("training.json")
    ]
    report = (
        table_markdown(rows)
        + difference_markdown(difference)
        + "\nTime (s): "
        + ", ".join(f"{name} {value:.0f}" for name, value in clock.phases.items())
        + f"; total {time.perf_counter() - clock.started:.0f}; training "
        f"{sum(seconds) / len(seconds):.3f} s per iteration of {experiment.training.batch} "
        f"({len(seconds)} models).\n"
    )
    write_bytes_atomic(out / "report.md", report.encode())
    print(report, end="")


if __name__ == "__main__":
    main()
