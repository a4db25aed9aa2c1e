"""Settings records from YAML or JSON mappings: one typed validator for every settings dataclass.

A settings record is a frozen dataclass whose fields have defaults (or are required) and type
hints among: ``bool``, ``int``, ``float``, ``str``, ``Path``, ``X | None``, ``tuple[X, ...]``,
fixed ``tuple[X, Y]``, ``dict[str, X]`` and nested settings dataclasses (from nested mappings).
:func:`from_mapping` checks every key against the fields and every value against its hint, and
names the file and the key in a one-line InputError.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from scene3d.errors import InputError, excerpt, key_text

T = TypeVar("T")


def from_mapping(cls: type[T], values: object, where: str, prefix: str = "") -> T:
    """An instance of the dataclass ``cls`` from ``values``, a mapping of its field names.

    InputError naming ``where`` and the key (``prefix`` + field name) for a value that is not
    a mapping, an unknown key, a missing required field, or a value of the wrong type.
    """
    if not isinstance(values, Mapping):
        raise InputError(
            where, f"{prefix.rstrip('.') or 'settings'}: expected a mapping, got {excerpt(values)}"
        )
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted((k for k in values if k not in fields), key=str)
    if unknown:
        raise InputError(
            where,
            f"unknown key(s) {', '.join(prefix + key_text(k) for k in unknown)} "
            f"(known: {', '.join(prefix + k for k in fields)})",
        )
    kwargs = {}
    for name, f in fields.items():
        if name in values:
            kwargs[name] = coerce(hints[name], values[name], where, prefix + name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise InputError(where, f"{prefix}{name}: missing")
    return cls(**kwargs)


def describe(hint: Any) -> str:
    """What a type hint asks for, in words."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a) for a in args if a is not type(None)) + (
            " or null" if type(None) in args else ""
        )
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} values ({', '.join(describe(a) for a in args)})"
    if origin is dict:
        return f"a mapping of {describe(args[0])} to {describe(args[1])}"
    if dataclasses.is_dataclass(hint):
        return "a mapping of settings"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string", Path: "a path"}.get(
        hint, str(hint)
    )


def coerce(hint: Any, value: object, where: str, key: str) -> Any:
    """``value`` checked against the type ``hint`` (see the module docstring), converted where
    the hint asks (int to float, list to tuple, string to Path); InputError if it does not fit."""

    def wrong() -> InputError:
        return InputError(where, f"{key}: expected {describe(hint)}, got {excerpt(value)}")

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return coerce(option, value, where, key)
            except InputError:
                continue
        raise wrong()
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, where, key + ".")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise wrong()
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(args[0], v, where, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise wrong()
        return tuple(
            coerce(a, v, where, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is dict:
        if not isinstance(value, Mapping):
            raise wrong()
        return {
            coerce(args[0], k, where, f"{key} key"): coerce(args[1], v, where, f"{key}.{k}")
            for k, v in value.items()
        }
    if hint is bool:
        if not isinstance(value, bool):
            raise wrong()
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise wrong()
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise wrong()
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise wrong()
        return value
    if hint is Path:
        if not isinstance(value, str | Path) or not str(value):
            raise wrong()
        return Path(value)
    raise TypeError(f"settings field {key} has an unsupported type {hint}")
