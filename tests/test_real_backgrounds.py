"""tools/real_backgrounds.py on a few of the real frames of ../shared/realdata."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import scene3d

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from real_backgrounds import exr_metres, import_real_backgrounds


def test_the_nvidia_tabletop_frame_imports_usable_and_twice(realdata: Path, tmp_path: Path) -> None:
    data, work = tmp_path / "data", tmp_path / "work"
    for _ in range(2):  # a second run over the same data folder replaces the scene
        imported, skipped = import_real_backgrounds(realdata, data, work, only={"real_nvidia_ucn_000003"})
        assert (imported, skipped) == (["real_nvidia_ucn_000003"], [])
    scene = scene3d.load_scene("real_nvidia_ucn_000003", data)
    k = scene.intrinsics
    expected = (612.937, 613.173, 322.549, 248.158, 640, 480)
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == pytest.approx(expected)
    assert 0.5 < float(np.median(scene.depth_m[scene.valid_depth])) < 1.5
    assert (work / "real_nvidia_ucn_000003" / "depth.png").is_file()  # the copy went to work, not realdata


def test_the_slambook_pgm_and_tum_frames_get_metric_depth(realdata: Path, tmp_path: Path) -> None:
    ids = {"real_slambook2_ch5_000001", "real_slambook2_ch7_000001"}
    imported, skipped = import_real_backgrounds(realdata, tmp_path / "data", tmp_path / "work", ids, False)
    assert sorted(imported) == sorted(ids) and skipped == []
    scenes = {i: scene3d.load_scene(i, tmp_path / "data") for i in ids}
    medians = {i: float(np.median(s.depth_m[s.valid_depth])) for i, s in scenes.items()}
    assert medians["real_slambook2_ch5_000001"] == pytest.approx(2.9, abs=0.2)  # PROVENANCE: 2.7-3.2 m
    assert medians["real_slambook2_ch7_000001"] == pytest.approx(1.5, abs=0.1)  # PROVENANCE: 1.50 m


def test_the_cleargrasp_exr_depth_reads_as_metres(realdata: Path) -> None:
    folder = realdata / "backgrounds" / "cleargrasp_d435" / "data" / "sample_dataset" / "real-val" / "d435"
    depth = exr_metres(folder / "000000080-opaque-depth-img.exr")
    valid = np.isfinite(depth) & (depth > 0)
    assert depth.shape == (720, 1280)
    assert valid.mean() == pytest.approx(0.91, abs=0.01)  # PROVENANCE: valid 91 %, median 0.60 m
    assert float(np.median(depth[valid])) == pytest.approx(0.60, abs=0.02)
