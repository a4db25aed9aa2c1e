"""The bytes of a fixed set of jobs, to show a refactoring changed no dataset.

    .venv/bin/python tools/fixed_job_digest.py DIGEST.json [--against BEFORE.json]

Runs, through the command line (whose flags stay put while the code under them moves):

- ``generate`` on the four built-in rooms, COCO + YOLO + VOC + BOP, five objects, three settings
  sets (the defaults; Poisson blending without shadows; the 2D baseline SP-BL-SF);
- ``sequence`` on the shared ICL living room (when ``../shared/realdata`` is there);

and writes the SHA-256 of every file each wrote. ``job.json`` and ``manifest.json`` are hashed
without their ``config`` and ``scene3d_version`` (the settings' layout is what a refactoring may
change; the datasets are what it may not). With ``--against``, prints every file that differs
and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

from scene3d.cli import main as scene3d
from scene3d.synth.demo_rooms import DINING_ID, KITCHEN_ID, OFFICE_ID, SHELF_ID

ICL = Path(__file__).resolve().parents[2] / "shared" / "realdata" / "sequences" / "icl_livingroom"
ASSETS = "soda_can,mug,cereal_box,bowl,bottle"
COMMON = [
    "generate", "--scenes", ",".join((KITCHEN_ID, DINING_ID, OFFICE_ID, SHELF_ID)), "--assets", ASSETS,
    "--images", "8", "--per-image", "4", "--formats", "coco,yolo,voc,bop", "--seed", "3",
]  # fmt: skip
JOBS = {
    "default": COMMON,
    "poisson_no_shadow": [*COMMON, "--blend", "poisson", "--shadow", "0", "--colour-match", "0.6"],
    "sp_bl_sf": [*COMMON, "--method", "SP-BL-SF"],
}
SETTINGS_KEYS = ("config", "scene3d_version")


def file_digest(path: Path) -> str:
    """SHA-256 of a file; of job.json and manifest.json without their settings keys."""
    if path.name in ("job.json", "manifest.json"):
        values = {k: v for k, v in json.loads(path.read_text()).items() if k not in SETTINGS_KEYS}
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def folder_digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): file_digest(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def run(args: list[str]) -> None:
    code = scene3d(args)
    if code != 0:
        sys.exit(f"scene3d {' '.join(args)} failed ({code})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("digest", type=Path, help="where to write the digests (JSON)")
    parser.add_argument("--against", type=Path, help="digests from before, to compare with")
    args = parser.parse_args()
    digests: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as temp:
        for name, job in JOBS.items():
            out = Path(temp) / name
            run([*job, "--out", str(out)])
            digests[name] = folder_digest(out)
        if ICL.is_dir():
            out = Path(temp) / "sequence"
            run(["sequence", "--scene", str(ICL), "--assets", ASSETS, "--per-image", "4",
                 "--keyframe-step", "2", "--out", str(out)])  # fmt: skip
            digests["sequence"] = folder_digest(out)
    args.digest.write_text(json.dumps(digests, indent=1, sort_keys=True))
    files = sum(len(d) for d in digests.values())
    print(f"{files} files of {len(digests)} jobs -> {args.digest}")
    if args.against:
        before = json.loads(args.against.read_text())
        changed = [
            f"{job}/{path}"
            for job in sorted(set(before) | set(digests))
            for path in sorted(set(before.get(job, {})) | set(digests.get(job, {})))
            if before.get(job, {}).get(path) != digests.get(job, {}).get(path)
        ]
        for line in changed:
            print(f"differs: {line}")
        print(f"{len(changed)} of {files} files differ from {args.against}")
        sys.exit(1 if changed else 0)


if __name__ == "__main__":
    main()
