import numpy as np
import pytest

from scene3d.library import (
    BOWL_FLOOR_M,
    BUILTIN_OBJECTS,
    MUG_FLOOR_M,
    SODA_CAN_DIAMETER_M,
    SODA_CAN_HEIGHT_M,
    TEXTURE_VARIANTS,
    cereal_box,
    soda_can,
)
from scene3d.objects import ObjectAsset
from scene3d.render import Lighting

from raycast import raycast
from tests_support import NYU, upright_at

# object-frame bounds (low, high) in metres: real sizes, base on z = 0, centred on the z axis
BOUNDS_M = {
    "soda_can": ((-0.033, -0.033, 0.0), (0.033, 0.033, 0.122)),
    "cereal_box": ((-0.095, -0.035, 0.0), (0.095, 0.035, 0.27)),
    "mug": ((-0.04, -0.04, 0.0), (0.04 + 0.03, 0.04, 0.095)),  # the handle stands 3 cm out along +x
    "bowl": ((-0.08, -0.08, 0.0), (0.08, 0.08, 0.06)),
    "bottle": ((-0.035, -0.035, 0.0), (0.035, 0.035, 0.25)),
}
CATEGORIES = {"soda_can": "can", "cereal_box": "cereal_box", "mug": "mug", "bowl": "bowl", "bottle": "bottle"}
INNER_FLOOR_M = {"mug": MUG_FLOOR_M, "bowl": BOWL_FLOOR_M}
# where a ray down the axis first meets each object: hollow vessels' inner floors, solids' tops
AXIS_TOP_M = {"soda_can": 0.12, "cereal_box": 0.27, "bottle": 0.25, **INNER_FLOOR_M}


@pytest.fixture(scope="module")
def library() -> dict[str, list[ObjectAsset]]:
    return {name: [make(v) for v in range(TEXTURE_VARIANTS[name])] for name, make in BUILTIN_OBJECTS.items()}


def _texture(asset: ObjectAsset) -> np.ndarray:
    return np.asarray(asset.mesh.visual.material.baseColorTexture)


