"""Settings records from YAML or JSON mappings: one typed validator for every settings dataclass.

A settings record is a frozen dataclass whose fields have defaults (or are required) and type
hints among: ``bool``, ``int``, ``float``, ``str``, ``Path``, ``X | None``, ``tuple[X, ...]``,
fixed ``tuple[X, Y]``, ``dict[str, X]`` and nested settings dataclasses (from nested mappings).
:func:`from_mapping` checks every key against the fields and every value against its hint, and
names the file and the key in a one-line InputError.

A field made with :func:`setting` also carries what a user sees of it: its help line and the
range or choices of its values. :func:`check_ranges` holds a record (and the records nested in
it) to those ranges, and :func:`user_settings` lists the fields a command line offers, so a
setting is declared once, where its stage reads it (see scene3d.cli.options).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

from scene3d.errors import InputError, excerpt, key_text

T = TypeVar("T")


def setting(
    default: Any,
    *,
    help: str = "",
    low: float | None = None,
    high: float | None = None,
    choices: tuple[str, ...] | None = None,
    frames_only: bool = False,
) -> Any:
    """A settings field: its default, the inclusive range ``low``-``high`` of a number or the
    ``choices`` of a string, and ``help``: a setting with help is offered on the command line
    (as ``--name`` with underscores as dashes, ``--no-name`` for a flag that is on by default),
    one without is set in job files only. ``frames_only``: the setting means nothing in a video,
    whose objects stand in its world (``sequence`` leaves it out)."""
    metadata = {"help": help, "low": low, "high": high, "choices": choices, "frames_only": frames_only}
    return dataclasses.field(default=default, metadata=metadata)


def nested(cls: type, option_prefix: str = "") -> Any:
    """A field holding the settings record ``cls`` (its defaults unless given). ``option_prefix``
    goes before the command-line options of its settings (``paste`` -> ``--paste-max-overlap``)."""
    return dataclasses.field(default_factory=cls, metadata={"option_prefix": option_prefix})


@dataclasses.dataclass(frozen=True)
class UserSetting:
    """One field of a settings tree as a user meets it.

    Attributes:
        path: the field names from the root record to it (its job-file key, joined by dots).
        option: its command-line option, ``--`` and the nested records' option prefixes and its
            name, underscores as dashes (``--no-`` before a flag that is on by default).
        hint: its type hint.
        default: its default value.
        help, low, high, choices, frames_only: from :func:`setting`.
    """

    path: tuple[str, ...]
    option: str
    hint: Any
    default: Any
    help: str
    low: float | None
    high: float | None
    choices: tuple[str, ...] | None
    frames_only: bool

    @property
    def key(self) -> str:
        """The job-file key, e.g. ``composite.placement.upright``."""
        return ".".join(self.path)

    @property
    def name(self) -> str:
        """The setting's own name, the last part of its path (the command-line option's)."""
        return self.path[-1]


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def user_settings(cls: type, path: tuple[str, ...] = (), prefix: str = "") -> Iterator[UserSetting]:
    """Every field of the settings record ``cls`` and of the records nested in it that has a
    help line, depth first in declaration order."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint, m = hints[f.name], f.metadata
        if dataclasses.is_dataclass(hint):
            inner = f"{prefix}{m['option_prefix']}_" if m.get("option_prefix") else prefix
            yield from user_settings(hint, (*path, f.name), inner)
        elif m.get("help"):
            default = _default(f)
            negated = "no_" if hint is bool and default is True else ""
            option = "--" + f"{negated}{prefix}{f.name}".replace("_", "-")
            yield UserSetting(
                (*path, f.name), option, hint, default, m["help"], m["low"], m["high"], m["choices"],
                m["frames_only"],
            )  # fmt: skip


def out_of_range(value: object, low: float | None, high: float | None, choices: tuple | None) -> str | None:
    """Why ``value`` breaks the range ``low``-``high`` (inclusive, either may be None) or the
    ``choices``, or None if it keeps them (None values keep every range)."""
    if value is None:
        return None
    if choices is not None and value not in choices:
        return f"unknown value {excerpt(value)} (use {', '.join(map(str, choices))})"
    if not isinstance(value, int | float) or isinstance(value, bool):
        return None
    if (low is None or value >= low) and (high is None or value <= high):
        return None
    if high is None:
        return f"must be at least {_exact(low)}, got {_exact(value)}"
    if low is None:
        return f"must be at most {_exact(high)}, got {_exact(value)}"
    return f"must be between {_exact(low)} and {_exact(high)}, got {_exact(value)}"


def _exact(number: float) -> str:
    """A number as written, never rounded to look like a limit (1.0000001, 10000001, 0.5, 1e-06)."""
    if isinstance(number, int) or (float(number).is_integer() and abs(number) < 1e15):
        return str(int(number))
    return repr(float(number))


def plain(value: Any) -> Any:
    """A settings record (or value) as the plain JSON values a job file holds: mappings, lists,
    enum members as their values."""
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


def changed_keys(record: object, default: object, prefix: str = "") -> list[str]:
    """The keys (dotted, after ``prefix``) where the settings ``record`` differs from ``default``."""
    keys = []
    for f in dataclasses.fields(record):
        value, base = getattr(record, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            keys += changed_keys(value, base, f"{prefix}{f.name}.")
        elif value != base:
            keys.append(prefix + f.name)
    return keys


def frames_only_changed(record: object, prefix: str = "") -> list[str]:
    """The keys of the ``frames_only`` settings of ``record`` (and the records nested in it) whose
    value is not their default: what a video cannot honour."""
    keys = []
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        if dataclasses.is_dataclass(value):
            keys += frames_only_changed(value, f"{prefix}{f.name}.")
        elif f.metadata.get("frames_only") and value != _default(f):
            keys.append(prefix + f.name)
    return keys


def check_ranges(record: object, where: str, prefix: str = "") -> None:
    """InputError naming ``where`` and the key for the first field of the settings ``record`` (or
    of a record nested in it) outside its declared range or choices (see :func:`setting`)."""
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        if dataclasses.is_dataclass(value):
            check_ranges(value, where, f"{prefix}{f.name}.")
            continue
        values = value if isinstance(value, tuple) else (value,)
        m = f.metadata
        for item in values:
            item = item.value if isinstance(item, enum.Enum) else item
            reason = out_of_range(item, m.get("low"), m.get("high"), m.get("choices"))
            if reason is not None:
                raise InputError(where, f"{prefix}{f.name}: {reason}")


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
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return "one of " + ", ".join(str(m.value) for m in hint)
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
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        for member in hint:
            if value == member.value or value is member:
                return member
        raise wrong()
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
        return float(value) + 0.0  # -0.0 is 0.0: one setting, one spelling
    if hint is str:
        if not isinstance(value, str):
            raise wrong()
        return value
    if hint is Path:
        if not isinstance(value, str | Path) or not str(value):
            raise wrong()
        return Path(value)
    raise TypeError(f"settings field {key} has an unsupported type {hint}")
