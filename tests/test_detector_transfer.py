"""What a detector needs to reach real photographs: the ImageNet-pretrained EfficientNet-Lite0
CenterNet, the working resolution, the hue and blur augmentation, the scene-occlusion ablation
and experiments with several compared pairs and per-set seeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from scene3d.compose import OcclusionParams, occlusion_reference
from scene3d.detection.backends import backend
from scene3d.detection.data import hue_rotation, jitter_colour
from scene3d.detection.evaluate import detect
from scene3d.detection.lite0 import FEATURE_CHANNELS, Lite0Features, imagenet_weights
from scene3d.detection.params import AugmentParams, TrainParams
from scene3d.detection.train import TrainedModel, load_model, run_training
from scene3d.jobs.generate import JobConfig, generate

from tests_support import run_cli


def test_the_imagenet_weights_fill_every_backbone_parameter() -> None:
    features = Lite0Features()
    own = features.state_dict()
    weights = imagenet_weights()
    assert set(weights) == set(own)
    assert all(weights[k].shape == own[k].shape for k in own)
    features.load_state_dict(weights)
    outputs = features.eval()(torch.rand(1, 3, 96, 128))
    assert [tuple(o.shape[1:]) for o in outputs] == [
        (c, 96 // s, 128 // s) for c, s in zip(FEATURE_CHANNELS, (4, 8, 16, 32), strict=True)
    ]


def test_imagenet_features_see_a_photograph_as_imagenet_images_are_seen() -> None:
    """The input normalisation is the one the weights were trained with: the stem's responses to
    a natural-looking image match the batch norm's ImageNet statistics far better than with
    inputs left in [0, 1]."""
    features = Lite0Features()
    features.load_state_dict(imagenet_weights())
    rng = np.random.default_rng(0)
    # smooth colour fields with texture, a stand-in for a photograph
    image = torch.from_numpy(rng.random((1, 3, 12, 16), dtype=np.float32))
    image = torch.nn.functional.interpolate(image, size=(192, 256), mode="bilinear") * 0.8 + 0.1
    image = image + 0.05 * torch.randn(1, 3, 192, 256, generator=torch.Generator().manual_seed(0))

    def misfit(x: torch.Tensor) -> float:
        with torch.no_grad():
            response = features._conv_stem(x)
        mean, var = features._bn0.running_mean, features._bn0.running_var
        used = var > 1e-4
        return float(((response.mean((0, 2, 3)) - mean)[used] ** 2 / var[used]).mean())

    assert misfit(image * (255 / 128) - 127 / 128) < 0.25 * misfit(image)


def test_training_leaves_the_imagenet_backbone_as_it_is_and_trains_the_head() -> None:
    model = backend("centernet_lite0", 16).build(2)
    backbone = {k: v.clone() for k, v in model.features.state_dict().items()}
    head = model.heatmap[0].weight.clone()
    model.train()
    assert not any(p.requires_grad for p in model.features.parameters())
    optimiser = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    for _ in range(2):
        heat, size, offset = model(torch.rand(2, 3, 64, 96))
        assert heat.shape == (2, 2, 16, 24) and size.shape == offset.shape == (2, 2, 16, 24)
        loss = heat.sigmoid().mean() + size.abs().mean() + offset.abs().mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    now = model.features.state_dict()
    assert all(torch.equal(now[k], v) for k, v in backbone.items())  # weights and batch statistics
    assert not torch.equal(model.heatmap[0].weight, head)


class _FixedBoxes(torch.nn.Module):
    """A stand-in network: one box at (8, 4, 16, 12) input pixels of whatever it is shown."""

    def forward(self, images: torch.Tensor):
        return images.shape


class _FixedBackend:
    def detect(self, model, images):
        assert tuple(images.shape[2:]) == (24, 32)  # the image seen at half its resolution
        return [(np.array([[8.0, 4.0, 16.0, 12.0]]), np.array([0.9]), np.array([0]))]


def test_a_model_working_at_half_resolution_gives_boxes_in_the_images_own_pixels() -> None:
    model = TrainedModel(_FixedBoxes(), _FixedBackend(), ("a",), resolution=0.5)
    ((boxes, scores, _),) = detect(model, np.zeros((48, 64, 3), np.uint8))
    assert boxes.tolist() == [[16.0, 8.0, 32.0, 24.0]] and scores.tolist() == [0.9]


@settings(max_examples=30, deadline=None)
@given(st.floats(-180, 180))
def test_a_hue_turn_keeps_greys_and_each_colours_brightness(degrees: float) -> None:
    turn = hue_rotation(degrees)
    grey = np.array([0.4, 0.4, 0.4], np.float32)
    assert np.allclose(turn @ grey, grey, atol=1e-6)
    colour = np.array([0.9, 0.2, 0.1], np.float32)
    assert np.isclose((turn @ colour).mean(), colour.mean(), atol=1e-6)
    assert np.isclose(np.linalg.norm(turn @ colour - colour.mean()), np.linalg.norm(colour - colour.mean()))


def test_a_hue_turn_of_120_degrees_moves_red_to_green() -> None:
    assert np.allclose(hue_rotation(120.0) @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-6)


def test_the_blur_softens_an_edge_and_no_blur_keeps_it() -> None:
    image = np.zeros((32, 32, 3), np.uint8)
    image[:, 16:] = 200
    plain = AugmentParams(brightness=0, contrast=0, saturation=0, noise_sigma=0)
    sharp = jitter_colour(image, np.random.default_rng(0), plain)
    assert len(np.unique(sharp)) == 2  # the two sides, nothing between
    blurred = jitter_colour(
        image, np.random.default_rng(0), AugmentParams(**{**plain.__dict__, "blur_sigma": 3.0})
    )
    assert 0.02 < blurred[5, 15, 0] < 0.78 * 200 / 255


def test_without_scene_occlusion_nothing_of_the_scene_hides_an_object() -> None:
    depth = np.full((4, 5), 1.2, np.float32)
    depth[0, 0] = 0.0  # a hole
    seen = occlusion_reference(depth, OcclusionParams())
    assert np.all(seen.surface_m == 1.2)  # the hole filled from its neighbours
    ablated = occlusion_reference(depth, OcclusionParams(scene_occlusion=False))
    assert np.all(np.isinf(ablated.surface_m))


@pytest.mark.slow
def test_a_pretrained_detector_trains_saves_and_detects_at_its_resolution(tmp_path: Path) -> None:
    job = JobConfig(
        scenes=("demo_kitchen_0001",), assets=("soda_can",), images=3, per_image=3, previews=False
    )
    generate(job, tmp_path / "train")
    params = TrainParams(
        iterations=6, batch=2, lr=1e-3, model="centernet_lite0", width=16,
        augment=AugmentParams(input_size=(128, 96), resolution=0.5, hue=10.0, blur_sigma=1.0),
    )  # fmt: skip
    log = run_training([tmp_path / "train"], tmp_path / "run", params)
    assert len(log["losses"]) == 6 and all(np.isfinite(log["losses"]))
    model = load_model(tmp_path / "run" / "model.pt")
    assert model.resolution == 0.5 and model.categories == ("can",)
    ((boxes, scores, labels),) = detect(model, np.zeros((480, 640, 3), np.uint8))
    assert boxes.shape[1] == 4 and len(boxes) == len(scores) == len(labels)


@pytest.mark.slow
def test_an_experiment_compares_a_against_every_other_set_and_trains_each_with_its_seeds(
    tmp_path: Path, capsys
) -> None:
    job = JobConfig(
        scenes=("demo_kitchen_0001",), assets=("soda_can",), images=3, per_image=3, previews=False
    )
    generate(job, tmp_path / "train")
    generate(JobConfig(**{**job.__dict__, "seed": 7}), tmp_path / "test")
    train = tmp_path / "train"
    config = tmp_path / "experiment.yaml"
    config.write_text(
        f"train_sets: {{A: {train}, B: {train}, C: {train}}}\ntests: {{t: {tmp_path / 'test'}}}\n"
        "seeds: [0, 1]\nseeds_of: {C: [4]}\n"
        "training: {iterations: 2, batch: 2, augment: {input_size: [64, 48]}}\n"
        "difference: [A, B]\nagainst: [C]\nbootstrap_resamples: 10\n"
    )
    code, printed, _ = run_cli(capsys, "experiment", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 0
    rows = {(r["training"], r["seed"]) for r in json.loads((tmp_path / "out" / "results.json").read_text())}
    assert rows == {("A", 0), ("A", 1), ("B", 0), ("B", 1), ("C", 4)}
    differences = json.loads((tmp_path / "out" / "differences.json").read_text())
    assert [(d["a"], d["b"], len(d["per_seed"])) for d in differences] == [("A", "B", 2), ("A", "C", 1)]
    assert printed.count("paired bootstrap") == 2


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("train_sets: {A: a}\ntests: {t: b}\nagainst: [A]\n", "against: needs a difference"),
        (
            "train_sets: {A: a, B: b}\ntests: {t: b}\ndifference: [A, B]\nagainst: [Z]\n",
            "against: Z is not among",
        ),
        ("train_sets: {A: a}\ntests: {t: b}\nseeds_of: {A: [1, 1]}\n", "seeds_of.A: expected distinct"),
        ("train_sets: {A: a}\ntests: {t: b}\nseeds_of: {Z: [1]}\n", "seeds_of: Z is not among"),
    ],
)
def test_bad_comparisons_are_one_line(tmp_path: Path, capsys, text: str, message: str) -> None:
    config = tmp_path / "experiment.yaml"
    config.write_text(text)
    code, _, err = run_cli(capsys, "experiment", "--config", str(config), "--out", str(tmp_path / "out"))
    assert code == 2 and err.count("\n") == 1 and message in err, err
