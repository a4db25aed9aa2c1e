"""scene3d generate: the same bytes for any worker count and after a SIGKILL and --resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from scene3d.io.folder import write_scene_folder
from scene3d.jobs.generate import Execution, JobConfig, generate
from scene3d.scene import Scene

from raycast import box, raycast
from scenes import NYU, camera_pose
from tests_support import assert_same_tree, run_cli

JOB = JobConfig(
    scenes=("demo_kitchen_0001", "demo_office_0001"),
    assets=("soda_can", "mug", "cereal_box"),
    images=5,
    per_image=3,
    seed=11,
    formats=("coco", "yolo", "voc", "bop"),
)

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gen") / "one"
    generate(JOB, out, Execution(1))
    return out


def test_two_workers_write_the_same_bytes_as_one(one_worker: Path, tmp_path: Path) -> None:
    out = tmp_path / "two"
    generate(JOB, out, Execution(2))
    assert_same_tree(one_worker, out)


def test_manifest_and_summary_describe_the_dataset(one_worker: Path) -> None:
    manifest = json.loads((one_worker / "manifest.json").read_text())
    summary = json.loads((one_worker / "summary.json").read_text())
    coco = json.loads((one_worker / "coco.json").read_text())
    assert manifest["config"] == JOB.to_json()
    assert [image["seed"] for image in manifest["images"]] == [[11, i] for i in range(5)]
    # round robin over the usable scenes
    assert [image["scene_id"] for image in manifest["images"]] == [JOB.scenes[i % 2] for i in range(5)]
    assert summary["images"] == len(coco["images"]) == 5
    assert summary["instances"] == len(coco["annotations"]) == sum(summary["instances_per_category"].values())
    assert summary["images_per_scene"] == {"demo_kitchen_0001": 3, "demo_office_0001": 2}
    assert summary["scenes_skipped"] == {}


def wall_only_scene(folder: Path) -> Path:
    """A frame that sees nothing but a wall: no support surface."""
    wall = box((-3, 2.0, -1), (3, 2.1, 3))
    hits = raycast(NYU, [wall], camera_pose((0, 0, 1), 0.0))
    scene = Scene("bare_wall", np.full((480, 640, 3), 90, np.uint8), hits.depth_m, NYU)
    write_scene_folder(scene, folder)
    return folder


def test_a_scene_without_support_is_skipped_with_its_reason(tmp_path: Path) -> None:
    wall = wall_only_scene(tmp_path / "wall")
    config = JobConfig(scenes=(str(wall), "demo_shelf_0001"), images=2, per_image=2)
    summary = generate(config, tmp_path / "out")
    assert summary["images_per_scene"] == {"demo_shelf_0001": 2}
    assert list(summary["scenes_skipped"]) == ["bare_wall"]
    assert (
        "gravity could not be estimated" in summary["scenes_skipped"]["bare_wall"]
    )  # a wall 2 m ahead is no desk below


def test_only_unusable_scenes_is_an_error_and_writes_nothing(tmp_path: Path, capsys) -> None:
    wall = wall_only_scene(tmp_path / "wall")
    code, _, err = run_cli(capsys, "generate", "--scenes", str(wall), "--out", str(tmp_path / "out"))
    assert code == 2
    assert err.count("\n") == 1 and f"{wall}: gravity could not be estimated" in err
    assert not (tmp_path / "out").exists()


def test_yaml_config_and_command_line_overrides(tmp_path: Path, capsys) -> None:
    config = tmp_path / "job.yaml"
    config.write_text(
        "scenes: [demo_shelf_0001]\nassets: bottle\nimages: 2\nper_image: 2\nseed: 4\n"
        "composite:\n  blend: poisson\n  shadow: 0.2\n  placement:\n    upright: 1.0\n"
    )
    out = tmp_path / "out"
    code, printed, _ = run_cli(
        capsys, "generate", "--config", str(config), "--images", "1", "--shadow", "0", "--out", str(out)
    )
    assert code == 0 and "wrote 1 composite(s)" in printed
    job = json.loads((out / "manifest.json").read_text())["config"]
    assert (job["images"], job["seed"], job["assets"], job["per_image"]) == (1, 4, ["bottle"], 2)
    composite = job["composite"]  # the file's nested values kept, the flag's set over them
    assert (composite["blend"], composite["shadow"], composite["placement"]["upright"]) == ("poisson", 0, 1)
    assert composite["colour_match"] == 0.3  # a default the file did not name


@pytest.mark.parametrize(
    ("text", "flag", "message"),
    [
        ("seed: abc\n", ["--seed", "3"], "seed: expected an integer, got 'abc'"),
        ("composite:\n  antialias: 'yes'\n", ["--antialias"], "composite.antialias: expected"),
        ("composite:\n  sensor_depth: 'no'\n", ["--no-sensor-depth"], "composite.sensor_depth: expected"),
    ],
)
def test_a_bad_config_value_is_refused_even_where_a_flag_overrides_it(
    tmp_path: Path, capsys, text: str, flag: list[str], message: str
) -> None:
    config = tmp_path / "job.yaml"
    config.write_text("scenes: [demo_shelf_0001]\n" + text)
    code, _, err = run_cli(capsys, "generate", "--config", str(config), *flag, "--out", str(tmp_path / "out"))
    assert code == 2
    assert err.count("\n") == 1 and message in err and str(config) in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("scenes: [demo_shelf_0001]\nimagess: 3\n", "unknown key(s) imagess"),
        ("scenes: [demo_shelf_0001]\nimages: many\n", "images: expected an integer, got 'many'"),
        (
            "scenes: [demo_shelf_0001]\ncomposite: {placement: {upright: 1.5}}\n",
            "composite.placement.upright: must be between 0 and 1, got 1.5",
        ),
        ("scenes: [demo_shelf_0001]\nupright: 0.5\n", "upright: is now composite.placement.upright"),
        ("scenes: [demo_shelf_0001]\nobjects_per_image: 2\n", "objects_per_image: is now per_image"),
        ("scenes: [demo_shelf_0001]\ncomposite: {blend: smudge}\n", "composite.blend: unknown value"),
        ("scenes: [demo_shelf_0001]\ncomposite: {shadows: 0.2}\n", "unknown key(s) composite.shadows"),
        ("scenes: [demo_shelf_0001]\ncomposite: 3\n", "composite: expected a mapping, got 3"),
        ("scenes: [demo_shelf_0001]\nformats: [coco, kitti]\n", "unknown format(s) kitti"),
        ("- just\n- a list\n", "must be a mapping of job settings"),
        ("scenes: [demo_shelf_0001\n", "not valid YAML"),
        ("images: 3\n", "scenes: no scene given"),
        ("scenes: [no_such_scene_9]\n", "no_such_scene_9"),
    ],
)
def test_bad_config_files_get_one_line(tmp_path: Path, capsys, text: str, message: str) -> None:
    config = tmp_path / "job.yaml"
    config.write_text(text)
    code, _, err = run_cli(capsys, "generate", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 2
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_an_unfinished_job_needs_resume_and_the_same_config(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    args = ["generate", "--scenes", "demo_shelf_0001", "--images", "2", "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    (out / "manifest.json").unlink()
    code, _, err = run_cli(capsys, *args)
    assert code == 2 and "pass --resume to finish it" in err
    code, _, err = run_cli(capsys, *args, "--seed", "5", "--resume")
    assert code == 2 and "different config" in err
    assert run_cli(capsys, *args, "--resume")[0] == 0
    assert (out / "manifest.json").is_file()


def command(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "scene3d", "generate",
        "--scenes", ",".join(JOB.scenes), "--assets", ",".join(JOB.assets),
        "--images", str(JOB.images), "--per-image", str(JOB.per_image), "--seed", str(JOB.seed),
        "--formats", ",".join(JOB.formats), "--out", str(out), *extra,
    ]  # fmt: skip


@pytest.mark.parametrize("workers", ["1", "2"])
def test_sigkill_then_resume_gives_the_uninterrupted_bytes(
    one_worker: Path, tmp_path: Path, workers: str
) -> None:
    out = tmp_path / "killed"
    process = subprocess.Popen(
        command(out, "--workers", workers), start_new_session=True, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    while len(list((out / "records").glob("*.json"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    done = len(list((out / "records").glob("*.json")))
    assert 2 <= done < JOB.images, "the kill must land mid-run"
    assert not (out / "manifest.json").exists()
    finished = subprocess.run(command(out, "--resume"), capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    assert_same_tree(one_worker, out)


def test_a_2d_baseline_dataset_is_generated_the_same_way(tmp_path: Path) -> None:
    from pycocotools.coco import COCO

    job = JobConfig(scenes=("demo_kitchen_0001",), assets=("soda_can", "bottle"), images=3, method="SP-BL-SS")
    summary = generate(job, tmp_path / "a")
    generate(job, tmp_path / "b", Execution(2))
    assert_same_tree(tmp_path / "a", tmp_path / "b")
    assert summary["images"] == 3 and summary["objects_placed"] == 12
    coco = COCO(str(tmp_path / "a" / "coco.json"))
    assert len(coco.getAnnIds()) == summary["instances"] > 0
    for annotation in coco.loadAnns(coco.getAnnIds()):
        # the paper's boxes: the pasted mask's, which holds any part a later object covers
        x, y, w, h = annotation["bbox"]
        ax, ay, aw, ah = annotation["amodal_bbox"]
        assert (x, y, w, h) == (ax, ay, aw, ah)
