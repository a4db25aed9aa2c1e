"""A cache on disk for results that are slow to compute and fixed by their inputs (the stable
poses of a mesh): arrays in ``.npz`` files (no pickles) named by a SHA-256 of the inputs.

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
import hashlib
import io
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from scene3d.errors import JobError
from scene3d.io.files import write_bytes_atomic

CACHE_VERSION = 1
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


MAX_ENTRY_BYTES = 1 << 26
"""Largest cache entry read (64 MiB); a larger file is taken for damage and replaced."""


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
    folder = cache_dir()
    path = None if folder is None else folder / namespace / f"{key}.npz"
    if path is not None:
        try:
            if path.is_file() and path.stat().st_size <= MAX_ENTRY_BYTES:
                with np.load(path, allow_pickle=False) as entry:
                    if set(entry.files) == set(names):
                        arrays = {name: entry[name] for name in names}
                        if valid(arrays):
                            return arrays
        except Exception:  # unreadable in any way (permissions, damage, odd dtypes): computed again
            pass
    arrays = compute()
    if path is not None:
        buffer = io.BytesIO()
        np.savez(buffer, **{name: np.asarray(arrays[name]) for name in names})
        with contextlib.suppress(JobError, OSError):  # an unwritable cache costs time, never the result
            write_bytes_atomic(path, buffer.getvalue())
    return arrays
