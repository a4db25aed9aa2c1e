"""Write the procedural demo RGB-D frames (scene3d.synth.demo_rooms) under ``assets/scenes``.

Usage: ``python tools/make_demo_scene.py [--scene NAME|all] [--out-root assets/scenes]``
(deterministic: the same bytes on every run).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scene3d.io.folder import write_scene_folder
from scene3d.synth.demo_rooms import SCENES, make_scene

DEFAULT_OUT_ROOT = Path(__file__).resolve().parents[1] / "assets" / "scenes"


def main() -> None:
    """Command line: write the demo scene folders."""
    short = {scene_id.split("_")[1]: scene_id for scene_id in SCENES}
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scene",
        default="all",
        choices=["all", *SCENES, *short],
        help="scene id or short name (kitchen, dining, office, shelf), or all (default)",
    )
    parser.add_argument(
        "--out-root",
        type=Path,
        default=DEFAULT_OUT_ROOT,
        help="folder to write <scene id>/ into (default assets/scenes)",
    )
    args = parser.parse_args()
    chosen = list(SCENES) if args.scene == "all" else [short.get(args.scene, args.scene)]
    for scene_id in chosen:
        scene = make_scene(scene_id)
        folder = args.out_root / scene_id
        write_scene_folder(scene, folder)
        size_kb = sum(f.stat().st_size for f in folder.iterdir()) / 1024
        holes = float((~scene.valid_depth).mean())
        print(f"wrote {folder} ({size_kb:.0f} KiB, {holes:.1%} depth holes)")


if __name__ == "__main__":
    main()
