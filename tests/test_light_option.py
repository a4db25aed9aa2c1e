"""``--light``: the light objects are lit and shadowed by, from the command line and job files to
the records (see scene3d.light)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_objects, load_scene
from scene3d.pipeline import CompositeParams, Compositor

from tests_support import assert_refused_in_one_line, run_cli

pytestmark = pytest.mark.slow  # composites (see docs/testing.md)


def _composites(renderer, params: CompositeParams, images: int = 2):
    scene = load_scene("demo_kitchen_0001")
    compositor = Compositor(renderer, params)
    prepared = compositor.prepare(scene, analyse_scene(scene))
    assets = load_objects(["soda_can", "cereal_box"])
    return [compositor.make(prepared, assets, 4, np.random.default_rng([5, i])) for i in range(images)]


def test_no_light_is_no_shadow_and_a_direction_darkens_the_scene_beside_the_objects(renderer) -> None:
    none = _composites(renderer, CompositeParams(light="none"))
    no_shadow = _composites(renderer, CompositeParams(shadow=0.0))
    overhead = _composites(renderer, CompositeParams())
    directed = _composites(renderer, CompositeParams(light="150,40"))
    for a, b, c, d in zip(none, no_shadow, overhead, directed, strict=True):
        assert np.array_equal(a.rgb, b.rgb)  # no light: the images of no shadows, to the byte
        assert a.light.source == "asked: none"
        assert c.light is None  # the default overhead light is not recorded
        assert [p.pose.tobytes() for p in c.placements] == [p.pose.tobytes() for p in d.placements]
        background = d.instances == 0
        darker = background & (d.rgb.astype(int).sum(axis=2) < c.rgb.astype(int).sum(axis=2) - 30)
        assert darker.sum() > 200, "the directional light casts shadows on the scene"
        assert d.light.source == "asked: 150,40" and d.light.kind == "directional"


def test_the_records_and_summary_say_which_light_was_used(capsys, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["place", "--scene", "demo_kitchen_0001", "--assets", "soda_can", "--images", "2"]
    code, _, err = run_cli(capsys, *args, "--light", "auto", "--no-compare", "--out", str(out))
    assert code == 0, err
    records = [json.loads(p.read_text()) for p in sorted((out / "records").iterdir())]
    light = records[0]["light"]
    assert light["kind"] in ("directional", "overhead")
    assert light["source"].startswith(("estimated from the frame's shadows", "overhead: "))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["light"] == {
        "asked": "auto",
        "images_by_kind": {light["kind"]: 2},
        "per_scene": {"demo_kitchen_0001": light["source"]},
    }
    assert json.loads((out / "job.json").read_text())["config"]["composite"]["light"] == "auto"


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("sideways", "unknown light 'sideways'"),
        ("30,5", "elevation 5 is outside 10-90"),
        ("30,90.0000001", "elevation 90.0000001 is outside"),
        ("400,45", "azimuth 400 is outside -360 to 360"),
        ("3" * 5000 + ",45", "333...333"),  # an excerpt of the value, not 5000 digits
        ("30,nan", "must be finite"),
        ("30", "unknown light '30'"),
    ],
)
def test_a_light_that_is_no_light_is_refused_in_one_line(capsys, tmp_path: Path, value, problem) -> None:
    def case(tmp: Path):
        args = ["place", "--scene", "demo_kitchen_0001", "--light", value, "--out", str(tmp / "out")]
        return args, "light", problem

    assert_refused_in_one_line(capsys, tmp_path, case)


def test_a_job_file_light_of_the_wrong_type_is_refused(capsys, tmp_path: Path) -> None:
    def case(tmp: Path):
        job = tmp / "job.json"
        job.write_text(json.dumps({"scenes": ["demo_kitchen_0001"], "composite": {"light": 30}}))
        return ["generate", "--config", str(job), "--out", str(tmp / "out")], "composite.light", "job.json"

    assert_refused_in_one_line(capsys, tmp_path, case)
