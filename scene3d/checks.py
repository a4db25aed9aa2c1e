"""Checks of values read back from outside the process (the cache's records): type, dtype,
dimensions, finiteness. The records' ``plausible`` methods are built from them
(SceneGeometry.plausible, PreparedScene.plausible, ...). Bottom layer: numpy only."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def is_array(value: object, kind: str, ndim: int, finite: bool = False) -> bool:
    """Whether ``value`` is an array of dtype kind ``kind`` ("f", "i", "b") and ``ndim``
    dimensions (all values finite, with ``finite``)."""
    return (
        isinstance(value, np.ndarray)
        and value.dtype.kind == kind
        and value.ndim == ndim
        and (not finite or bool(np.all(np.isfinite(value))))
    )


def is_vector(value: object) -> bool:
    """A finite float vector (3,)."""
    return is_array(value, "f", 1, finite=True) and value.shape == (3,)


def is_points(value: object) -> bool:
    """Finite plane points (N, 2)."""
    return is_array(value, "f", 2, finite=True) and value.shape[1] == 2


def is_number(value: object) -> bool:
    """A finite int or float (a bool is not one)."""
    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and np.isfinite(value)


def is_optional(value: object, check: Callable[[object], bool]) -> bool:
    """None, or a value ``check`` accepts."""
    return value is None or check(value)
