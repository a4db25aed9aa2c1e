"""A cache on disk for results that are slow to compute and fixed by their inputs (the stable
poses of a mesh, a scene's analysis): arrays in ``.npz`` files (no pickles) named by a SHA-256
of the inputs. Records (dataclasses of known classes, tuples, numbers, arrays, k-d trees,
shapely geometries; see encode_record) are kept as arrays too, with their structure as JSON.

The folder is ``$SCENE3D_CACHE`` (if set and not empty), else ``$XDG_CACHE_HOME/scene3d``,
else ``~/.cache/scene3d``; ``SCENE3D_CACHE=off`` (any case) turns the cache off. A command's
output folder may not hold the cache folder (scene3d.cli refuses it, as it refuses the
catalog). The cache only ever saves time: an entry that cannot be read in any way (permissions,
damage, another layout, implausible values) is computed again and replaced, and a folder that
cannot be written is left alone (the result is still returned). Entries are written atomically,
so processes sharing the folder never read half an entry.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import hashlib
import io
import json
import os
import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from scipy.spatial import cKDTree

from scene3d.errors import JobError
from scene3d.store.atomic import write_bytes_atomic

CACHE_VERSION = 2
"""Part of every key: raise it when a cached computation changes."""


def cache_dir() -> Path | None:
    """The cache folder (see the module docstring), or None when the cache is off."""
    override = os.environ.get("SCENE3D_CACHE", "").strip()
    if override.lower() == "off":
        return None
    if override:
        return Path(override)
    return Path(os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")) / "scene3d"


def cache_key(*parts: bytes | str) -> str:
    """64 hex digits naming the inputs ``parts`` (and CACHE_VERSION)."""
    digest = hashlib.sha256(f"scene3d-cache-{CACHE_VERSION}".encode())
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


MAX_ENTRY_BYTES = 1 << 27
"""Largest cache entry written or read (128 MiB, its arrays uncompressed as written); a larger
file, or one with compressed members (a small file can unpack to gigabytes), is taken for damage
and replaced."""


_KEY = "key"
"""The entry holding an entry's own key (hex digits as uint8): a file renamed or copied over
another entry's name is not believed."""


def _read_entry(path: Path | None, key: str) -> dict[str, np.ndarray] | None:
    """Every array of the entry at ``path`` (but its key); None if there is none, it cannot be
    read, it is a symbolic link, or it was written for another key."""
    if path is None:
        return None
    try:
        if not path.is_symlink() and path.is_file() and path.stat().st_size <= MAX_ENTRY_BYTES:
            with zipfile.ZipFile(path) as archive:  # as written: arrays stored, not compressed
                members = archive.infolist()
            if all(m.compress_type == zipfile.ZIP_STORED for m in members) and (
                sum(m.file_size for m in members) <= MAX_ENTRY_BYTES
            ):
                with np.load(path, allow_pickle=False) as entry:
                    arrays = {name: entry[name] for name in entry.files}
                if arrays.pop(_KEY, np.zeros(0, np.uint8)).tobytes() == key.encode():
                    return arrays
    except Exception:  # unreadable in any way (permissions, damage, odd dtypes): computed again
        pass
    return None


def _write_entry(
    path: Path | None, key: str, arrays: dict[str, np.ndarray], limit_bytes: int | None = None
) -> None:
    """Store ``arrays`` at ``path`` as the entry of ``key`` (if the cache is on and writable);
    with ``limit_bytes``, the entries of its folder least recently used are then deleted until
    the folder holds no more."""
    if path is None:
        return
    buffer = io.BytesIO()
    stored = {name: np.asarray(array) for name, array in arrays.items()}
    np.savez(buffer, **stored, **{_KEY: np.frombuffer(key.encode(), np.uint8)})
    if buffer.tell() > MAX_ENTRY_BYTES:  # it would never be read back
        return
    with contextlib.suppress(JobError, OSError):  # an unwritable cache costs time, never the result
        write_bytes_atomic(path, buffer.getvalue())
        if limit_bytes is not None:
            _prune(path.parent, limit_bytes)


