"""Meshes coloured per vertex (BOP/LM-O PLY scans) render in their own colours, not washed out."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from scene3d.io.objects import import_mesh, load_object, save_object
from scene3d.objects import ObjectAsset
from scene3d.render import Lighting

from tests_support import NYU, upright_at

HUE_TOLERANCE_DEG = 10.0
SATURATION_KEPT = 0.8
"""The rendered interior's mean colour keeps the vertex colours' mean hue within
HUE_TOLERANCE_DEG and at least SATURATION_KEPT of their saturation."""


def _cube(colour: tuple[int, int, int], per: str = "vertex") -> ObjectAsset:
    """A 5 cm cube standing on z = 0, every vertex (or face) of ``colour``."""
    mesh = trimesh.creation.box((0.05, 0.05, 0.05))
    mesh.apply_translation([0.0, 0.0, 0.025])
    rgba = np.array([*colour, 255], np.uint8)
    if per == "vertex":
        mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(rgba, (len(mesh.vertices), 1)))
    else:
        mesh.visual = trimesh.visual.ColorVisuals(mesh, face_colors=np.tile(rgba, (len(mesh.faces), 1)))
    return ObjectAsset.from_mesh("red_cube", "cube", mesh)


def _interior(renderer, asset: ObjectAsset) -> np.ndarray:
    """The fully covered pixels' colours (N, 3) in [0, 1] of ``asset`` rendered 0.5 m ahead,
    a little below the camera, under the default light."""
    out = renderer.render(NYU, asset, upright_at((0.0, 0.05, 0.5)), Lighting())
    inside = out.alpha > 0.99
    assert inside.sum() > 100
    return out.rgb[inside]


def _hue_saturation(rgb_255: np.ndarray) -> tuple[float, float]:
    """Hue in degrees and HSV saturation of one RGB colour (0-255)."""
    hue, saturation, _ = colorsys.rgb_to_hsv(*(np.asarray(rgb_255, float) / 255.0))
    return hue * 360.0, saturation


def _hue_apart(a_deg: float, b_deg: float) -> float:
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("per", ["vertex", "face"])
def test_a_pure_red_cube_renders_red(renderer, per: str) -> None:
    pixels = _interior(renderer, _cube((255, 0, 0), per))
    red, green, blue = pixels.T
    assert np.all(red > 3 * green) and np.all(red > 3 * blue)
    assert red.mean() > 0.3  # shaded, not black


def test_shading_keeps_the_ratios_between_channels(renderer) -> None:
    """Lighting scales a colour; it does not lift it towards white (pyrender multiplies vertex
    colours into linear light, so sRGB colours must be linearised first: unlinearised, this
    cube's green over red was 0.58, not 0.30)."""
    red, green, blue = _interior(renderer, _cube((200, 60, 60))).T
    assert np.allclose(green / red, 60 / 200, atol=0.04) and np.allclose(blue / red, 60 / 200, atol=0.04)


def test_vertex_colours_survive_the_library_folder(tmp_path: Path, renderer) -> None:
    cube = _cube((200, 120, 30))
    save_object(cube, tmp_path / "cube", {})
    loaded = load_object(tmp_path / "cube")
    assert np.array_equal(loaded.mesh.visual.vertex_colors, cube.mesh.visual.vertex_colors)
    assert np.allclose(_interior(renderer, loaded), _interior(renderer, cube), atol=1 / 255)


def test_the_lmo_ape_keeps_its_hue_and_saturation(realdata: Path, tmp_path: Path, renderer) -> None:
    path = realdata / "bop" / "lmo_dev" / "models" / "obj_000001.ply"
    ape = import_mesh(path, "mm", "ape", "obj_000001")
    save_object(ape, tmp_path / "ape", {})
    ape = load_object(tmp_path / "ape")
    vertex_hue, vertex_saturation = _hue_saturation(ape.mesh.visual.vertex_colors[:, :3].mean(axis=0))
    rendered_hue, rendered_saturation = _hue_saturation(_interior(renderer, ape).mean(axis=0) * 255)
    # measured: vertex mean (150, 55, 56): hue 359 deg, saturation 0.63; rendered (108, 43, 44):
    # hue 359 deg, saturation 0.60 (unlinearised colours render (141, 90, 91): saturation 0.36)
    assert _hue_apart(rendered_hue, vertex_hue) <= HUE_TOLERANCE_DEG
    assert rendered_saturation >= SATURATION_KEPT * vertex_saturation
