"""The README's pictures of the built-in scenes, through the command line.

    .venv/bin/python tools/readme_pictures.py [--out assets/readme]

demo_kitchen_0001.jpg: ``make demo``'s image 0 as composite, preview, depth and instances.
builtin_scenes.jpg: one composite per built-in scene.
comparison.jpg: image 0 of the 3D compositor and of two 2D variants on the demo kitchen, from
``scene3d compare`` over the paper's eight variants and ours (SP-BL-SF); prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from scene3d.cli import main as scene3d

DEMO_ARGS = ["--per-image", "6", "--assets", "soda_can,mug,cereal_box,bowl,bottle"]
DEMO_SEED = "31"
ROOMS = ("dining", "office", "shelf", "kitchen")
COMPARE_IMAGES = 20
COMPARE_SHOWN = ("3D", "RP-SI-RS", "SP-BL-SS")


def place(scene: str, seed: str, out: Path) -> None:
    if (
        scene3d(["place", "--scene", scene, *DEMO_ARGS, "--seed", seed, "--no-compare", "--out", str(out)])
        != 0
    ):
        sys.exit(f"scene3d place --scene {scene} failed")


def depth_colour(path: Path) -> np.ndarray:
    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float32)
    scaled = np.clip(depth / max(float(depth.max()), 1.0) * 255.0, 0, 255).astype(np.uint8)
    picture = cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO)
    picture[depth == 0] = 0
    return picture


def instance_colour(path: Path) -> np.ndarray:
    instances = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.int64)
    palette = np.random.default_rng(0).integers(60, 255, (int(instances.max()) + 1, 3)).astype(np.uint8)
    palette[0] = 0
    return palette[instances]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("assets/readme"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as temp:
        demo = Path(temp) / "demo"
        place("demo_kitchen_0001", DEMO_SEED, demo)
        top = np.hstack(
            [cv2.imread(str(demo / name)) for name in ("images/000000.png", "previews/000000.jpg")]
        )
        bottom = np.hstack(
            [depth_colour(demo / "depth" / "000000.png"), instance_colour(demo / "instances" / "000000.png")]
        )
        picture = cv2.resize(np.vstack([top, bottom]), (966, 726), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(args.out / "demo_kitchen_0001.jpg"), picture, [cv2.IMWRITE_JPEG_QUALITY, 85])
        tiles = []
        for room in ROOMS:
            out = Path(temp) / room
            place(f"demo_{room}_0001", "1", out)
            tiles.append(cv2.imread(str(out / "images" / "000000.png")))
        grid = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
        cv2.imwrite(
            str(args.out / "builtin_scenes.jpg"),
            cv2.resize(grid, (960, 720), interpolation=cv2.INTER_AREA),
            [cv2.IMWRITE_JPEG_QUALITY, 85],
        )
        compare_out = Path(temp) / "compare"
        variants = "RP-SI-RS,RP-SI-SS,RP-BL-RS,RP-BL-SS,SP-SI-RS,SP-SI-SS,SP-BL-RS,SP-BL-SS,SP-BL-SF"
        command = [
            "compare",
            "--scene",
            "demo_kitchen_0001",
            "--images",
            str(COMPARE_IMAGES),
            "--per-image",
            "4",
        ]
        if scene3d([*command, "--variants", variants, "--seed", "1", "--out", str(compare_out)]) != 0:
            sys.exit("scene3d compare failed")
        shown = [cv2.imread(str(compare_out / m / "previews" / "000000.jpg")) for m in COMPARE_SHOWN]
        cv2.imwrite(
            str(args.out / "comparison.jpg"),
            cv2.resize(np.hstack(shown), (1440, 360), interpolation=cv2.INTER_AREA),
            [cv2.IMWRITE_JPEG_QUALITY, 85],
        )
        print_table(json.loads((compare_out / "comparison.json").read_text()))
    print(f"wrote the pictures to {args.out}")


def print_table(comparison: dict) -> None:
    """The comparison as a Markdown table."""
    print("| method | objects | pixels behind the scene | objects unsupported | scale error |", end="")
    print(" boxes with hidden parts |")
    print("|---|---|---|---|---|---|")
    for m in comparison["methods"]:
        print(
            f"| {m['method']} | {m['objects']} | {m['depth_order_violation_share']:.1%} | "
            f"{m['support_violation_share']:.0%} | {m['mean_scale_error']:.2f} | "
            f"{m['boxes_with_hidden_parts_share']:.0%} |"
        )


if __name__ == "__main__":
    main()
