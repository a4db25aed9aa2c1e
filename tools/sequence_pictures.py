"""The README's sequence strip and the odometry pose error of a synthetic walk, through the CLI.

    .venv/bin/python tools/sequence_pictures.py [--icl ../shared/realdata/sequences/icl_livingroom]
        [--out assets/readme]

sequence_strip.jpg: ``scene3d sequence`` on the ICL living-room frames with their trajectory.
Then a 30-frame walk through the kitchen room (scene3d.synth, sensor noise and holes on, the
camera path known) is posed twice, by its path and by RGB-D odometry, and the odometry's pose
error against the path and the objects' base residuals are printed as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from scene3d.camera import Intrinsics
from scene3d.cli import main as scene3d
from scene3d.io.sequences import write_sequence_folder
from scene3d.synth.demo_rooms import kitchen_spec
from scene3d.synth.rooms import CameraPose, camera_path
from scene3d.synth.video import room_video

HALF_NYU = Intrinsics(259.43, 259.735, 162.79, 126.87, 320, 240)
WALK = camera_path(
    CameraPose((1.15, 0.45, 1.45), 28.0, 14.0, 0.0), CameraPose((2.45, 0.45, 1.45), 28.0, -14.0, 0.0), 30
)
OBJECTS = ["--assets", "soda_can,mug,bottle", "--per-image", "4", "--seed", "1"]


def sequence(folder: Path, out: Path, *extra: str) -> dict:
    if scene3d(["sequence", "--scene", str(folder), "--out", str(out), *OBJECTS, *extra]) != 0:
        sys.exit(f"scene3d sequence --scene {folder} failed")
    return json.loads((out / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--icl", type=Path, default=Path("../shared/realdata/sequences/icl_livingroom"))
    parser.add_argument("--out", type=Path, default=Path("assets/readme"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temp:
        sequence(args.icl, Path(temp) / "icl")
        shutil.copyfile(Path(temp) / "icl" / "preview_strip.jpg", args.out / "sequence_strip.jpg")
        frames, poses = room_video(kitchen_spec(), WALK, HALF_NYU, sensor=True)
        write_sequence_folder("kitchen_walk", frames, poses, Path(temp) / "walk")
        given = sequence(Path(temp) / "walk", Path(temp) / "given")
        odometry = sequence(Path(temp) / "walk", Path(temp) / "odometry", "--odometry")
    error = odometry["pose_error_against_the_trajectory"]
    print("| poses | frames | max translation error | max rotation error | base residual median / max |")
    print("|---|---|---|---|---|")
    for name, summary in (("the camera path", given), ("RGB-D odometry", odometry)):
        residual = summary["base_residual_m"]
        translation, rotation = (
            ("0", "0")
            if summary is given
            else (f"{error['max_translation_m'] * 100:.1f} cm", f"{error['max_rotation_deg']:.2f} deg")
        )
        print(
            f"| {name} | {summary['frames']} | {translation} | {rotation} | "
            f"{residual['median'] * 100:.2f} / {residual['max'] * 100:.2f} cm |"
        )
    print(f"wrote {args.out / 'sequence_strip.jpg'}")


if __name__ == "__main__":
    main()
