"""Scene ids, object names and categories, checked where they enter scene3d.

An id or name is lowercase letters, digits, ``_`` and ``-`` (at most 64, first a letter or
digit), matched against the whole string, so it can never name a path outside the catalog,
carry a line break into a message or a summary, or mean anything in a file format. A
category is free text a detector shows, but printable (no line breaks or control
characters), without spaces at its ends, and at most 64 characters.
"""

from __future__ import annotations

import re
from pathlib import Path

from scene3d.errors import InputError, excerpt

NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
"""A scene id or object name (use with fullmatch)."""
MAX_CATEGORY_CHARS = 64


def to_name(text: str, fallback: str = "scene") -> str:
    """A valid name made from any text: lowercased, runs of other characters as ``_``, at most
    64 characters (``Honey Bunches`` -> ``honey_bunches``, ``NYU0001`` -> ``nyu0001``)."""
    name = re.sub(r"[^a-z0-9_-]+", "_", text.lower()).strip("_-")[:64].rstrip("_-")
    return name or fallback


def is_name(text: object) -> bool:
    """Whether ``text`` is a valid scene id or object name, as a whole."""
    return isinstance(text, str) and NAME.fullmatch(text) is not None


def check_category(where: str | Path, category: object) -> str:
    """``category`` if it is a usable category name; InputError about ``where`` if not."""
    if (
        not isinstance(category, str)
        or not 1 <= len(category) <= MAX_CATEGORY_CHARS
        or not category.isprintable()
        or category != category.strip()
    ):
        raise InputError(
            where,
            f"a category must be 1-{MAX_CATEGORY_CHARS} printable characters without spaces at its ends, "
            f"got {excerpt(category)}",
        )
    return category
