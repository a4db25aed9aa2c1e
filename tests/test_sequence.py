"""Objects inserted across an RGB-D video: one world, every frame rendered from its pose, tracks."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools.coco import COCO
from scipy.spatial.transform import Rotation

from scene3d.camera import Intrinsics
from scene3d.errors import InputError
from scene3d.io.catalog import load_objects
from scene3d.io.images import encode_png, read_image
from scene3d.io.sequences import (
    quaternion_pose,
    read_log_trajectory,
    read_sequence,
    read_tum_groundtruth,
    write_sequence_folder,
)
from scene3d.io.tum import PRIMESENSE_DEFAULT
from scene3d.jobs.sequence import SequenceConfig, pose_errors, run_sequence
from scene3d.pipeline import CompositeParams, Compositor
from scene3d.synth.demo_rooms import kitchen_spec
from scene3d.synth.rooms import OBJECT, CameraPose, Part, build_raycaster, camera_path, cast
from scene3d.synth.video import room_video
from scene3d.world import (
    FrameInMemory,
    PreparedSequence,
    Sequence,
    WorldObject,
    analyse_sequence,
    frame_composite,
    odometry_poses,
    place_in_world,
    sequence_look,
    with_poses,
)

from tests_support import run_cli

HALF_NYU = Intrinsics(259.43, 259.735, 162.79, 126.87, 320, 240)
PATH = camera_path(
    CameraPose((1.15, 0.45, 1.45), 28.0, 14.0, 0.0), CameraPose((2.45, 0.45, 1.45), 28.0, -14.0, 0.0), 30
)

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)
BEHIND_THE_JAR = (1.58, 1.84)  # the kitchen island's jar stands at (1.6, 1.67): a can behind it


@pytest.fixture(scope="module")
def kitchen_video() -> tuple[list, np.ndarray]:
    return room_video(kitchen_spec(), PATH, HALF_NYU, sensor=False)


def test_trajectory_files_are_read_as_distributed(tmp_path: Path) -> None:
    pose = quaternion_pose([1.0, 2.0, 3.0, 0.0, 0.0, np.sin(np.pi / 8), np.cos(np.pi / 8)])
    np.testing.assert_allclose(
        pose[:3, :3] @ [1.0, 0.0, 0.0], [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0], atol=1e-12
    )
    (tmp_path / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n0.5 1 2 3 0 0 0 1\n")
    times, poses = read_tum_groundtruth(tmp_path / "groundtruth.txt")
    assert times.tolist() == [0.5] and poses[0][:3, 3].tolist() == [1.0, 2.0, 3.0]
    (tmp_path / "bad.log").write_text("0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n")
    with pytest.raises(InputError, match="groups of 5 lines"):
        read_log_trajectory(tmp_path / "bad.log")
    (tmp_path / "scaled.log").write_text("0 0 1\n2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(InputError, match="not a rotation"):
        read_log_trajectory(tmp_path / "scaled.log")


def test_the_icl_sequence_is_read_with_its_trajectory(realdata) -> None:
    files = read_sequence(realdata / "sequences" / "icl_livingroom")
    assert len(files.frames) == 5 and files.poses.shape == (5, 4, 4)
    assert files.pose_source == "given (trajectory.log)"
    scene = files.frames[2].load()
    assert scene.intrinsics.fx == 525.0 and 0.1 < (~scene.valid_depth).mean() < 0.16


def test_a_synthetic_walk_keeps_world_poses_tracks_and_ray_cast_masks(kitchen_video) -> None:
    frames, poses = kitchen_video
    sequence = Sequence("kitchen_walk", tuple(FrameInMemory(f) for f in frames), poses, "ground truth")
    world = analyse_sequence(sequence, keyframe_step=6)
    island = next(i for i, s in enumerate(world.targets) if abs(-s.offset_m - 0.9) < 0.01)
    assets = load_objects(["soda_can_0", "mug_1", "bottle_0"])
    placed = place_in_world(world, sequence, assets, 3, np.random.default_rng(5))
    surface = world.targets[island]
    base = np.array([*BEHIND_THE_JAR, 0.9])
    pose = np.eye(4)
    pose[:3, 3] = base
    can = assets[0]
    hidden = WorldObject(can, pose, island, surface.to_plane_uv(base), can.footprint_radius_m, can.height_m)
    objects = [*placed, hidden]
    assert len(objects) == 4
    params = CompositeParams()
    from scene3d.render import PyrenderRenderer

    renderer = PyrenderRenderer()
    try:
        look = sequence_look(sequence, world, objects, renderer, params)
        room = kitchen_spec().parts
        meshes = [o.asset.mesh.copy().apply_transform(o.world_from_object) for o in objects]
        parts = [
            *room,
            *(
                Part(f"o{i}", OBJECT, "x", m.vertices.astype(np.float32), m.faces.astype(np.uint32))
                for i, m in enumerate(meshes)
            ),
        ]
        raycaster = build_raycaster(parts)
        hidden_seen = []
        for index in range(len(frames)):
            video = PreparedSequence(sequence, world, objects, look)
            composite, residuals = frame_composite(
                video, index, Compositor(renderer, params), np.random.default_rng(index)
            )
            directions = HALF_NYU.pixel_rays().reshape(-1, 3) @ poses[index][:3, :3].T
            first = cast(raycaster, poses[index][:3, 3], directions).part.reshape(240, 320) - len(room)
            by_track = {a.instance_id: a for a in composite.annotations}
            for number, item in enumerate(objects, start=1):
                truth = first == number - 1
                annotation = by_track.get(number)
                if annotation is None:
                    assert truth.sum() <= 3  # absent only where the ray cast sees (next to) nothing of it
                    continue
                assert annotation.asset_name == item.asset.name  # the same track, the same object
                union = (annotation.mask | truth).sum()
                if union >= 30:
                    assert (annotation.mask & truth).sum() / union >= 0.99, (index, number)
                world_pose = poses[index] @ np.vstack(
                    [np.column_stack([annotation.rotation, annotation.translation_m]), [0, 0, 0, 1]]
                )
                np.testing.assert_allclose(world_pose, item.world_from_object, atol=1e-9)
            hidden_seen.append(len(objects) in by_track and by_track[len(objects)].visib_fract >= 0.1)
            assert all(r is None or abs(r) < 0.002 for r in residuals), (
                index,
                residuals,
            )  # exact poses: no drift
        assert any(hidden_seen) and not all(hidden_seen)  # the jar hides the can from part of the walk
    finally:
        renderer.close()


def test_odometry_poses_are_measured_against_the_path() -> None:
    frames, poses = room_video(
        kitchen_spec(), PATH[:10], HALF_NYU, sensor=True
    )  # the sensor's noise and holes
    estimated = odometry_poses([FrameInMemory(f) for f in frames])
    errors = pose_errors(estimated, poses)
    assert errors["translation_m"][0] == 0.0
    assert 0.0 < errors["max_translation_m"] < 0.02 and errors["max_rotation_deg"] < 1.0


def test_poses_that_disagree_with_the_depth_are_refused(kitchen_video) -> None:
    frames, poses = kitchen_video
    swapped = poses[[0, 20, 2]]
    with pytest.raises(InputError, match="the poses disagree with the depth"):
        with_poses([FrameInMemory(f) for f in frames[:3]], swapped, "walk")


def files_digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_a_sequence_folder_gives_the_same_bytes_with_one_and_two_workers(
    kitchen_video, tmp_path: Path
) -> None:
    frames, poses = kitchen_video
    write_sequence_folder("kitchen_walk", frames[:8], poses[:8], tmp_path / "walk")
    config = SequenceConfig(str(tmp_path / "walk"), assets=("soda_can", "mug"), per_image=3, keyframe_step=4)
    one = run_sequence(config, tmp_path / "one", workers=1)
    two = run_sequence(config, tmp_path / "two", workers=2)
    assert one == two and files_digest(tmp_path / "one") == files_digest(tmp_path / "two")
    coco = COCO(str(tmp_path / "one" / "coco.json"))
    assert len(coco.getImgIds()) == 8 and coco.dataset["videos"][0]["length"] == 8
    tracks = {a["track_id"] for a in coco.dataset["annotations"]}
    assert tracks == {t["id"] for t in coco.dataset["tracks"]} and len(tracks) == one["objects_placed"]
    mot = (tmp_path / "one" / "mot" / "gt.txt").read_text().splitlines()
    assert len(mot) == len(coco.dataset["annotations"])
    assert (tmp_path / "one" / "preview.mp4").stat().st_size > 1000
    scene_camera = json.loads(
        (tmp_path / "one" / "bop" / "train" / "000000" / "scene_camera.json").read_text()
    )
    assert set(scene_camera["3"]) == {"cam_K", "depth_scale", "cam_R_w2c", "cam_t_w2c"}


def test_a_sequence_composites_with_the_settings_place_takes(kitchen_video, tmp_path: Path, capsys) -> None:
    """``--blend poisson --shadow 0`` change a sequence's pixels as they change place's, and
    nothing of where the objects stand or what is annotated."""
    frames, poses = kitchen_video
    walk = tmp_path / "walk"
    write_sequence_folder("kitchen_walk", frames[:4], poses[:4], walk)
    base = ["sequence", "--scene", str(walk), "--assets", "soda_can,mug", "--per-image", "3"]
    base += ["--keyframe-step", "3", "--no-previews"]
    assert run_cli(capsys, *base, "--out", str(tmp_path / "plain"))[0] == 0
    assert (
        run_cli(capsys, *base, "--blend", "poisson", "--shadow", "0", "--out", str(tmp_path / "set"))[0] == 0
    )
    plain, changed = tmp_path / "plain", tmp_path / "set"
    assert (plain / "coco.json").read_bytes() == (changed / "coco.json").read_bytes()
    config = json.loads((changed / "manifest.json").read_text())["config"]["composite"]
    assert (config["blend"], config["shadow"]) == ("poisson", 0.0)
    annotated = {a["image_id"] for a in json.loads((plain / "coco.json").read_text())["annotations"]}
    images = sorted((plain / "images").iterdir())
    assert annotated and len(images) == 4
    for index, image in enumerate(images):
        same = image.read_bytes() == (changed / "images" / image.name).read_bytes()
        assert same == (index not in annotated), image.name


def test_a_sequence_is_lit_by_one_light_fixed_in_its_world(realdata, tmp_path: Path, capsys) -> None:
    """``--light auto`` on the ICL living room reads the window's light from the first keyframe's
    shadows and keeps it in the world: every frame's objects cast shadows along it (pixels beside
    them darker than under the overhead light), annotations unchanged, the light recorded."""
    folder = str(realdata / "sequences" / "icl_livingroom")
    base = [
        "sequence",
        "--scene",
        folder,
        "--assets",
        "soda_can,mug,bottle",
        "--per-image",
        "4",
        "--seed",
        "1",
    ]
    base += ["--no-previews"]
    assert run_cli(capsys, *base, "--out", str(tmp_path / "overhead"))[0] == 0
    assert run_cli(capsys, *base, "--light", "auto", "--out", str(tmp_path / "auto"))[0] == 0
    overhead, auto = tmp_path / "overhead", tmp_path / "auto"
    assert (overhead / "coco.json").read_bytes() == (auto / "coco.json").read_bytes()
    light = json.loads((auto / "summary.json").read_text())["light"]
    assert light["kind"] == "directional" and light["source"].startswith("estimated"), light
    assert 0.1 <= light["darkness"] <= 0.8
    records = [json.loads(p.read_text())["light"] for p in sorted((auto / "records").iterdir())]
    assert len({json.dumps(r["source"]) for r in records}) == 1 and len(records) == 5
    for name in sorted(p.name for p in (overhead / "images").iterdir()):
        plain = read_image(overhead / "images" / name).astype(int).sum(axis=2)
        lit = read_image(auto / "images" / name).astype(int).sum(axis=2)
        background = read_image(auto / "instances" / name) == 0
        assert np.count_nonzero(background & (lit < plain - 30)) > 100, name  # cast shadows in every frame


def test_occlusion_on_request_in_a_sequence_holds_on_its_first_keyframe(realdata, tmp_path: Path) -> None:
    """``--visibility`` in a video: objects stood where the first keyframe shows each 30-70%,
    hidden by the room or by one another, still resting on the floor in every frame."""
    folder = str(realdata / "sequences" / "icl_livingroom")
    params = CompositeParams(visibility=(0.3, 0.7))
    config = SequenceConfig(
        folder, assets=("soda_can", "mug", "bottle"), per_image=5, seed=1, previews=False, composite=params
    )
    summary = run_sequence(config, tmp_path / "icl")
    reached = summary["visibility"]
    assert summary["objects_placed"] >= 1 and reached["objects"] == summary["objects_placed"]
    assert reached["measured_on_frame"] == 0 and reached["in_range_share"] >= 0.9
    coco = json.loads((tmp_path / "icl" / "coco.json").read_text())
    first = [a["visib_fract"] for a in coco["annotations"] if a["image_id"] == 0]
    assert first and all(0.3 <= f <= 0.7 for f in first)
    drift = json.loads((tmp_path / "icl" / "drift.json").read_text())
    measured = [v for frame in drift["base_residual_m"] for v in frame if v is not None]
    assert measured and max(abs(v) for v in measured) < 0.01  # every base within 1 cm of the floor


def test_objects_on_the_real_icl_floor_stay_on_it_in_every_frame(realdata, tmp_path: Path) -> None:
    folder = str(realdata / "sequences" / "icl_livingroom")
    config = SequenceConfig(
        folder, assets=("soda_can", "mug", "bottle"), per_image=4, keyframe_step=2, previews=False
    )
    summary = run_sequence(config, tmp_path / "icl")
    assert summary["frames"] == 5 and summary["objects_placed"] == 4
    drift = json.loads((tmp_path / "icl" / "drift.json").read_text())
    measured = [v for frame in drift["base_residual_m"] for v in frame if v is not None]
    assert len(measured) >= 15 and max(abs(v) for v in measured) < 0.01  # within 1 cm of each frame's floor
    # the projections move with the camera as the poses say
    coco = json.loads((tmp_path / "icl" / "coco.json").read_text())
    files = read_sequence(realdata / "sequences" / "icl_livingroom")
    k = files.frames[0].load().intrinsics
    for annotation in coco["annotations"]:
        t_world = files.poses[annotation["image_id"]] @ np.append(annotation["pose"]["t_m"], 1.0)
        camera = np.linalg.inv(files.poses[annotation["image_id"]]) @ t_world
        u, v = k.project(camera[None, :3])[0]
        x, y, w, h = annotation["amodal_bbox"]
        assert x - 1 <= u <= x + w and y <= v <= y + h + 2  # the base centre projects into the object's box


def test_the_sequence_command_with_odometry_reports_drift_and_pose_error(
    realdata, tmp_path: Path, capsys
) -> None:

    folder = realdata / "sequences" / "icl_livingroom"
    options = [
        "--assets",
        "soda_can",
        "--per-image",
        "2",
        "--keyframe-step",
        "2",
        "--odometry",
        "--no-previews",
    ]
    code, printed, _ = run_cli(
        capsys, "sequence", "--scene", str(folder), "--out", str(tmp_path / "odo"), *options
    )
    assert code == 0 and "poses odometry" in printed and "odometry against the trajectory" in printed
    summary = json.loads((tmp_path / "odo" / "summary.json").read_text())
    error = summary["pose_error_against_the_trajectory"]
    assert len(error["translation_m"]) == 5 and error["max_translation_m"] < 0.02
    assert summary["base_residual_m"]["max"] < 0.01
    code, _, err = run_cli(
        capsys, "sequence", "--scene", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")
    )
    assert code == 2 and err.count("\n") == 1 and "no such sequence folder" in err


# --- a trajectory is used whatever its name (--trajectory poses.txt), or refused naming why ---

WORLD_SHIFT = quaternion_pose([0.4, -0.2, 0.1, 0.0, 0.0, np.sin(0.15), np.cos(0.15)])
"""Another world frame: the same relative motion, so the poses still agree with the depth."""


def write_log(path: Path, poses: np.ndarray) -> Path:
    """``poses`` as a Redwood/ICL .log trajectory (``i j n`` then the 4x4 matrix)."""
    lines = []
    for index, pose in enumerate(poses):
        lines.append(f"{index} {index} {index + 1}")
        lines.extend(" ".join(repr(float(v)) for v in row) for row in pose)
    path.write_text("\n".join(lines) + "\n")
    return path


def redwood_folder(folder: Path, frames: list, poses: np.ndarray) -> Path:
    """A Redwood/ICL-style folder of ``frames`` (colour PNG, millimetre depth) with its own
    ``trajectory.log`` of ``poses``."""
    for index, scene in enumerate(frames):
        for name, image in (
            ("color", scene.rgb),
            ("depth", np.round(scene.depth_m.astype(np.float64) * 1000).astype(np.uint16)),
        ):
            (folder / name).mkdir(parents=True, exist_ok=True)
            (folder / name / f"{index:05d}.png").write_bytes(encode_png(image))
    write_log(folder / "trajectory.log", poses)
    return folder


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory) -> tuple[Path, np.ndarray]:
    """A 3-frame Redwood-style folder of the synthetic kitchen (its trajectory.log: the true path)."""
    frames, poses = room_video(kitchen_spec(), PATH[:3], PRIMESENSE_DEFAULT, sensor=False)
    return redwood_folder(tmp_path_factory.mktemp("walk") / "walk", frames, poses), poses


def test_a_trajectory_not_named_log_is_used_not_the_folders_own(short_walk, tmp_path: Path, capsys) -> None:

    folder, poses = short_walk
    given = write_log(tmp_path / "poses.txt", WORLD_SHIFT @ poses)
    files = read_sequence(folder, given)
    np.testing.assert_allclose(files.poses, WORLD_SHIFT @ poses, atol=1e-12)
    assert files.pose_source == f"given ({given})"
    code, printed, err = run_cli(
        capsys, "sequence", "--scene", str(folder), "--trajectory", str(given), "--out",
        str(tmp_path / "out"), "--assets", "soda_can", "--per-image", "2", "--keyframe-step", "2",
        "--no-previews", "--camera", "default",
    )  # fmt: skip
    assert code == 0, err
    assert f"poses given ({given})" in printed and "trajectory.log" not in printed
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["pose_source"] == f"given ({given})"
    cameras = json.loads((tmp_path / "out" / "bop" / "train" / "000000" / "scene_camera.json").read_text())
    for index, pose in enumerate(WORLD_SHIFT @ poses):
        camera_from_world = np.linalg.inv(pose)
        np.testing.assert_allclose(
            np.reshape(cameras[str(index)]["cam_R_w2c"], (3, 3)), camera_from_world[:3, :3], atol=1e-6
        )
        np.testing.assert_allclose(
            cameras[str(index)]["cam_t_w2c"], camera_from_world[:3, 3] * 1000, atol=1e-3
        )


def test_a_tum_trajectory_on_a_redwood_folder_gives_one_pose_per_frame(short_walk, tmp_path: Path) -> None:
    folder, poses = short_walk
    lines = []
    for index, pose in enumerate(poses):
        values = [*pose[:3, 3].tolist(), *Rotation.from_matrix(pose[:3, :3]).as_quat().tolist()]
        lines.append(f"{index * 0.1:.1f} " + " ".join(map(repr, values)))
    given = tmp_path / "walk.tum"
    given.write_text("# timestamp tx ty tz qx qy qz qw\n" + "\n".join(lines) + "\n")
    files = read_sequence(folder, given)
    np.testing.assert_allclose(files.poses, poses, atol=1e-9)
    assert files.pose_source == f"given ({given})"


@pytest.mark.parametrize(
    "content, reason",
    [
        ("hello world\n", "neither a Redwood/ICL .log trajectory"),
        ("1 2 3 4\n1 0 0 0\n", "neither a Redwood/ICL .log trajectory"),
        ("", "has no poses"),
        (
            "0.1 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n0.3 2 0 0 0 0 0 1\n",
            "line 2: timestamp 0.1 repeats line 1's",
        ),
        (
            "0.2 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n0.3 2 0 0 0 0 0 1\n",
            "line 2: timestamp 0.1 is earlier than",
        ),
    ],
    ids=["words", "four-numbers", "empty", "repeated-timestamp", "earlier-timestamp"],
)
def test_a_trajectory_that_is_no_trajectory_is_one_line(
    short_walk, tmp_path: Path, capsys, content: str, reason: str
) -> None:

    folder, _ = short_walk
    given = tmp_path / "poses.txt"
    given.write_text(content)
    code, _, err = run_cli(
        capsys, "sequence", "--scene", str(folder), "--trajectory", str(given), "--out", str(tmp_path / "out")
    )
    assert code == 2 and err.count("\n") == 1 and reason in err
    assert err.startswith(f"scene3d: error: {given}: ")
    assert not (tmp_path / "out").exists()


def test_repeated_tum_timestamps_are_refused_naming_the_line(tmp_path: Path) -> None:
    (tmp_path / "groundtruth.txt").write_text(
        "# t tx ty tz qx qy qz qw\n1.0 0 0 0 0 0 0 1\n1.0 1 0 0 0 0 0 1\n"
    )
    with pytest.raises(InputError, match=r"line 3: timestamp 1.0 repeats line 2's"):
        read_tum_groundtruth(tmp_path / "groundtruth.txt")


def test_the_icl_sequence_takes_a_trajectory_named_otherwise(realdata, tmp_path: Path) -> None:
    folder = realdata / "sequences" / "icl_livingroom"
    own = read_log_trajectory(folder / "trajectory.log")
    given = write_log(tmp_path / "poses.txt", WORLD_SHIFT @ own)
    files = read_sequence(folder, given)
    np.testing.assert_allclose(files.poses, WORLD_SHIFT @ own, atol=1e-12)
    assert files.pose_source == f"given ({given})"
    with_poses(list(files.frames), files.poses, "icl")  # the shifted world still agrees with the depth
