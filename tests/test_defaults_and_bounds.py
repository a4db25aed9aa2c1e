"""Default output folders, resource bounds, the checked COCO input, and messages that fit
the failure (docs/reliability.md, "Default outputs" to "Messages that fit the failure")."""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import pytest

from scene3d.cli import main
from scene3d.detection.experiment import read_experiment
from scene3d.errors import InputError, JobError, UnwritableError, refused
from scene3d.io.files import numbered_output
from scene3d.jobs.generate import JobConfig, generate

from tests_support import run_cli, tree_bytes

PLACE = ["place", "--scene", "demo_kitchen_0001", "--images", "1"]


def one_line(err: str, *fragments: str) -> None:
    """``err`` is one scene3d line holding every fragment, and no traceback."""
    assert err.count("\n") == 1 and err.startswith("scene3d"), err
    for fragment in fragments:
        assert fragment in err, err


# --- default outputs -------------------------------------------------------------------------


def test_place_without_out_writes_a_new_numbered_folder_each_run(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    data = ["--data-dir", str(tmp_path / "data")]
    code, out, err = run_cli(capsys, *data, *PLACE)
    assert code == 0, err
    assert "to out/place-001:" in out and "out/place-001/compare/report.html" in out
    first = tree_bytes(tmp_path / "out" / "place-001")
    assert "coco.json" in first and "compare/report.html" in first
    code, out, err = run_cli(capsys, *data, *PLACE, "--per-image", "1", "--no-compare")
    assert code == 0, err
    assert "to out/place-002:" in out
    assert tree_bytes(tmp_path / "out" / "place-001") == first  # the second run never touched it
    assert "coco.json" in tree_bytes(tmp_path / "out" / "place-002")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["place-001", "place-002"]


def test_an_existing_numbered_folder_is_never_reused_even_empty(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out" / "place-001").mkdir(parents=True)
    code, out, err = run_cli(
        capsys, "--data-dir", str(tmp_path / "data"), *PLACE, "--per-image", "1", "--no-compare"
    )
    assert code == 0, err
    assert "to out/place-002:" in out
    assert not any((tmp_path / "out" / "place-001").iterdir())
    assert (tmp_path / "out" / "place-002" / "coco.json").is_file()


def test_a_default_output_folder_that_is_a_link_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out").symlink_to(tmp_path / "elsewhere")
    code, _, err = run_cli(
        capsys, "--data-dir", str(tmp_path / "data"), *PLACE, "--per-image", "1", "--no-compare"
    )
    assert code == 2 and err.count("\n") == 1 and "is a symbolic link" in err
    assert not any((tmp_path / "elsewhere").iterdir())


def test_numbered_names_are_reserved_so_two_commands_never_share_one(tmp_path: Path) -> None:
    (tmp_path / "generate-004").write_text("a file takes a number too")
    with numbered_output(tmp_path, "generate") as first, numbered_output(tmp_path, "generate") as second:
        assert (first.name, second.name) == ("generate-005", "generate-006")
        assert (tmp_path / ".generate-005.reserved").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["generate-004"]  # reservations removed
    (tmp_path / ".generate-007.reserved").mkdir()  # left by a command killed outright: skipped
    with numbered_output(tmp_path, "generate") as third:
        assert third.name == "generate-008"


def test_resume_without_out_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "generate", "--scenes", "demo_kitchen_0001", "--resume")
    assert code == 2
    one_line(err, "--resume", "needs --out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# --- resource bounds -------------------------------------------------------------------------

TRAIN = ["train", "--train", "nowhere"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([*TRAIN, "--batch", "100000"], "--batch: must be 1-256"),
        ([*TRAIN, "--batch", "0"], "--batch: must be 1-256"),
        ([*TRAIN, "--input-size", "100000x100000"], "--input-size: each side must be 32-4096"),
        ([*TRAIN, "--input-size", "8x8"], "--input-size: each side must be 32-4096"),
        ([*TRAIN, "--input-size", "4096x4096", "--batch", "256"], "of this machine's"),
        ([*TRAIN, "--width", "100000"], "--width: must be 4-512"),
        ([*TRAIN, "--iterations", "100000000"], "--iterations: must be 1-10000000"),
        ([*TRAIN, "--lr", "nan"], "--lr: must be a number above 0"),
        ([*TRAIN, "--lr", "inf"], "--lr: must be a number above 0"),
        ([*TRAIN, "--lr", "-0.1"], "--lr: must be a number above 0"),
        (
            ["generate", "--scenes", "demo_kitchen_0001", "--workers", "1" + "0" * 30],
            "--workers: must be 1-256",
        ),
        (
            ["generate", "--scenes", "demo_kitchen_0001", "--images", "100000000"],
            "--images: must be 1-10000000",
        ),
        (["sequence", "--scene", "nowhere", "--workers", "100000"], "--workers: must be 1-256"),
        (["place", "--scene", "demo_kitchen_0001", "--images", "100000000"], "--images: must be 1-10000000"),
    ],
)
def test_an_absurd_resource_is_one_line_and_writes_nothing(
    tmp_path: Path, monkeypatch, capsys, args: list[str], message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, *args, "--out", str(tmp_path / "run"))
    assert code == 2
    one_line(err, message)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("training", "message"),
    [
        ("{lr: -1}", "training.lr: must be a number above 0"),
        ("{batch: 100000}", "training.batch: must be 1-256"),
        ("{augment: {input_size: [100000, 10]}}", "training.augment.input_size: each side"),
        ("{width: 2}", "training.width: must be 4-512"),
    ],
)
def test_the_experiment_file_gets_the_same_bounds(tmp_path: Path, training: str, message: str) -> None:
    (tmp_path / "x.yaml").write_text(f"train_sets: {{a: a}}\ntests: {{t: t}}\ntraining: {training}\n")
    with pytest.raises(InputError, match=message.replace(".", r"\.")):
        read_experiment(tmp_path / "x.yaml")


