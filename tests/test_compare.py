"""scene3d compare: the 3D compositor against the 2D baseline, and the report a browser shows."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from scene3d.baseline.compare import ComparisonPlan, compare
from scene3d.baseline.paste import parse_variant
from scene3d.geometry import analyse_scene
from scene3d.library import bottle, mug, soda_can

from conftest import tabletop_scene
from tests_support import run_cli

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)

CHROMIUM = shutil.which("chromium")


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    from scene3d.cli import main

    out = tmp_path_factory.mktemp("compare") / "out"
    args = ["compare", "--scene", "demo_kitchen_0001", "--images", "3", "--per-image", "4", "--out", str(out)]
    assert main(args) == 0
    return out


def methods(out: Path) -> dict[str, dict]:
    return {m["method"]: m for m in json.loads((out / "comparison.json").read_text())["methods"]}


def test_the_3d_compositor_has_no_violations_and_the_2d_baseline_has(report: Path) -> None:
    numbers = methods(report)
    assert set(numbers) == {"3D", "RP-SI-RS", "SP-BL-SS"}
    ours, random, best = numbers["3D"], numbers["RP-SI-RS"], numbers["SP-BL-SS"]
    assert ours["objects"] == random["objects"] == best["objects"] == 12
    assert ours["depth_order_violation_share"] == 0.0
    assert ours["support_violation_share"] == 0.0
    assert ours["boxes_with_hidden_parts_share"] == 0.0
    assert random["depth_order_violation_share"] > 0.05
    assert random["support_violation_share"] > best["support_violation_share"]
    assert random["support_violation_share"] >= 0.3
    assert best["mean_scale_error"] > ours["mean_scale_error"]
    findings = (report / "report.html").read_text()
    assert (
        f"RP-SI-RS: {random['depth_order_violation_share']:.1%} of object pixels behind the scene" in findings
    )


def test_every_method_writes_a_dataset_with_the_same_objects(report: Path) -> None:
    for method in ("3D", "RP-SI-RS", "SP-BL-SS"):
        coco = json.loads((report / method / "coco.json").read_text())
        assert len(coco["images"]) == 3
        assert (report / method / "previews" / "000000.jpg").is_file()
    # the same objects, in the same order, in every method's image 0
    placed = {
        method: [json.loads((report / method / "records" / "000000.json").read_text())["objects_placed"]]
        for method in ("3D", "RP-SI-RS", "SP-BL-SS")
    }
    assert placed["3D"] == placed["RP-SI-RS"] == placed["SP-BL-SS"] == [4]


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it)")
def test_the_report_renders_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    subprocess.run(
        [
            CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={tmp_path / 'profile'}", "--hide-scrollbars", "--window-size=1280,1200",
            f"--screenshot={shot}", (report / "report.html").as_uri(),
        ],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    page = cv2.imread(str(shot))
    assert page.shape[:2] == (1200, 1280)
    # the first tiles are the three methods' image 0 previews, 320 x 240 from the top-left corner
    for column, method in enumerate(("3D", "RP-SI-RS", "SP-BL-SS")):
        tile = page[0:240, 320 * column : 320 * (column + 1)].astype(float)
        preview = cv2.resize(cv2.imread(str(report / method / "previews" / "000000.jpg")), (320, 240))
        assert np.abs(tile - preview).mean() < 12, f"{method}'s preview is not where the report puts it"
    # below them the table and charts: dark text and the charts' red and green bars
    lower = page[500:, :]
    assert (lower.max(axis=2) < 80).sum() > 2000
    red = (lower[..., 2] > 150) & (lower[..., 1] < 80) & (lower[..., 0] < 80)
    assert red.sum() > 2000


def test_unknown_variant_is_one_line(capsys, tmp_path: Path) -> None:
    args = ["compare", "--scene", "demo_kitchen_0001", "--variants", "SP-BL-XX", "--out", str(tmp_path / "o")]
    code, _, err = run_cli(capsys, *args)
    assert code == 2 and err.count("\n") == 1 and "unknown 2D variant 'SP-BL-XX'" in err
    assert not (tmp_path / "o").exists()


def test_on_the_real_table_the_2d_baseline_violates_and_3d_does_not(
    realdata, renderer, tmp_path: Path
) -> None:
    scene = tabletop_scene(realdata, 0)
    geometry = analyse_scene(scene)
    variants = [parse_variant("RP-SI-RS"), parse_variant("SP-BL-SS")]
    plan = ComparisonPlan(images=3, per_image=4, seed=2)
    metrics = compare(scene, geometry, [soda_can(0), mug(1), bottle(2)], variants, plan, renderer, tmp_path)
    ours, random, best = metrics
    assert (ours.depth_order_violation_share, ours.support_violation_share) == (0.0, 0.0)
    assert random.support_violation_share > best.support_violation_share
    assert random.depth_order_violation_share > 0.05


@pytest.mark.slow
def test_the_comparison_uses_the_blend_and_the_overlap_cap_it_is_given(capsys, tmp_path: Path) -> None:
    """``--blend poisson`` changes the 3D images (not the 2D ones, whose blend is their variant's),
    and ``--max-overlap 0`` caps the 2D pastes too: no pasted object hides part of another."""
    base = ["compare", "--scene", "demo_kitchen_0001", "--images", "2", "--per-image", "6", "--seed", "4"]
    outs = {}
    for name, extra in {
        "feather": [],
        "poisson": ["--blend", "poisson"],
        "apart": ["--max-overlap", "0"],
    }.items():
        outs[name] = tmp_path / name
        code, _, err = run_cli(capsys, *base, *extra, "--out", str(outs[name]))
        assert code == 0, err
    image = "images/000000.png"
    assert (outs["feather"] / "3D" / image).read_bytes() != (outs["poisson"] / "3D" / image).read_bytes()
    assert (outs["feather"] / "SP-BL-SS" / image).read_bytes() == (
        outs["poisson"] / "SP-BL-SS" / image
    ).read_bytes()
    capped = json.loads((outs["apart"] / "SP-BL-SS" / "coco.json").read_text())["annotations"]
    assert capped and all(a["visib_fract"] == 1.0 for a in capped)
    default = json.loads((outs["feather"] / "SP-BL-SS" / "coco.json").read_text())["annotations"]
    assert any(a["visib_fract"] < 1.0 for a in default)  # the paper's 40% cap lets pastes overlap