def _viewed_from_above(base_m: tuple[float, float, float], degrees: float) -> np.ndarray:
    """An upright pose tipped towards the camera, as if seen from ``degrees`` above the horizon."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    pose = upright_at(base_m)
    pose[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]) @ pose[:3, :3]
    return pose


def test_soda_can_has_its_real_size_and_rests_on_z0() -> None:
    can = soda_can()
    low, high = can.mesh.bounds
    assert can.category == "can"
    assert high[2] - low[2] == SODA_CAN_HEIGHT_M == 0.122
    assert low[2] == 0.0
    assert np.isclose(2 * can.footprint_radius_m, SODA_CAN_DIAMETER_M)
    np.testing.assert_allclose(high[:2] - low[:2], [0.066, 0.066], atol=1e-4)


def test_soda_can_is_a_closed_textured_solid() -> None:
    mesh = soda_can().mesh
    assert len(mesh.faces) > 0
    uv = mesh.visual.uv
    assert uv.shape == (len(mesh.vertices), 2)
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    # volume of a 66 mm x 122 mm can with a narrower neck and domed base: about 0.4 litres
    assert 3.5e-4 < mesh.convex_hull.volume < 4.2e-4
    texture = np.asarray(mesh.visual.material.baseColorTexture)
    assert texture.shape[2] == 3 and texture.std() > 20


def test_registry_lists_every_object_with_its_variants(library) -> None:
    assert set(BUILTIN_OBJECTS) == set(TEXTURE_VARIANTS) == set(BOUNDS_M)
    for name, assets in library.items():
        assert len(assets) == TEXTURE_VARIANTS[name] >= 3
        assert [asset.name for asset in assets] == [f"{name}_{v}" for v in range(len(assets))]
        assert {asset.category for asset in assets} == {CATEGORIES[name]}


@pytest.mark.parametrize("name", sorted(BOUNDS_M))
def test_objects_have_real_sizes_rest_on_z0_and_are_centred(library, name) -> None:
    low, high = BOUNDS_M[name]
    for asset in library[name]:
        np.testing.assert_allclose(asset.mesh.bounds, [low, high], atol=2e-3)
        assert asset.mesh.bounds[0, 2] == 0.0
        assert np.isclose(asset.height_m, high[2], atol=2e-3)


@pytest.mark.parametrize("name", sorted(BOUNDS_M))
def test_meshes_are_clean_outward_and_textured(library, name) -> None:
    for asset in library[name]:
        mesh = asset.mesh
        assert np.isfinite(mesh.vertices).all()
        assert mesh.area_faces.min() > 1e-12
        assert mesh.is_winding_consistent
        assert mesh.volume > 0  # faces wind outward (inward winding gives a negative volume)
        uv = mesh.visual.uv
        assert uv.shape == (len(mesh.vertices), 2)
        assert uv.min() >= 0.0 and uv.max() <= 1.0
        texture = _texture(asset)
        assert texture.ndim == 3 and texture.shape[2] == 3 and texture.std() > 20
        assert list(mesh.visual.material.baseColorFactor) == [255, 255, 255, 255]


@pytest.mark.parametrize("name", sorted(BOUNDS_M))
def test_texture_variants_differ(library, name) -> None:
    textures = [_texture(asset).astype(int) for asset in library[name]]
    for first in range(len(textures)):
        for second in range(first + 1, len(textures)):
            assert np.abs(textures[first] - textures[second]).mean() > 20


def test_cereal_box_volume_is_its_size() -> None:
    assert np.isclose(cereal_box().mesh.volume, 0.19 * 0.07 * 0.27)


@pytest.mark.parametrize("name", sorted(BOUNDS_M))
def test_a_ray_down_the_axis_meets_the_top_or_an_inner_floor(library, name) -> None:
    mesh = library[name][0].mesh
    top = mesh.bounds[1, 2]
    locations, _, faces = mesh.ray.intersects_location([[0.0, 0.0, top + 0.1]], [[0.0, 0.0, -1.0]])
    first = np.argmax(locations[:, 2])
    assert np.isclose(locations[first, 2], AXIS_TOP_M[name], atol=1e-3)
    assert mesh.face_normals[faces[first], 2] > 0.9  # the surface seen from above faces up
    assert locations[:, 2].min() < 0.005  # then the underside, at the base
    if name in INNER_FLOOR_M:
        assert 0.0 < locations[first, 2] < 0.5 * top  # hollow: the inner floor is well below the rim


@pytest.mark.parametrize("name", sorted(BOUNDS_M))
@pytest.mark.parametrize("degrees", [0.0, 35.0, 90.0])
def test_silhouettes_match_ray_casting(renderer, library, name, degrees) -> None:
    asset = library[name][0]
    pose = _viewed_from_above((0.0, 0.05, 0.6), degrees)
    out = renderer.render(NYU, asset, pose, Lighting())
    mesh = asset.mesh.copy()
    mesh.apply_transform(pose)
    truth = raycast(NYU, [mesh]).depth_m
    iou = (out.mask & (truth > 0)).sum() / (out.mask | (truth > 0)).sum()
    assert iou > 0.99
    # culling keeps only the faces facing the camera: were any inside out, depth would be too far
    both = out.mask & (truth > 0)
    assert np.percentile(np.abs(out.depth_m - truth)[both], 99) < 2e-3


@pytest.mark.parametrize("name", sorted(INNER_FLOOR_M))
def test_looking_down_into_a_vessel_shows_its_inner_floor(renderer, library, name) -> None:
    pose = _viewed_from_above((0.0, 0.0, 0.4), 90.0)
    out = renderer.render(NYU, library[name][0], pose, Lighting())
    centre = round(NYU.cy), round(NYU.cx)
    assert np.isclose(out.depth_m[centre], 0.4 - INNER_FLOOR_M[name], atol=1e-3)


def test_cereal_box_front_print_is_upright_and_not_mirrored(renderer) -> None:
    out = renderer.render(NYU, cereal_box(), upright_at((0.0, 0.1, 0.6)), Lighting())
    rows, cols = np.nonzero(out.mask)
    top, bottom, left, right = rows.min(), rows.max(), cols.min(), cols.max()
    band = out.rgb[top + 3 : top + 10, left + 3 : right - 3]
    assert band.min(axis=2).mean() > 0.3  # the white brand band runs along the top
    front = out.rgb[top:bottom, left:right]
    yellow = (front[..., 0] > 0.4) & (front[..., 1] > 0.4) & (front[..., 2] < 0.15)
    _, yellow_cols = np.nonzero(yellow[: len(front) // 2])
    # the NEW! starburst sits on the right: the densest eighth of the yellow print (the box has
    # yellow lettering across it too) is in the right half
    counts, _ = np.histogram(yellow_cols, bins=8, range=(0, front.shape[1]))
    assert np.argmax(counts) >= 4 and counts[4:].sum() > 1.5 * counts[:4].sum()


def test_mug_handle_is_on_the_right_seen_from_the_front(renderer, library) -> None:
    pose = upright_at((0.0, 0.05, 0.5))
    out = renderer.render(NYU, library["mug"][0], pose, Lighting())
    _, cols = np.nonzero(out.mask)
    # the mug's axis projects onto the principal point's column; the handle (+x) shows on the right
    assert cols.max() - NYU.cx > 1.5 * (NYU.cx - cols.min())