def _prune(folder: Path, limit_bytes: int) -> None:
    """Delete the oldest entries (by modification time, which a read renews) of ``folder``
    until its entries take at most ``limit_bytes``; other processes may delete them too. Only
    files named as entries are counted or deleted (a link is deleted, never what it names)."""
    entries = []
    for path in folder.glob("*.npz"):
        if not _ENTRY_NAME.fullmatch(path.name):
            continue
        with contextlib.suppress(OSError):
            status = path.stat()
            entries.append((status.st_mtime_ns, status.st_size, path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries, key=lambda entry: entry[:2]):
        if total <= limit_bytes:
            break
        with contextlib.suppress(OSError):
            path.unlink()
        total -= size


_ENTRY_NAME = re.compile(r"[0-9a-f]{64}\.npz")


def _entry_path(namespace: str, key: str) -> Path | None:
    """Where the entry of ``key`` lives; None when the cache is off, or the namespace's folder
    is a symbolic link (writing and pruning there could reach outside the cache)."""
    folder = cache_dir()
    if folder is None:
        return None
    try:
        if (folder / namespace).is_symlink():
            return None
    except OSError:  # a folder that cannot be looked into (a path too long): no cache
        return None
    return folder / namespace / f"{key}.npz"


def cached_arrays(
    namespace: str,
    key: str,
    names: tuple[str, ...],
    compute: Callable[[], dict[str, np.ndarray]],
    valid: Callable[[dict[str, np.ndarray]], bool] = lambda arrays: True,
) -> dict[str, np.ndarray]:
    """The arrays ``names`` that ``compute()`` returns for ``key``, read from the cache when an
    entry holds exactly those names and ``valid`` accepts them (shapes, finiteness), else
    computed and stored there."""
    path = _entry_path(namespace, key)
    found = _read_entry(path, key)
    if found is not None and set(found) == set(names):
        try:
            if valid(found):
                return found
        except Exception:  # values valid() cannot even look at: computed again
            pass
    arrays = compute()
    _write_entry(path, key, {name: arrays[name] for name in names})
    return arrays


_RECORD = "record"
"""The entry holding a record's structure (JSON, UTF-8 bytes as uint8)."""


def encode_record(value: Any) -> dict[str, np.ndarray]:
    """``value`` as arrays: its structure as JSON under "record", its arrays beside it.

    Kept exactly: None, bools, ints, floats (inf and nan too), strings, tuples, lists, dicts,
    enums, numpy arrays and scalars (dtype and all), scipy k-d trees (their points: the tree is
    built again, split at sliding midpoints, fast to build; a query's answer does not depend on
    the tree's shape), shapely geometries (as WKB) and dataclasses
    (their init fields; decode_record builds them through their constructor; an object met
    twice is one object again). TypeError for anything else.
    """
    arrays: dict[str, np.ndarray] = {}
    records: dict[int, int] = {}

    names: dict[int, str] = {}

    def stored(array: np.ndarray) -> str:
        """The name of ``array``'s entry (one array held twice is stored once, and comes back
        as one array)."""
        if id(array) not in names:
            names[id(array)] = f"a{len(arrays)}"
            arrays[names[id(array)]] = array
        return names[id(array)]

    def node(item: Any) -> Any:
        if isinstance(item, np.ndarray):
            return {"t": "array", "v": stored(item)}
        if isinstance(item, np.generic):  # before float: numpy's float64 is one
            return {"t": "scalar", "v": stored(np.asarray(item))}
        if isinstance(item, enum.Enum):  # before str: a str enum is one
            return {"t": "enum", "n": type(item).__qualname__, "v": node(item.value)}
        if item is None or isinstance(item, (bool, int, float, str)):
            return item
        if type(item) in (tuple, list):  # exactly: a subclass would come back as its base
            return {"t": type(item).__name__, "v": [node(i) for i in item]}
        if type(item) is dict:
            return {"t": "dict", "v": [[node(k), node(v)] for k, v in item.items()]}
        if isinstance(item, cKDTree):
            return {"t": "kdtree", "v": stored(np.asarray(item.data))}
        if isinstance(item, shapely.Geometry):
            return {"t": "geometry", "v": stored(np.frombuffer(shapely.to_wkb(item), np.uint8))}
        if dataclasses.is_dataclass(item) and not isinstance(item, type):
            if id(item) in records:  # one object twice (a target among all surfaces) stays one
                return {"t": "ref", "v": records[id(item)]}
            number = records[id(item)] = len(records)
            fields = {f.name: node(getattr(item, f.name)) for f in dataclasses.fields(item) if f.init}
            return {"t": "class", "n": type(item).__qualname__, "v": fields, "i": number}
        raise TypeError(f"cannot keep a {type(item).__qualname__} in the cache")

    structure = json.dumps(node(value), separators=(",", ":")).encode()
    return {_RECORD: np.frombuffer(structure, np.uint8), **arrays}


def record_digest(value: Any) -> str:
    """A SHA-256 (hex) over a record's whole content (see encode_record): equal for records
    that encode_record keeps as the same arrays."""
    digest = hashlib.sha256()
    for name, array in encode_record(value).items():
        digest.update(f"{name} {array.dtype.str} {array.shape}\n".encode())
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def decode_record(arrays: dict[str, np.ndarray], classes: tuple[type, ...]) -> Any:
    """The value encode_record stored as ``arrays``; dataclasses and enums only of ``classes``
    (by name: an entry names no code to run). ValueError (or the constructors' errors) for an
    entry that does not decode."""
    known = {cls.__qualname__: cls for cls in classes}
    records: dict[Any, Any] = {}
    built: dict[tuple[str, Any], Any] = {}

    def array(name: Any) -> np.ndarray:
        if not isinstance(name, str) or name == _RECORD or name not in arrays:
            raise ValueError(f"the record names a missing array {name!r}")
        return arrays[name]

    def kind(name: Any) -> type:
        if name not in known:
            raise ValueError(f"the record names an unknown class {name!r}")
        return known[name]

    def value(item: Any) -> Any:
        if not isinstance(item, dict):
            return item
        tag, inner = item.get("t"), item.get("v")
        if tag == "array":
            return array(inner)
        if tag == "scalar":
            return array(inner)[()]
        if tag == "enum":
            return kind(item.get("n"))(value(inner))
        if tag in ("tuple", "list"):
            return {"tuple": tuple, "list": list}[tag](value(i) for i in inner)
        if tag == "dict":
            return {value(k): value(v) for k, v in inner}
        if tag in ("kdtree", "geometry"):  # built once per array: the work stays within the entry's size
            if (tag, inner) not in built:
                built[tag, inner] = (
                    cKDTree(array(inner), balanced_tree=False)
                    if tag == "kdtree"
                    else shapely.from_wkb(array(inner).tobytes())
                )
                if tag == "geometry":
                    shapely.prepare(built[tag, inner])
            return built[tag, inner]
        if tag == "class":
            record = kind(item.get("n"))(**{name: value(v) for name, v in inner.items()})
            records[item.get("i")] = record
            return record
        if tag == "ref":
            if inner not in records:
                raise ValueError(f"the record refers to an object {inner!r} it has not held before")
            return records[inner]
        raise ValueError(f"the record holds an unknown node {tag!r}")

    if _RECORD not in arrays:
        raise ValueError("the entry holds no record")
    return value(json.loads(arrays[_RECORD].tobytes()))


def cached_record(
    namespace: str,
    key: str,
    compute: Callable[[], Any],
    classes: tuple[type, ...],
    valid: Callable[[Any], bool] = lambda value: True,
    limit_bytes: int | None = None,
) -> Any:
    """What ``compute()`` returns for ``key`` (a record encode_record keeps), read from the cache
    when an entry decodes (with ``classes``, see decode_record) and ``valid`` accepts the
    value, else computed and stored there. ``limit_bytes`` bounds the namespace's folder: the
    entries least recently used go first."""
    path = _entry_path(namespace, key)
    found = _read_entry(path, key)
    if found is not None:
        try:
            value = decode_record(found, classes)
            if valid(value):
                with contextlib.suppress(OSError, NotImplementedError):  # marks it used, for _prune
                    os.utime(path, follow_symlinks=False)
                return value
        except Exception:  # a damaged or foreign entry, whatever it raises: computed again
            pass
    value = compute()
    _write_entry(path, key, encode_record(value), limit_bytes)
    return value
