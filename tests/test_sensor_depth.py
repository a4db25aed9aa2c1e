"""Sensor-true composite depth: the objects read as the scene's depth sensor would, annotations exact."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from scene3d.geometry import analyse_scene
from scene3d.io.catalog import load_objects, load_scene
from scene3d.pipeline import CompositeParams
from scene3d.sensor import (
    DepthSensor,
    depth_noise_sigma_m,
    local_noise_scale,
    measure_depth_sensor,
    simulate_readings,
)

from scenes import NYU
from tests_support import composite_on, run_cli


def tilted_plane(noise_scale: float, quantum_m: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Exact and measured depth (480 x 640) of a plane 1.2-2.4 m away with noise_scale times the
    Kinect noise, quantised to quantum_m."""
    rows = np.arange(480, dtype=np.float64)[:, None] * np.ones((1, 640))
    exact = 1.0 / (1.0 / 1.2 - rows / 480 * (1.0 / 1.2 - 1.0 / 2.4))  # inverse depth linear in v
    rng = np.random.default_rng(seed)
    noisy = exact + rng.standard_normal(exact.shape) * noise_scale * depth_noise_sigma_m(exact)
    return exact.astype(np.float32), (np.round(noisy / quantum_m) * quantum_m).astype(np.float32)


@pytest.mark.parametrize(("noise_scale", "quantum_m"), [(1.0, 0.001), (2.5, 0.001), (1.5, 0.004)])
def test_the_sensor_is_measured_from_the_scene(noise_scale: float, quantum_m: float) -> None:
    _, measured = tilted_plane(noise_scale, quantum_m)
    everywhere = np.ones(measured.shape, bool)
    assert local_noise_scale(measured, everywhere) == pytest.approx(noise_scale, rel=0.1)
    sensor = measure_depth_sensor(measured, everywhere)
    assert sensor.quantum_at(np.array([1.5])) == pytest.approx(quantum_m, rel=0.05)


def test_edge_holes_are_measured_beside_depth_edges() -> None:
    depth = np.full((200, 200), 2.0, np.float32)
    depth[50:150, 50:150] = 1.0  # a box in front of a wall
    rng = np.random.default_rng(1)
    edge = np.zeros(depth.shape, bool)
    edge[48:152, 48:152] = True
    edge[52:148, 52:148] = False
    depth[edge & (rng.random(depth.shape) < 0.4)] = 0.0
    sensor = measure_depth_sensor(depth, np.zeros(depth.shape, bool))
    assert 0.15 < sensor.edge_hole_share < 0.45  # the 2-pixel band is wider than the dropouts


def test_object_pixels_get_noise_steps_and_dropouts_and_a_projector_shadow() -> None:
    depth = np.full((240, 320), 3.0, np.float32)
    objects = np.zeros(depth.shape, bool)
    objects[80:180, 120:220] = True
    depth[objects] = 1.5  # an object in front of a wall 3 m away
    sensor = DepthSensor(noise_scale=2.0, quantum_m=0.002, edge_hole_share=0.5)
    camera = replace(NYU, cx=160.0, cy=120.0, width=320, height=240)
    read = simulate_readings(depth, objects, camera, sensor, np.random.default_rng(0))
    inner = np.zeros(depth.shape, bool)
    inner[85:175, 125:215] = True
    values = read[inner]
    assert np.all(np.abs(np.round(values / 0.002) * 0.002 - values) < 1e-6)  # on the quantisation steps
    assert np.std(values - 1.5) == pytest.approx(2.0 * depth_noise_sigma_m(1.5), rel=0.15)
    border = objects & ~inner
    assert 0.05 < np.mean(read[border] == 0) < 0.6  # silhouette dropouts
    assert np.all(read[inner] > 0)  # a surface facing the camera keeps its readings
    # the projector's shadow: a band of background left of the object, fx * b * (1/1.5 - 1/3) px
    # wide (13 px), at most 8
    width = min(round(NYU.fx * sensor.baseline_m * (1 / 1.5 - 1 / 3.0)), 8)
    assert np.all(read[80:180, 120 - width : 120] == 0) and np.all(read[80:180, : 120 - width - 1] == 3.0)
    assert np.all(read[~objects & (np.arange(320)[None, :] > 120)] == 3.0)  # nothing else changes


@pytest.mark.slow
def test_sensor_depth_leaves_colour_and_annotations_exact(renderer) -> None:
    scene = load_scene("demo_kitchen_0001")
    geometry = analyse_scene(scene)
    assets = load_objects(["soda_can", "mug", "bottle"])
    made = {
        flag: composite_on(
            scene,
            geometry,
            assets,
            5,
            np.random.default_rng(4),
            renderer,
            params=CompositeParams(sensor_depth=flag),
        )
        for flag in (True, False)
    }
    true, exact = made[True], made[False]
    np.testing.assert_array_equal(true.rgb, exact.rgb)
    np.testing.assert_array_equal(true.instances, exact.instances)
    for a, b in zip(true.annotations, exact.annotations, strict=True):
        assert (a.bbox_xywh, a.amodal_bbox_xywh, a.visib_fract) == (
            b.bbox_xywh,
            b.amodal_bbox_xywh,
            b.visib_fract,
        )
    objects = exact.instances > 0
    changed = true.depth_m != exact.depth_m
    assert changed[objects].mean() > 0.5  # the objects' readings are the sensor's, not exact
    assert np.any(true.depth_m[objects] == 0)  # with holes
    read = objects & (true.depth_m > 0)
    assert np.median(np.abs(true.depth_m[read] - exact.depth_m[read])) < 0.01
    # besides the objects only their projector shadows lose readings
    assert np.all(true.depth_m[changed & ~objects] == 0)


@pytest.mark.slow
def test_no_sensor_depth_writes_the_exact_object_depth(capsys, tmp_path) -> None:
    """``--no-sensor-depth`` (``sensor_depth: false`` in job.json) gives the same objects, with
    their exact depth: no dropouts on them, and no projector shadow beside them (the sensor's
    depth differs outside the objects only by holes within a few pixels of them)."""
    depths, instances = {}, {}
    for exact in (False, True):
        out = tmp_path / str(exact)
        args = [
            "place",
            "--scene",
            "demo_kitchen_0001",
            "--per-image",
            "4",
            "--no-compare",
            "--out",
            str(out),
        ]
        code, _, err = run_cli(capsys, *args, *(["--no-sensor-depth"] if exact else []))
        assert code == 0, err
        assert json.loads((out / "job.json").read_text())["config"]["composite"]["sensor_depth"] is (
            not exact
        )
        instances[exact] = cv2.imread(str(out / "instances" / "000000.png"), cv2.IMREAD_UNCHANGED)
        depths[exact] = cv2.imread(str(out / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(instances[True], instances[False])
    objects = instances[True] > 0
    assert objects.any() and (depths[True][objects] > 0).all()
    assert (depths[False][objects] == 0).any()  # the sensor drops readings on the objects
    beside = cv2.dilate(objects.astype(np.uint8), np.ones((31, 31), np.uint8)) > 0
    changed = (depths[True] != depths[False]) & ~objects
    assert not (changed & ~beside).any() and (depths[False][changed] == 0).all()
