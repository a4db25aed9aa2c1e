"""Scene analyses and preparations kept in the cache (scene3d.io.analyses) and the record
codec under them (scene3d.store.cache): a hit is the computed result to the bit, a changed input
is never answered from an old entry, and an entry names no code to run."""

from __future__ import annotations

import dataclasses
import enum
import json
import os
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from scene3d.geometry import analyse_scene
from scene3d.io import analyses, catalog
from scene3d.io.analyses import analysed_scene, prepared_scene
from scene3d.io.files import json_bytes
from scene3d.pipeline import CompositeParams, Compositor, prepare_scene
from scene3d.scene import Scene
from scene3d.store import cache
from scene3d.store.cache import cached_record, decode_record, encode_record, record_digest
from scene3d.writers.dataset import DatasetSpec, encode_image


class _Colour(enum.Enum):
    RED = "red"


@dataclasses.dataclass(frozen=True, eq=False)
class _Leaf:
    values: np.ndarray
    scale: np.float32
    colour: _Colour


@dataclasses.dataclass(frozen=True, eq=False)
class _Node:
    leaves: tuple[_Leaf, ...]
    by_index: dict[int, _Leaf]
    tree: cKDTree | None
    outline: shapely.Geometry
    numbers: list[float]
    label: str | None = None


_CLASSES = (_Node, _Leaf, _Colour)


def _record() -> _Node:
    leaf = _Leaf(np.arange(6, dtype=np.uint16).reshape(2, 3), np.float32(0.1), _Colour.RED)
    other = _Leaf(leaf.values, np.float32(-2.5), _Colour.RED)  # the same array as leaf's
    ring = shapely.Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.2, 0.2), (0.4, 0.2), (0.3, 0.4)]])
    points = np.random.default_rng(0).random((50, 2))
    return _Node((leaf, other), {3: leaf}, cKDTree(points), ring, [np.inf, -0.0, 1 / 3, np.nan], None)


def test_a_record_comes_back_exactly() -> None:
    original = _record()
    back = decode_record(encode_record(original), _CLASSES)
    first, second = back.leaves
    assert first.values.dtype == np.uint16 and np.array_equal(first.values, original.leaves[0].values)
    assert type(first.scale) is np.float32 and first.scale == np.float32(0.1)
    assert first.colour is _Colour.RED
    assert back.by_index[3] is first  # one object met twice is one object again
    assert second.values is first.values  # one array held twice is one array
    assert back.outline.equals_exact(original.outline, 0.0)
    assert shapely.to_wkb(back.outline) == shapely.to_wkb(original.outline)
    queries = np.random.default_rng(1).random((200, 2))
    assert np.array_equal(back.tree.query(queries)[0], original.tree.query(queries)[0])
    assert [sorted(n) for n in back.tree.query_ball_point(queries, 0.1)] == [
        sorted(n) for n in original.tree.query_ball_point(queries, 0.1)
    ]
    assert back.numbers[:3] == [np.inf, -0.0, 1 / 3] and np.isnan(back.numbers[3])
    assert np.signbit(back.numbers[1]) and isinstance(back.numbers, list) and back.label is None
    assert record_digest(back) == record_digest(original)


@pytest.mark.parametrize("value", [{1, 2}, object(), lambda: 0, Path("x")])
def test_what_the_codec_cannot_keep_exactly_is_refused(value) -> None:
    with pytest.raises(TypeError, match="cannot keep"):
        encode_record({"value": value})


def test_an_entry_names_no_class_it_was_not_given() -> None:
    arrays = encode_record(_record())
    with pytest.raises(ValueError, match="unknown class '_Node'"):
        decode_record(arrays, (_Leaf, _Colour))