def test_a_job_file_asking_for_too_many_images_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="images: must be between 1 and 10000000"):
        JobConfig(scenes=("demo_kitchen_0001",), images=10**8).validate("job.yaml")


def test_more_objects_per_image_than_any_image_holds_is_one_line(capsys, tmp_path: Path) -> None:
    """Unbounded, place would compare the 3D composites with 2D pastes of a list that long (7 TiB)."""
    place = [
        "place",
        "--scene",
        "demo_shelf_0001",
        "--per-image",
        "1000000000000",
        "--out",
        str(tmp_path / "o"),
    ]
    code, out, err = run_cli(capsys, *place)
    assert code == 2 and out == ""
    one_line(err, "--per-image: must be between 1 and 1000")
    assert not (tmp_path / "o").exists()


# --- the checked COCO input --------------------------------------------------------------------

SMALL_TRAIN = ["--iterations", "1", "--batch", "1", "--input-size", "64x48", "--width", "4"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    """A 2-image COCO folder and a model trained on it for one iteration."""
    root = tmp_path_factory.mktemp("coco")
    config = JobConfig(scenes=("demo_kitchen_0001",), assets=("soda_can",), images=2, previews=False)
    generate(config, root / "data")
    assert main(["train", "--train", str(root / "data"), "--out", str(root / "run"), *SMALL_TRAIN]) == 0
    return root / "data", root / "run" / "model.pt"


def _first_image(d: dict) -> dict:
    return d["images"][0]


def _first_annotation(d: dict) -> dict:
    return d["annotations"][0]


def _nest(d: dict) -> None:
    value: list = []
    for _ in range(40):
        value = [value]
    d["info"] = value


def _negative(d: dict) -> None:
    for annotation in d["annotations"][:3]:
        annotation["bbox"][2] = -5


def _flat(d: dict) -> None:
    d["annotations"][0]["bbox"][3] = 0
    d["annotations"][0]["iscrowd"] = d["annotations"][0]["ignore"] = 0


REFUSED = {
    "no images": (lambda d: d.pop("images"), "has no 'images' list"),
    "no annotations": (lambda d: d.pop("annotations"), "has no 'annotations' list"),
    "no categories": (lambda d: d.pop("categories"), "has no 'categories' list"),
    "images not a list": (lambda d: d.update(images={"a": 1}), "'images' must be a list"),
    "image without file_name": (lambda d: _first_image(d).pop("file_name"), "has no 'file_name'"),
    "image without id": (lambda d: _first_image(d).pop("id"), "images[0] has no integer 'id'"),
    "annotation without bbox": (lambda d: _first_annotation(d).pop("bbox"), "has no 'bbox'"),
    "annotation without category_id": (
        lambda d: _first_annotation(d).pop("category_id"),
        "has no 'category_id'",
    ),
    "bbox of strings": (
        lambda d: _first_annotation(d).update(bbox=["1", "2", "3", "4"]),
        "bbox must be 4 finite numbers",
    ),
    "bbox of 3 numbers": (lambda d: _first_annotation(d).update(bbox=[1, 2, 3]), "bbox must be 4 finite"),
    "bbox with NaN": (lambda d: _first_annotation(d)["bbox"].__setitem__(0, float("nan")), "bbox must be 4"),
    "unknown category": (
        lambda d: _first_annotation(d).update(category_id=999),
        "category_id 999 is not among the file's categorys",
    ),
    "unknown image": (lambda d: _first_annotation(d).update(image_id=999), "image_id 999 is not among"),
    "deep nesting": (_nest, "nested more than 32 levels"),
    "missing image file": (lambda d: _first_image(d).update(file_name="images/gone.png"), "is missing"),
}


def _broken(data: Path, tmp_path: Path, mutate) -> Path:
    folder = tmp_path / "broken"
    shutil.copytree(data, folder)
    dataset = json.loads((folder / "coco.json").read_text())
    mutate(dataset)
    (folder / "coco.json").write_text(json.dumps(dataset))
    return folder


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_malformed_coco_file_is_one_line_for_train_and_evaluate(
    tiny: tuple[Path, Path], tmp_path: Path, capsys, case: str
) -> None:
    mutate, message = REFUSED[case]
    folder = _broken(tiny[0], tmp_path, mutate)
    code, _, err = run_cli(
        capsys, "train", "--train", str(folder), "--out", str(tmp_path / "run"), *SMALL_TRAIN
    )
    assert code == 2
    one_line(err, "coco.json", message)
    assert not (tmp_path / "run").exists()
    code, _, err = run_cli(
        capsys, "evaluate", "--model", str(tiny[1]), "--test", str(folder), "--out", str(tmp_path / "ev")
    )
    assert code == 2
    one_line(err, "coco.json", message)
    assert not (tmp_path / "ev").exists()


@pytest.mark.parametrize(
    ("mutate", "note"),
    [
        (_negative, "3 box(es) with a negative width or height left out"),
        (_flat, "1 object box(es) of zero width or height left out"),
    ],
    ids=["negative", "zero"],
)
def test_boxes_of_no_size_are_left_out_with_a_counted_note(
    tiny: tuple[Path, Path], tmp_path: Path, capsys, mutate, note: str
) -> None:
    folder = _broken(tiny[0], tmp_path, mutate)
    code, _, err = run_cli(
        capsys, "train", "--train", str(folder), "--out", str(tmp_path / "run"), *SMALL_TRAIN
    )
    assert code == 0, err
    assert err.count(note) == 1, err  # once, though the set is read several times
    code, out, err = run_cli(capsys, "evaluate", "--model", str(tiny[1]), "--test", str(folder))
    assert code == 0 and "mAP@0.5" in out, err


# --- messages that fit the failure ----------------------------------------------------------------


def test_an_output_that_can_never_be_written_is_not_offered_a_second_try(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "generate", "--scenes", "demo_kitchen_0001", "--out", "/proc/scene3d_out")
    assert code == 1
    one_line(err, "/proc/scene3d_out", "cannot create", "nothing was written")
    assert "again" not in err


@pytest.mark.parametrize(
    ("number", "permanent"),
    [
        (errno.EROFS, True),
        (errno.EACCES, True),
        (errno.EPERM, True),
        (errno.ENOSPC, False),
        (errno.EIO, False),
    ],
)
def test_only_a_write_that_could_succeed_later_is_a_plain_job_error(number: int, permanent: bool) -> None:
    error = refused("out/x", "cannot write", OSError(number, "refused"))
    assert isinstance(error, JobError) and isinstance(error, UnwritableError) is permanent


def test_a_read_only_output_gets_no_hint_to_run_again(tmp_path: Path, monkeypatch, capsys) -> None:
    def read_only(self, *args, **kwargs) -> None:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(Path, "mkdir", read_only)
    code, _, err = run_cli(capsys, "generate", "--scenes", "demo_kitchen_0001", "--out", str(tmp_path / "ro"))
    assert code == 1
    one_line(err, "Read-only file system", "choose a place that can be written")
    assert "again" not in err


def test_a_folder_is_never_called_a_missing_file(tiny: tuple[Path, Path], tmp_path: Path, capsys) -> None:
    (tmp_path / "a folder").mkdir()
    (tmp_path / "coco").mkdir()
    (tmp_path / "coco" / "coco.json").mkdir()
    cases = [
        (
            ["objects", "import", "mesh", str(tmp_path / "a folder"), "--unit", "m", "--category", "c"],
            "is a folder",
        ),
        (["import", "folder", str(tmp_path / "gone"), "--id", "x"], "gone: no such folder"),
        (
            ["evaluate", "--model", str(tmp_path / "a folder"), "--test", str(tiny[0])],
            "is a folder, not a model",
        ),
        (["evaluate", "--model", str(tmp_path / "gone.pt"), "--test", str(tiny[0])], "no such model file"),
        (
            ["train", "--train", str(tmp_path / "coco"), "--out", str(tmp_path / "run")],
            "is a folder, not a COCO",
        ),
    ]
    for args, message in cases:
        code, _, err = run_cli(capsys, "--data-dir", str(tmp_path / "data"), *args)
        assert code == 2, err
        one_line(err, message)
        assert "not found" not in err
