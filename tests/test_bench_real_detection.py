"""tools/bench_real_detection.py --quick: the real-photo benchmark end to end on LM-O's photos."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow  # about two minutes on a 2-core machine


def test_the_quick_real_photo_benchmark_runs_end_to_end(realdata: Path, tmp_path: Path) -> None:
    out = tmp_path / "bench"
    env = {**os.environ, "SCENE3D_CACHE": str(tmp_path / "cache")}
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_real_detection.py"), "--quick", "--out", str(out),
         "--real-test", str(realdata / "bop" / "lmo_dev"), "--realdata", str(realdata)],
        capture_output=True, text=True, env=env, timeout=600, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    report = (out / "report.md").read_text()
    assert "| 3D | real photos |" in report and "| SP-BL-SF | real photos |" in report
    assert "mAP@0.5(3D) - mAP@0.5(SP-BL-SF)" in report and "Time (s):" in report
    # the test set is the real photographs' first images, scored by their visible boxes
    subset = json.loads((out / "real_test_subset" / "test" / "000002" / "scene_gt_info.json").read_text())
    assert len(subset) == 4
    # the training objects are the test's models, imported with the test's category names
    coco = json.loads((out / "train" / "3D_s0" / "coco.json").read_text())
    assert {c["name"] for c in coco["categories"]} <= {f"obj_{i:06d}" for i in (1, 5, 6, 8, 9, 10, 11, 12)}
    assert coco["annotations"], "the composites hold objects"
    evaluations = (out / "experiment" / "models" / "3D").rglob("evaluation_*.json")
    evaluation = json.loads(next(evaluations).read_text())
    assert len(evaluation["image_ids"]) == 4
    assert re.search(r"per seed [+-]\d", report)


def test_a_folder_that_is_no_bop_dataset_is_one_line(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "bench_real_detection.py"), "--quick",
         "--out", str(tmp_path / "o"), "--real-test", str(tmp_path)],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode != 0 and done.stderr.count("\n") == 1 and "not a BOP dataset" in done.stderr
    assert not (tmp_path / "o").exists()
