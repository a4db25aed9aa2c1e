"""Pictures of occlusion on request, distractors and the light on real frames, through the CLI.

    .venv/bin/python tools/occlusion_pictures.py [--realdata ../shared/realdata] [--out assets/readme]

Imports the real table frames it needs (tools/real_backgrounds.py) into a temporary data folder
and takes the six YCB groceries of ``--realdata``'s meshes/ycb_household as a folder of
distractors, then writes:

- ``visibility_real.jpg``: ``place --visibility 0.3-0.7`` on the demo kitchen and on two real
  tables (the previews: green boxes are the visible parts, the thin ones the whole objects);
- ``distractors_real.jpg``: ``place --distractors`` with the groceries on two real tables, the
  distractors outlined in magenta (they are in no annotation file);
- ``light_real.jpg``: per real frame, the photograph beside ``place --light auto`` on it, with the
  light each used in its caption;
- ``light_sequence.jpg``: the first frame of ``sequence`` on the ICL living room under the overhead
  light and under ``--light auto``;

and prints the visible-fraction histograms and the lights as Markdown.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from real_backgrounds import import_real_backgrounds

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
ASSETS = "soda_can,mug,bowl,bottle,cereal_box"
VISIBILITY_SCENES = ("demo_kitchen_0001", "real_nvidia_ucn_000007", "real_nvidia_ucn_000005")
DISTRACTOR_SCENES = ("real_nvidia_ucn_000007", "real_nvidia_ucn_000004")
LIGHT_SCENES = (
    "real_nvidia_ucn_000004",
    "real_nvidia_ucn_000007",
    "real_misc3d_tabletop_000000",
    "real_tum_office",
)
SOURCES = {"nvidia_ucn_tabletop", "misc3d_tabletop", "tum_office"}


def run(*args: str) -> None:
    if scene3d(list(args)) != 0:
        sys.exit(f"scene3d {' '.join(args)} failed")


def caption(image: np.ndarray, text: str) -> np.ndarray:
    image = image.copy()
    cv2.rectangle(image, (0, 0), (image.shape[1], 22), (0, 0, 0), -1)
    cv2.putText(image, text[:92], (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def grid(images: list[np.ndarray], columns: int) -> np.ndarray:
    while len(images) % columns:
        images.append(np.zeros_like(images[0]))
    return np.vstack([np.hstack(images[i : i + columns]) for i in range(0, len(images), columns)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdata", type=Path, default=REALDATA)
    parser.add_argument("--out", type=Path, default=Path("assets/readme"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temp_name:
        temp = Path(temp_name)
        data = ["--data-dir", str(temp / "data")]
        import_real_backgrounds(args.realdata, temp / "data", temp / "work", SOURCES)

        pictures, rows = [], []
        for index, scene in enumerate(VISIBILITY_SCENES):
            out = temp / f"visibility_{index}"
            run(*data, "place", "--scene", scene, "--assets", ASSETS, "--per-image", "5", "--images", "4",
                "--visibility", "0.3-0.7", "--seed", "4", "--no-compare", "--out", str(out))  # fmt: skip
            reached = json.loads((out / "summary.json").read_text())["visibility"]
            rows.append(
                f"| {scene} | {reached['in_range']} of {reached['objects']} | {reached['histogram']} |"
            )
            preview = cv2.imread(str(out / "previews" / "000000.jpg"))
            pictures.append(caption(preview, f"{scene}: --visibility 0.3-0.7"))
        cv2.imwrite(str(args.out / "visibility_real.jpg"), grid(pictures, 3), [cv2.IMWRITE_JPEG_QUALITY, 85])
        print("| scene | objects 30-70% visible | histogram by tenths |\n|---|---|---|\n" + "\n".join(rows))

        pictures, groceries = [], args.realdata / "meshes" / "ycb_household"
        for index, scene in enumerate(DISTRACTOR_SCENES):
            out = temp / f"distractors_{index}"
            run(*data, "place", "--scene", scene, "--assets", ASSETS, "--per-image", "4", "--images", "1",
                "--distractors", str(groceries), "--distractors-per-image", "4", "--seed", "3",
                "--no-compare", "--out", str(out))  # fmt: skip
            preview = cv2.imread(str(out / "previews" / "000000.jpg"))
            mask = cv2.imread(str(out / "distractors" / "000000.png"), cv2.IMREAD_GRAYSCALE) > 0
            outline, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(preview, outline, -1, (255, 0, 255), 2)
            pictures.append(caption(preview, f"{scene}: 4 distractors (magenta), 4 annotated objects"))
        cv2.imwrite(str(args.out / "distractors_real.jpg"), grid(pictures, 2), [cv2.IMWRITE_JPEG_QUALITY, 85])

        pictures, rows = [], []
        for index, scene in enumerate(LIGHT_SCENES):
            out = temp / f"light_{index}"
            run(*data, "place", "--scene", scene, "--assets", ASSETS, "--per-image", "5", "--images", "1",
                "--light", "auto", "--seed", "6", "--no-compare", "--out", str(out))  # fmt: skip
            light = json.loads((out / "records" / "000000.json").read_text())["light"]["source"]
            rows.append(f"| {scene} | {light} |")
            photo = cv2.imread(str(temp / "data" / "scenes" / scene / "color.png"))
            composite = cv2.imread(str(out / "images" / "000000.png"))
            pictures += [caption(photo, f"{scene}: the photograph"), caption(composite, light)]
        cv2.imwrite(str(args.out / "light_real.jpg"), grid(pictures, 2), [cv2.IMWRITE_JPEG_QUALITY, 85])
        print("\n| scene | --light auto used |\n|---|---|\n" + "\n".join(rows))

        pictures, icl = [], args.realdata / "sequences" / "icl_livingroom"
        for light in ("overhead", "auto"):
            out = temp / f"icl_{light}"
            run("sequence", "--scene", str(icl), "--assets", "soda_can,mug,bottle", "--per-image", "4",
                "--seed", "1", "--light", light, "--no-previews", "--out", str(out))  # fmt: skip
            used = json.loads((out / "summary.json").read_text()).get("light", {"source": "overhead"})
            frame = cv2.imread(str(out / "images" / "000000.png"))
            pictures.append(caption(frame, f"--light {light}: {used['source']}"))
        cv2.imwrite(str(args.out / "light_sequence.jpg"), grid(pictures, 2), [cv2.IMWRITE_JPEG_QUALITY, 85])


if __name__ == "__main__":
    main()
