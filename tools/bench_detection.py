"""Does training on 3D composites beat the 2D baseline? Equal training sets, one budget, one test set.

    .venv/bin/python tools/bench_detection.py [--out out/bench_detection] [--train-images 300]
        [--iterations 1000] [--seed 0]

1. Backgrounds: the built-in kitchen, dining and shelf rooms, plus empty renders of them from
   other viewpoints (tools/heldout_rooms.py backgrounds).
2. Held-out test set: the office room (never a training background) and new viewpoints of the
   other three, with the objects ray traced into the rooms (tools/heldout_rooms.py test), in
   texture variants never used for training (soda_can_2, mug_3, bottle_2).
3. Training sets of the same size from the same backgrounds and objects (the other variants):
   RP-SI-RS, SP-BL-SS and the 3D compositor.
4. The default detector trained on each with the same iterations, batch and seed; COCO AP on
   the held-out set; the table and the 3D - SP-BL-SS difference.

This simulates the paper's synthetic -> real protocol; with real data, give `scene3d experiment`
a real COCO test set instead.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from heldout_rooms import ROOMS, held_out_view, write_backgrounds, write_test_set

from scene3d.generate import JobConfig, generate
from scene3d.io import catalog
from scene3d.protocols import Experiment, run_experiment, table_markdown

TRAIN_ROOMS = ("kitchen", "dining", "shelf")
TRAIN_OBJECTS = ("soda_can_0", "soda_can_1", "mug_0", "mug_1", "mug_2", "bottle_0", "bottle_1")
TEST_OBJECTS = ("soda_can_2", "mug_3", "bottle_2")
METHODS = {"3D": "3d", "SP-BL-SS": "SP-BL-SS", "RP-SI-RS": "RP-SI-RS"}


def render_backgrounds(data: Path, views_per_room: int, seed: int) -> list[str]:
    """Empty views of the training rooms, imported into the catalog at ``data``; their ids."""
    rng = np.random.default_rng([seed, 1])
    views = [
        held_out_view(ROOMS[room](), rng, f"background_{room}_{view:02d}")
        for room in TRAIN_ROOMS
        for view in range(views_per_room)
    ]
    return write_backgrounds(views, data / "scenes")


def render_test_set(out: Path, views: dict[str, int], seed: int) -> None:
    """The held-out test set: ``views[room]`` views of each room with objects ray traced in."""
    rng = np.random.default_rng([seed, 2])
    specs = [
        held_out_view(ROOMS[room](), rng, f"test_{room}_{v:02d}")
        for room, n in views.items()
        for v in range(n)
    ]
    write_test_set(specs, catalog.load_objects(list(TEST_OBJECTS)), 4, rng, seed, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/bench_detection"))
    parser.add_argument("--train-images", type=int, default=300)
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--backgrounds-per-room", type=int, default=3)
    parser.add_argument(
        "--test-views", type=int, default=6, help="office views (and a third as many of each other room)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out, data = args.out, args.out / "data"
    started = time.perf_counter()

    def stamp(what: str) -> None:
        print(f"[{time.perf_counter() - started:7.1f} s] {what}", flush=True)

    backgrounds = render_backgrounds(data, args.backgrounds_per_room, args.seed)
    stamp(f"rendered {len(backgrounds)} empty training views")
    others = args.test_views // 3
    render_test_set(
        out / "test", {"office": args.test_views, **dict.fromkeys(TRAIN_ROOMS, others)}, args.seed
    )
    stamp("rendered the held-out test set")
    scenes = (*(f"demo_{room}_0001" for room in TRAIN_ROOMS), *backgrounds)
    train_sets = {}
    for name, method in METHODS.items():
        job = JobConfig(
            scenes=scenes, assets=TRAIN_OBJECTS, images=args.train_images, objects_per_image=4,
            seed=args.seed, method=method, previews=False,
        )  # fmt: skip
        generate(job, out / f"train_{name}", workers=2, overwrite=True, data=data)
        train_sets[name] = out / f"train_{name}"
        stamp(f"generated {args.train_images} training images with {name}")
    experiment = Experiment(train_sets, out / "test", iterations=args.iterations, batch=8, seed=args.seed)
    rows = run_experiment(experiment, out / "models")
    stamp("trained and evaluated")
    table = table_markdown(rows)
    (out / "table.md").write_text(table)
    print(table, end="")
    by_name = {r.training: r.evaluation for r in rows}
    difference = by_name["3D"].ap50 - by_name["SP-BL-SS"].ap50
    random_ap50 = 100 * by_name["RP-SI-RS"].ap50
    print(f"3D - SP-BL-SS: {100 * difference:+.1f} mAP@0.5 points; RP-SI-RS: {random_ap50:.1f}")
    stamp("done")


if __name__ == "__main__":
    main()
