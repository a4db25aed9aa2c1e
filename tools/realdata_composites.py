"""Composites on the real frames of ../shared/realdata, through the command line, for the README.

Imports the misc3d table-top frame (as a scene folder), the TUM office desk and the NYU raw
basement frame into a temporary data folder, imports the two BigBird crops (as sprites) and
the YCB banana mesh, runs ``scene3d place`` on each scene, and writes one picture of the
previews side by side.

    .venv/bin/python tools/realdata_composites.py [--realdata ../shared/realdata]
        [--out assets/readme/realdata_composites.jpg]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from scene3d.cli import main as scene3d

SCENES = {
    "misc3d_tabletop": "soda_can,mug,bowl,honey_bunches,mahatma_rice,ycb_banana",
    "tum_office": "soda_can,mug,bottle,honey_bunches,ycb_banana",
    "nyu_basement": "cereal_box,bottle,honey_bunches,mahatma_rice",
}


def run(*args: str) -> None:
    code = scene3d(list(args))
    if code != 0:
        sys.exit(f"scene3d {' '.join(args)} failed ({code})")


def import_inputs(realdata: Path, data: Path, work: Path) -> None:
    tabletop = work / "misc3d_tabletop"
    tabletop.mkdir()
    for name in ("color_000000.png", "depth_000000.png"):
        shutil.copyfile(realdata / "scenes" / "misc3d_tabletop" / name, tabletop / name)
    spec = {
        "format": "scene3d-folder",
        "version": 1,
        "color": "color_000000.png",
        "depth": "depth_000000.png",
        "depth_scale_m": 0.001,
        "intrinsics": {
            "fx": 598.7568,
            "fy": 598.7568,
            "cx": 326.3443,
            "cy": 250.2448,
            "width": 640,
            "height": 480,
        },
    }
    (tabletop / "scene.json").write_text(json.dumps(spec))
    run("--data-dir", str(data), "import", "folder", str(tabletop), "--id", "misc3d_tabletop")
    tum = realdata / "scenes" / "tum_office"
    run(
        "--data-dir",
        str(data),
        "import",
        "tum",
        str(tum / "rgb.png"),
        "--depth",
        str(tum / "depth.png"),
        "--id",
        "tum_office",
    )
    nyu = realdata / "scenes" / "nyu_raw_basement"
    run(
        "--data-dir",
        str(data),
        "import",
        "nyu-raw",
        str(nyu / "rgb.ppm"),
        str(nyu / "depth_raw.pgm"),
        "--id",
        "nyu_basement",
    )
    crops = realdata / "objects" / "bigbird"
    for name, view, height, category in (
        ("honey_bunches", "NP1_123", "0.27", "cereal_box"),
        ("mahatma_rice", "NP1_228", "0.2", "rice_bag"),
    ):
        run(
            "--data-dir", str(data), "objects", "import", "crop", str(crops / name / f"{view}.jpg"),
            "--mask", str(crops / name / f"{view}.pbm"), "--height-m", height,
            "--category", category, "--name", name,
        )  # fmt: skip
    banana = realdata / "meshes" / "ycb_banana" / "textured_simple_reoriented.obj"
    run(
        "--data-dir",
        str(data),
        "objects",
        "import",
        "mesh",
        str(banana),
        "--unit",
        "m",
        "--category",
        "banana",
        "--name",
        "ycb_banana",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdata", type=Path, default=Path("../shared/realdata"))
    parser.add_argument("--out", type=Path, default=Path("assets/readme/realdata_composites.jpg"))
    parser.add_argument("--seed", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temp:
        work = Path(temp)
        data = work / "data"
        import_inputs(args.realdata, data, work)
        tiles = []
        for scene_id, assets in SCENES.items():
            out = work / f"out_{scene_id}"
            run(
                "--data-dir", str(data), "place", "--scene", scene_id, "--assets", assets, "--per-image", "5",
                "--seed", str(args.seed), "--out", str(out),
            )  # fmt: skip
            tiles.append(
                np.hstack(
                    [
                        cv2.imread(str(out / "images" / "000000.png")),
                        cv2.imread(str(out / "previews" / "000000.jpg")),
                    ]
                )
            )
        picture = np.vstack([cv2.resize(t, (1280, 480)) for t in tiles])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(args.out), picture, [cv2.IMWRITE_JPEG_QUALITY, 85])
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