def test_a_foreign_or_damaged_entry_is_computed_again(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path / "cache"))
    calls = []

    def compute() -> _Node:
        calls.append(1)
        return _record()

    cached_record("records", "k" * 64, compute, _CLASSES)
    entry = tmp_path / "cache" / "records" / f"{'k' * 64}.npz"
    assert entry.is_file()
    cached_record("records", "k" * 64, compute, _CLASSES)
    assert len(calls) == 1
    assert isinstance(cached_record("records", "k" * 64, compute, (_Leaf, _Colour)), _Node)  # names _Node
    entry.write_bytes(entry.read_bytes()[:100])
    assert cached_record("records", "k" * 64, compute, _CLASSES).label is None
    assert cached_record("records", "k" * 64, compute, _CLASSES, valid=lambda node: False) is not None
    assert len(calls) == 4


def test_a_bounded_namespace_drops_its_least_recently_used_entries(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    big = np.zeros(100_000, np.uint8)  # an entry of about 100 kB
    for index, key in enumerate("abc"):
        cached_record("bounded", key * 64, lambda: big, (), limit_bytes=250_000)
        (tmp_path / "bounded" / f"{key * 64}.npz").touch()
        if index == 1:
            cached_record("bounded", "a" * 64, lambda: pytest.fail("a hit"), (), limit_bytes=250_000)
    assert sorted(p.name[0] for p in (tmp_path / "bounded").iterdir()) == ["a", "c"]


@pytest.fixture(scope="module")
def kitchen() -> Scene:
    return catalog.load_scene("demo_kitchen_0001")


def test_a_cached_analysis_and_preparation_make_the_same_composite(
    kitchen: Scene, renderer, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    params = CompositeParams()
    assets = catalog.load_objects(["soda_can", "mug", "bowl"])
    spec = DatasetSpec.for_assets(assets, (kitchen.scene_id,))
    made = []
    for attempt in range(2):  # computed, then read back
        if attempt == 1:
            monkeypatch.setattr(analyses, "analyse_scene", lambda *a: pytest.fail("analysed again"))
            monkeypatch.setattr(analyses, "prepare_scene", lambda *a: pytest.fail("prepared again"))
        geometry = analysed_scene(kitchen)
        preparation = prepared_scene(kitchen, geometry, params)
        assert preparation.space.surfaces is geometry.targets
        composite = Compositor(renderer, params).make(preparation, assets, 4, np.random.default_rng(5))
        made.append(
            (
                encode_record(geometry),
                encode_record(_kept(preparation)),
                encode_image(0, composite, [0, 5], spec),
            )
        )
    assert len(list((tmp_path / "scenes").iterdir())) == 2
    assert _same(made[0][0], made[1][0]) and _same(made[0][1], made[1][1])
    assert made[0][2].files == made[1][2].files
    assert json_bytes(made[0][2].record) == json_bytes(made[1][2].record)


def test_a_changed_scene_or_code_is_not_answered_from_an_old_entry(
    kitchen: Scene, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    first = analysed_scene(kitchen)
    depth = kitchen.depth_m.copy()
    depth[depth > 0] *= 1.5  # the same picture of a room half as large again
    farther = analysed_scene(dataclasses.replace(kitchen, depth_m=depth))
    assert record_digest(farther) != record_digest(first)
    monkeypatch.setattr(analyses, "code_digest", lambda: "another version")
    assert len(list((tmp_path / "scenes").iterdir())) == 2
    analysed_scene(kitchen)
    assert len(list((tmp_path / "scenes").iterdir())) == 3


def test_a_compressed_entry_is_not_unpacked(tmp_path: Path, monkeypatch) -> None:
    """A small file that would unpack to far more (a zip bomb) is computed again, not read."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    entry = tmp_path / "records" / f"{'z' * 64}.npz"
    entry.parent.mkdir(parents=True)
    np.savez_compressed(
        entry, **encode_record(_Leaf(np.zeros(10**6, np.uint8), np.float32(1.0), _Colour.RED))
    )
    fresh = _Leaf(np.ones(3, np.uint8), np.float32(2.0), _Colour.RED)
    assert cached_record("records", "z" * 64, lambda: fresh, _CLASSES).scale == np.float32(2.0)
    assert cached_record("records", "z" * 64, lambda: pytest.fail("a miss"), _CLASSES).scale == 2.0


def test_an_entry_too_large_to_read_back_is_not_written(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    monkeypatch.setattr(cache, "MAX_ENTRY_BYTES", 1000)
    cached_record("records", "b" * 64, lambda: np.zeros(2000, np.uint8), ())
    cached_record("records", "s" * 64, lambda: np.zeros(10, np.uint8), ())
    assert [p.name[0] for p in (tmp_path / "records").iterdir()] == ["s"]


def test_an_entry_under_another_name_is_not_believed(tmp_path: Path, monkeypatch) -> None:
    """Entries renamed or copied over each other (the kitchen's analysis under the office's key)
    hold their own key, so each is computed again."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    one = cached_record("records", "1" * 64, lambda: _Leaf(np.zeros(1), np.float32(1), _Colour.RED), _CLASSES)
    cached_record("records", "2" * 64, lambda: _Leaf(np.zeros(1), np.float32(2), _Colour.RED), _CLASSES)
    folder = tmp_path / "records"
    (folder / f"{'2' * 64}.npz").replace(folder / f"{'1' * 64}.npz")
    again = cached_record(
        "records", "1" * 64, lambda: _Leaf(np.zeros(1), np.float32(1), _Colour.RED), _CLASSES
    )
    assert again.scale == one.scale == np.float32(1)


def test_a_linked_folder_or_entry_never_reaches_outside_the_cache(tmp_path: Path, monkeypatch) -> None:
    """A namespace folder that is a link is not used (pruning there deleted files outside);
    a read does not touch a linked entry's target."""
    cache_folder, victim = tmp_path / "cache", tmp_path / "victim"
    victim.mkdir()
    old = victim / f"{'0' * 64}.npz"
    old.write_bytes(b"x" * 5000)
    os.utime(old, (0, 0))
    cache_folder.mkdir()
    (cache_folder / "bounded").symlink_to(victim)
    monkeypatch.setenv("SCENE3D_CACHE", str(cache_folder))
    assert cached_record("bounded", "a" * 64, lambda: np.zeros(3), (), limit_bytes=10).shape == (3,)
    assert sorted(p.name for p in victim.iterdir()) == [old.name]
    elsewhere = tmp_path / "elsewhere.npz"
    cached_record("plain", "b" * 64, lambda: np.zeros(3), ())
    (cache_folder / "plain" / f"{'b' * 64}.npz").replace(elsewhere)
    os.utime(elsewhere, (0, 0))
    (cache_folder / "plain" / f"{'b' * 64}.npz").symlink_to(elsewhere)
    cached_record("plain", "b" * 64, lambda: np.zeros(3), ())
    assert elsewhere.stat().st_mtime == 0


def test_one_array_named_by_many_nodes_is_decoded_once(monkeypatch) -> None:
    """A record naming one large array as a thousand k-d trees (a small entry, hours of work if
    each were decoded) builds one tree."""
    arrays = encode_record((cKDTree(np.zeros((4, 2))),))
    record = json.loads(arrays["record"].tobytes())
    record["v"] = record["v"] * 1000
    arrays["record"] = np.frombuffer(json.dumps(record).encode(), np.uint8)
    built = []
    monkeypatch.setattr(cache, "cKDTree", lambda points, **options: built.append(1) or cKDTree(points))
    trees = decode_record(arrays, ())
    assert len(trees) == 1000 and len(built) == 1


def _kept(prepared):
    """What the cache keeps of a PreparedScene: all but the scene, its geometry and the surfaces
    (the key stands for them)."""
    space = dataclasses.replace(prepared.space, surfaces=())
    return dataclasses.replace(prepared, scene=None, geometry=None, space=space)


def _same(one: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> bool:
    """Whether two encoded records are the same to the bit."""
    return list(one) == list(other) and all(
        one[n].dtype == other[n].dtype
        and one[n].shape == other[n].shape
        and one[n].tobytes() == other[n].tobytes()
        for n in one
    )


def test_a_preparation_is_the_same_to_the_bit_run_after_run(kitchen: Scene) -> None:
    """The supported cells' clearances come from scipy's exact distance transform: OpenCV's
    precise one gives two answers for the same cells now and then (clearances 2e-6 apart)."""
    geometry = analyse_scene(kitchen)
    first = encode_record(prepare_scene(kitchen, geometry, CompositeParams()))
    for _ in range(5):
        assert _same(encode_record(prepare_scene(kitchen, geometry, CompositeParams())), first)


def _tampered_geometry(geometry, how: str):
    surface = geometry.surfaces[0]
    if how == "mask as uint8":
        surface = dataclasses.replace(surface, mask=surface.mask.astype(np.uint8))
    elif how == "nan normal":
        surface = dataclasses.replace(surface, normal=np.full(3, np.nan))
    elif how == "gravity not unit":
        return dataclasses.replace(geometry, gravity=dataclasses.replace(geometry.gravity, down=np.ones(3)))
    elif how == "a target not among the surfaces":
        return dataclasses.replace(geometry, targets=(dataclasses.replace(geometry.targets[0]),))
    return dataclasses.replace(geometry, surfaces=(surface, *geometry.surfaces[1:]))


def _tampered_preparation(prepared, how: str):
    space = prepared.space
    if how == "pixel index out of range":
        space = dataclasses.replace(
            space, pixel_indices=(space.pixel_indices[0] + 10**9, *space.pixel_indices[1:])
        )
    elif how == "float pixel indices":
        space = dataclasses.replace(space, pixel_indices=tuple(i.astype(float) for i in space.pixel_indices))
    elif how == "a point for an outline":
        space = dataclasses.replace(space, outline=(shapely.Point(0, 0), *space.outline[1:]))
    elif how == "occlusion as text":
        occlusion = dataclasses.replace(
            prepared.occlusion, surface_m=prepared.occlusion.surface_m.astype("U1")
        )
        return dataclasses.replace(prepared, occlusion=occlusion)
    elif how == "no sensor profile":
        return dataclasses.replace(prepared, blur_noise=None)
    return dataclasses.replace(prepared, space=space)


def _rewrite(entry: Path, value) -> None:
    np.savez(entry, **encode_record(value), key=np.frombuffer(entry.stem.encode(), np.uint8))


@pytest.mark.parametrize(
    "how",
    [
        "mask as uint8",
        "nan normal",
        "gravity not unit",
        "a target not among the surfaces",
        "pixel index out of range",
        "float pixel indices",
        "a point for an outline",
        "occlusion as text",
        "no sensor profile",
    ],
)
def test_a_tampered_scene_entry_of_the_right_layout_is_computed_again(
    kitchen: Scene, tmp_path: Path, monkeypatch, how: str
) -> None:
    """Entries that decode but hold what the code never makes: each is computed again, neither
    a traceback nor a different dataset."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path))
    params = CompositeParams()
    geometry = analysed_scene(kitchen)
    (geometry_entry,) = (tmp_path / "scenes").iterdir()
    prepared = prepared_scene(kitchen, geometry, params)
    (preparation_entry,) = set((tmp_path / "scenes").iterdir()) - {geometry_entry}
    fresh = encode_record(geometry), encode_record(_kept(prepared))
    if how in ("mask as uint8", "nan normal", "gravity not unit", "a target not among the surfaces"):
        _rewrite(geometry_entry, _tampered_geometry(geometry, how))
    else:
        _rewrite(preparation_entry, _tampered_preparation(_kept(prepared), how))
    again = analysed_scene(kitchen)
    assert _same(encode_record(again), fresh[0])
    assert _same(encode_record(_kept(prepared_scene(kitchen, again, params))), fresh[1])
