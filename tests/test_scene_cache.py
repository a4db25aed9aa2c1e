"""Scene analyses and preparations kept in the cache (scene3d.io.analyses) and the record
codec under them (scene3d.io.cache): a hit is the computed result to the bit, a changed input
is never answered from an old entry, and an entry names no code to run."""

from __future__ import annotations

import dataclasses
import enum
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from scene3d.io import analyses, cache, catalog
from scene3d.io.analyses import analysed_scene, prepared_scene
from scene3d.io.cache import cached_record, decode_record, encode_record, record_digest
from scene3d.io.files import json_bytes
from scene3d.pipeline import CompositeParams, make_composite
from scene3d.scene import Scene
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
    for _ in range(2):  # computed, then read back
        geometry = analysed_scene(kitchen)
        preparation = prepared_scene(kitchen, geometry, params)
        assert preparation.space.surfaces is geometry.targets
        composite = make_composite(
            kitchen, geometry, assets, 4, np.random.default_rng(5), renderer, None, params, preparation
        )
        made.append(
            (record_digest(geometry), record_digest(preparation), encode_image(0, composite, [0, 5], spec))
        )
    assert len(list((tmp_path / "scenes").iterdir())) == 2
    assert made[0][:2] == made[1][:2]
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
