"""Occlusion on request: ``--visibility LOW-HIGH`` puts every object's visible fraction in the range,
by where it stands (behind the scene's furniture, behind other objects, at the image border),
every object still resting on a support surface."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from scene3d.errors import InputError
from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_objects, load_scene
from scene3d.jobs.generate import make_config
from scene3d.pipeline import CompositeParams, Compositor

from conftest import tabletop_scene
from tests_support import run_cli

pytestmark = pytest.mark.slow  # composites with rendered candidates (see docs/testing.md)
ASKED = (0.3, 0.7)


def lowest_above_surface_m(composite, geometry) -> list[float]:
    """Per placed object, how far its lowest hull vertex lies above its support plane (metres)."""
    heights = []
    for placement in composite.placements:
        surface = geometry.targets[placement.surface_index]
        hull = placement.asset.hull_vertices
        points = hull @ placement.pose[:3, :3].T + placement.pose[:3, 3]
        heights.append(float(np.min(surface.height_m(points))))
    return heights


def composites_in_range(scene, assets, renderer, images: int, count: int) -> list:
    geometry = analyse_scene(scene)
    compositor = Compositor(renderer, CompositeParams(visibility=ASKED))
    prepared = compositor.prepare(scene, geometry)
    made = [compositor.make(prepared, assets, count, np.random.default_rng([5, i])) for i in range(images)]
    return geometry, made


def test_on_the_demo_kitchen_every_object_is_as_visible_as_asked_and_supported(renderer) -> None:
    scene = load_scene("demo_kitchen_0001")
    assets = load_objects(["soda_can", "mug", "cereal_box", "bowl", "bottle"])
    geometry, made = composites_in_range(scene, assets, renderer, images=4, count=4)
    annotations = [a for c in made for a in c.annotations]
    placed = sum(len(c.placements) for c in made)
    assert placed >= 12 and len(annotations) == placed  # nearly all placed, every one visible
    inside = [ASKED[0] <= a.visib_fract <= ASKED[1] for a in annotations]
    assert sum(inside) >= 0.9 * len(inside)
    heights = [h for c in made for h in lowest_above_surface_m(c, geometry)]
    assert max(abs(h) for h in heights) < 0.01  # resting on a surface, not floating or sunk
    hidden_by_scene = [a for a in annotations if a.truncation == 0.0]
    assert hidden_by_scene, "some objects are hidden by the kitchen itself, not only cut by the border"


def test_on_a_real_table_the_objects_are_as_visible_as_asked(realdata, renderer) -> None:
    scene = tabletop_scene(realdata, 0)
    geometry, made = composites_in_range(scene, load_objects(["soda_can", "mug", "bottle"]), renderer, 3, 3)
    annotations = [a for c in made for a in c.annotations]
    assert len(annotations) >= 5
    assert all(ASKED[0] <= a.visib_fract <= ASKED[1] for a in annotations)
    assert max(abs(h) for c in made for h in lowest_above_surface_m(c, geometry)) < 0.01


def test_place_reports_the_histogram_reached_against_the_range_asked(capsys, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["place", "--scene", "demo_kitchen_0001", "--images", "2", "--per-image", "3"]
    code, printed, _ = run_cli(capsys, *args, "--visibility", "0.3-0.7", "--no-compare", "--out", str(out))
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())["visibility"]
    coco = json.loads((out / "coco.json").read_text())
    fractions = [a["visib_fract"] for a in coco["annotations"]]
    assert summary["asked"] == [0.3, 0.7] and summary["objects"] == len(fractions) > 0
    assert sum(summary["histogram"].values()) == len(fractions)
    assert summary["in_range"] == sum(0.3 <= f <= 0.7 for f in fractions)
    assert set(summary["histogram"]) == {f"{t / 10:.1f}-{(t + 1) / 10:.1f}" for t in range(10)}
    assert summary["histogram"]["0.8-0.9"] == summary["histogram"]["0.9-1.0"] == 0
    assert f"{summary['in_range']} of {len(fractions)} objects in 0.3-0.7" in printed
    plain = tmp_path / "plain"
    assert run_cli(capsys, *args, "--no-compare", "--out", str(plain))[0] == 0
    assert "visibility" not in json.loads((plain / "summary.json").read_text())


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"visibility": [0.7, 0.3]}, "composite.visibility: needs 0 < LOW <= HIGH <= 1, got 0.7-0.3"),
        ({"visibility": [0.0, 0.5]}, "composite.visibility: needs 0 < LOW"),
        ({"visibility": [0.3, 1.5]}, "composite.visibility: must be between 0 and 1, got 1.5"),
        ({"visibility": [0.05, 0.5]}, "LOW 0.05 is below min_visible 0.1"),
        ({"visibility": "0.3-0.7"}, "composite.visibility: expected a list of 2 values"),
    ],
)
def test_a_range_that_cannot_be_asked_is_one_line(values: dict, message: str) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        make_config({"scenes": ["demo_kitchen_0001"], "composite": values}, "job.yaml")


def test_the_command_line_range_is_checked_before_anything_runs(capsys, tmp_path: Path) -> None:
    for text, problem in (
        ("0.7-0.3", "LOW is above HIGH"),
        ("0.3", "expected LOW-HIGH"),
        ("a-b", "expected"),
    ):
        code, _, err = run_cli(
            capsys,
            "place",
            "--scene",
            "demo_kitchen_0001",
            "--visibility",
            text,
            "--out",
            str(tmp_path / "o"),
        )
        assert code == 2 and err.count("\n") == 1 and problem in err
    assert not (tmp_path / "o").exists()
    assert make_config(
        {"scenes": ["x"], "composite": {"visibility": [0.05, 0.5], "min_visible": 0.05}}, "job.yaml"
    ).composite.visibility == (0.05, 0.5)
