"""The cache on disk only ever saves time: a hit gives the very arrays computing gives, and a
damaged entry or an unwritable folder costs a recomputation, never a wrong or missing result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from scene3d.library import mug
from scene3d.objects import ObjectAsset
from scene3d.store.cache import cache_key, cached_arrays


def _own_key(entry: Path) -> np.ndarray:
    """The key member of a cache entry named ``entry`` (so a tampered entry passes as its own)."""
    return np.frombuffer(entry.stem.encode(), np.uint8)


def _poses(asset: ObjectAsset) -> list[tuple[np.ndarray, float]]:
    return [(p.transform, p.probability) for p in asset.resting_poses]


@pytest.fixture
def cache(tmp_path: Path, monkeypatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("SCENE3D_CACHE", str(folder))
    return folder


def test_stable_poses_come_from_the_cache_unchanged(cache: Path, monkeypatch) -> None:
    computed = _poses(mug(0))
    assert len(computed) > 1
    entries = list((cache / "stable_poses").glob("*.npz"))
    assert len(entries) == 1

    def no_search(*args, **kwargs):
        raise AssertionError("searched again although the cache holds the result")

    monkeypatch.setattr(trimesh.poses, "compute_stable_poses", no_search)
    for (transform, probability), (again, again_probability) in zip(computed, _poses(mug(1)), strict=True):
        assert np.array_equal(transform, again)
        assert probability == again_probability


def test_a_damaged_entry_is_computed_again_and_replaced(cache: Path) -> None:
    key = cache_key("test", b"inputs")
    calls = []

    def compute() -> dict[str, np.ndarray]:
        calls.append(1)
        return {"a": np.arange(5.0), "b": np.eye(2)}

    first = cached_arrays("test", key, ("a", "b"), compute)
    entry = cache / "test" / f"{key}.npz"
    entry.write_bytes(entry.read_bytes()[:40])  # truncated
    second = cached_arrays("test", key, ("a", "b"), compute)
    assert len(calls) == 2
    assert np.array_equal(first["a"], second["a"]) and np.array_equal(first["b"], second["b"])
    third = cached_arrays("test", key, ("a", "b"), compute)
    assert len(calls) == 2  # the entry was replaced by a whole one
    assert np.array_equal(third["b"], np.eye(2))
    # an entry of another layout (other names) is not taken either
    cached_arrays("test", key, ("a",), lambda: {"a": np.zeros(1)})
    assert len(calls) == 2


def test_an_unwritable_or_disabled_cache_still_gives_the_result(tmp_path: Path, monkeypatch) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setenv("SCENE3D_CACHE", str(blocker))
    result = cached_arrays("test", cache_key("x"), ("a",), lambda: {"a": np.ones(3)})
    assert np.array_equal(result["a"], np.ones(3))
    assert blocker.read_text().startswith("a file")
    monkeypatch.setenv("SCENE3D_CACHE", "off")
    assert np.array_equal(
        cached_arrays("test", cache_key("x"), ("a",), lambda: {"a": np.ones(3)})["a"], np.ones(3)
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-folder"]


def test_keys_tell_apart_what_concatenation_would_not() -> None:
    assert cache_key(b"ab", b"c") != cache_key(b"a", b"bc")
    assert cache_key("x") == cache_key(b"x")


def test_a_tampered_entry_of_the_right_layout_is_not_believed(cache: Path) -> None:
    """An entry with the right names but impossible poses (not rigid, a probability of 7) or
    the wrong shapes is computed again, and the poses are trimesh's."""
    computed = _poses(mug(0))
    (entry,) = (cache / "stable_poses").glob("*.npz")
    for transforms, probabilities in (
        (np.full((2, 4, 4), 3.0), np.array([0.5, 0.5])),
        (np.tile(np.eye(4), (2, 1, 1)), np.array([7.0, 0.5])),
        (np.eye(4), np.array([1.0])),
    ):
        np.savez(entry, transforms=transforms, probabilities=probabilities, key=_own_key(entry))
        again = _poses(mug(0))
        assert len(again) == len(computed)
        for (a, pa), (b, pb) in zip(again, computed, strict=True):
            assert np.array_equal(a, b) and pa == pb


@pytest.mark.parametrize(
    "damage",
    [
        "text transforms",
        "record probabilities",
        "no pose",
        "mirror",
        "bottom row",
        "far away",
        "float16",
        "zero",
    ],
)
def test_implausible_cached_poses_are_searched_again(cache: Path, damage: str) -> None:
    """Tampered entries of the right layout: each must be found implausible, not read as poses."""
    computed = _poses(mug(0))
    (entry,) = (cache / "stable_poses").glob("*.npz")
    with np.load(entry) as original:
        transforms, probabilities = original["transforms"].copy(), original["probabilities"].copy()
    if damage == "text transforms":
        transforms = transforms.astype(str)
    elif damage == "record probabilities":
        probabilities = probabilities.astype([("a", "f8")])
    elif damage == "no pose":
        transforms, probabilities = transforms[:0], probabilities[:0]
    elif damage == "mirror":
        transforms[:, :3, 0] *= -1
    elif damage == "bottom row":
        transforms[:, 3] = 5.0
    elif damage == "far away":
        transforms[:, :3, 3] = 1e300
    elif damage == "float16":
        transforms = transforms.astype(np.float16)
    else:
        probabilities[:] = 0.0
    np.savez(entry, transforms=transforms, probabilities=probabilities, key=_own_key(entry))
    again = _poses(mug(0))
    assert [p for _, p in again] == [p for _, p in computed]
    assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(again, computed, strict=True))


def test_a_cache_folder_that_cannot_be_looked_into_still_gives_the_result(
    tmp_path: Path, monkeypatch
) -> None:
    """A path too long for the file system (stat raised, not only opening)."""
    monkeypatch.setenv("SCENE3D_CACHE", str(tmp_path / ("a" * 300)))
    result = cached_arrays("test", cache_key("x"), ("a",), lambda: {"a": np.ones(2)})
    assert np.array_equal(result["a"], np.ones(2))


@pytest.mark.parametrize("value", ["off", "OFF", " Off "])
def test_off_in_any_case_turns_the_cache_off(tmp_path: Path, monkeypatch, value: str) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SCENE3D_CACHE", value)
    cached_arrays("test", cache_key("x"), ("a",), lambda: {"a": np.ones(2)})
    assert list(tmp_path.iterdir()) == []
