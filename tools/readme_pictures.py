"""The README's pictures of the built-in scenes, through the command line.

    .venv/bin/python tools/readme_pictures.py [--out assets/readme]

demo_kitchen_0001.jpg: ``make demo``'s image 0 as composite, preview, depth and instances.
builtin_scenes.jpg: one composite per built-in scene.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from scene3d.cli import main as scene3d

DEMO_ARGS = ["--objects", "6", "--assets", "soda_can,mug,cereal_box,bowl,bottle"]
DEMO_SEED = "31"
ROOMS = ("dining", "office", "shelf", "kitchen")


def place(scene: str, seed: str, out: Path) -> None:
    if scene3d(["place", "--scene", scene, *DEMO_ARGS, "--seed", seed, "--out", str(out)]) != 0:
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
        top = np.hstack([cv2.imread(str(demo / f / "000000.png")) for f in ("images", "previews")])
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
    print(f"wrote {args.out / 'demo_kitchen_0001.jpg'} and {args.out / 'builtin_scenes.jpg'}")


if __name__ == "__main__":
    main()
