"""Detection input that is wrong: a BOP test set whose image keys are no ids or name one image twice,
a checkpoint holding something else, experiment files and training settings out of bounds. Each is
one line naming the file (or the option) before anything is trained or written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scene3d.errors import InputError

from tests_support import one_line_error, run_cli


def _bop_with_image_key(root: Path, key: str) -> Path:
    """test_bop_test_set's BOP root with image 0's entries copied under ``key`` in all three files."""
    from test_bop_test_set import make_bop

    scene = make_bop(root) / "test" / "000001"
    for name in ("scene_gt.json", "scene_gt_info.json", "scene_camera.json"):
        value = json.loads((scene / name).read_text())
        value[key] = value[next(iter(value))]
        (scene / name).write_text(json.dumps(value))
    return root


@pytest.mark.parametrize(
    ("key", "fragment"),
    [("²", "is not an image id"), ("0000", "name the same image")],
    ids=["superscript", "0000"],
)
def test_a_bop_image_key_that_is_no_id_or_names_an_image_twice_is_one_line(
    capsys, tmp_path: Path, key: str, fragment: str
) -> None:
    """'²' is a digit to str.isdigit but no integer to int(); '0000' beside '0' would give two
    COCO images one id, which train and evaluate refuse."""
    from test_bop_test_set import OBJECTS

    first = next(iter(OBJECTS))
    key = key if key == "²" else f"{first:04d}"
    root = _bop_with_image_key(tmp_path / "bop", key)
    out = tmp_path / "coco"
    code, _, err = run_cli(capsys, "import", "bop-test", str(root), "--out", str(out))
    assert code == 2
    one_line_error(err, "scene_gt_info.json", fragment)
    assert not out.exists()


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A model.pt of a one-iteration CenterNet, written as save_model writes it."""
    import torch

    from scene3d.detection.backends import backend
    from scene3d.detection.params import TrainParams
    from scene3d.detection.train import save_model

    params = TrainParams(iterations=1, batch=1, width=4)
    model = backend(params.model, params.width, None).build(2)
    path = tmp_path_factory.mktemp("ckpt") / "model.pt"
    save_model(model, ("a", "b"), params, path)
    assert torch.load(path, weights_only=True)["categories"]
    return path


@pytest.mark.parametrize(
    "case",
    ["tensor", "int-categories", "newline-category", "same-category", "resolution-1e9", "no-such-model"],
)
def test_a_checkpoint_with_wrong_contents_is_one_line_naming_it(
    capsys, tmp_path: Path, tiny_checkpoint: Path, case: str
) -> None:
    """Unchecked, each ends in a traceback (IndexError, a join of ints, OpenCV's resize), is
    believed (a category with a line break, two categories of one name), or is blamed on
    `--model`."""
    import torch

    from scene3d.detection.train import load_model

    saved = torch.load(tiny_checkpoint, weights_only=True)
    if case == "tensor":
        saved = torch.zeros(3)
    elif case == "int-categories":
        saved["categories"] = [0, 1]
    elif case == "newline-category":
        saved["categories"] = ["a\nb", "b"]
    elif case == "same-category":
        saved["categories"] = ["a", "a"]
    elif case == "resolution-1e9":
        saved["params"]["augment"] = {**saved["params"]["augment"], "resolution": 1e9}
    else:
        saved["params"]["model"] = "resnet9000"
    path = tmp_path / "model.pt"
    torch.save(saved, path)
    with pytest.raises(InputError) as error:
        load_model(path)
    assert error.value.where == str(path)
    assert "\n" not in error.value.reason.replace("'a\\nb'", "")


@pytest.mark.parametrize(
    ("training", "extra", "key"),
    [
        ("augment: {resolution: 0}", "", "training.augment.resolution"),
        ("augment: {resolution: -1}", "", "training.augment.resolution"),
        ("augment: {resolution: 1.0e+9}", "", "training.augment.resolution"),
        ("augment: {blur_sigma: -1}", "", "training.augment.blur_sigma"),
        ("augment: {hue: 1000}", "", "training.augment.hue"),
        ("augment: {scale: [-1, 0]}", "", "training.augment.scale"),
        ("seed: 0", "seeds_of: {A: [1180591620717411303424]}", "seeds_of.A"),
        ("seed: 0", "difference: [A, B]\nbootstrap_resamples: 1000000000000", "bootstrap_resamples"),
        ("seed: 0", "difference: [A, B]\nagainst: [A]", "against"),
    ],
    ids=[
        "res0",
        "res-neg",
        "res-1e9",
        "blur-neg",
        "hue-1000",
        "scale-neg",
        "seed-2^70",
        "resamples-1e12",
        "against-A",
    ],
)
def test_an_experiment_out_of_bounds_is_one_line_before_training(
    capsys, tmp_path: Path, training: str, extra: str, key: str
) -> None:
    """Unchecked, resolution 0 or below and a negative scale fail after training begins (a
    division by zero, numpy's uniform), 1e9 fails in OpenCV, a seed of 2^70 in torch, 10^12
    bootstrap resamples run for ever and `against: [A]` compares A with itself."""
    data = tmp_path / "set"
    data.mkdir()
    config = tmp_path / "x.yaml"
    config.write_text(
        f"train_sets: {{A: {data}, B: {data}}}\ntests: {{real: {data}}}\n"
        f"training: {{iterations: 1, batch: 1, {training}}}\n{extra}\n"
    )
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "experiment", "--config", str(config), "--out", str(out))
    assert code == 2
    one_line_error(err, "x.yaml", key)
    assert not out.exists()


def test_a_training_seed_beyond_64_bits_is_one_line(capsys, tmp_path: Path) -> None:
    """torch.manual_seed refuses it with a ValueError; the option is checked first."""
    code, _, err = run_cli(
        capsys, "train", "--train", str(tmp_path), "--out", str(tmp_path / "run"), "--seed", str(2**70)
    )
    assert code == 2
    one_line_error(err, "--seed")
    assert not (tmp_path / "run").exists()
