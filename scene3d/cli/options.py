"""Argument types, the options generated from settings records, and what every command shares."""

from __future__ import annotations

import argparse
import copy
import enum
import math
import re
import typing
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from scene3d.errors import (
    InputError,
    excerpt,
)
from scene3d.io import catalog
from scene3d.settings import describe, out_of_range, user_settings


def seed_arg(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def path_arg(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text)


def size_arg(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isascii() and p.isdigit() and len(p) <= 9 for p in parts):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {excerpt(text)}")
    return int(parts[0]), int(parts[1])  # bounded by TrainParams.validate, as in YAML


INTEGER = re.compile(r"[+-]?[0-9]+")
"""An integer as the command line takes one: ASCII digits (no ``1_0``, no other scripts' digits)."""
DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
"""A number as the command line takes one: decimal, optionally with an exponent."""


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer from ``low`` to ``high``, the bounds said in the message."""

    def parse(text: str) -> int:
        if not INTEGER.fullmatch(text):
            raise argparse.ArgumentTypeError(f"expected an integer, got {excerpt(text)}")
        value = int(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {low}-{high}, got {excerpt(text)}")
        return value

    return parse


SETTING = "setting:"
"""The prefix of the argparse destinations of generated settings options (then the job-file key)."""


def _number(hint: type, low: float | None, high: float | None) -> Callable[[str], float | int]:
    """An argparse type: a finite ``hint`` (int or float) within ``low``-``high`` (inclusive)."""

    def parse(text: str) -> float | int:
        if not (INTEGER if hint is int else DECIMAL).fullmatch(text):
            raise argparse.ArgumentTypeError(f"expected {describe(hint)}, got {excerpt(text)}")
        value = hint(text) + (0.0 if hint is float else 0)  # -0.0 is 0.0: one setting, one spelling
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {excerpt(text)}")
        reason = out_of_range(value, low, high, None)
        if reason is not None:
            raise argparse.ArgumentTypeError(reason)
        return value

    return parse


def _span(low: float | None, high: float | None) -> Callable[[str], list[float]]:
    """An argparse type: ``LOW-HIGH``, two numbers within ``low``-``high``, LOW not above HIGH."""
    number = _number(float, low, high)

    def parse(text: str) -> list[float]:
        parts = text.split("-")
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f"expected LOW-HIGH such as 0.3-0.7, got {excerpt(text)}")
        first, last = number(parts[0]), number(parts[1])
        if first > last:
            raise argparse.ArgumentTypeError(f"LOW is above HIGH in {excerpt(text)}")
        return [first, last]

    return parse


def _shown(value: object) -> str:
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return str(value)


def add_settings(parser: argparse.ArgumentParser, cls: type, video: bool = False) -> None:
    """One option per setting with a help line of the settings record ``cls`` and the records
    nested in it (scene3d.settings.user_settings), for a video those that apply to one; an
    option not given keeps the job file's value or the default."""
    for item in user_settings(cls):
        if video and item.frames_only:
            continue
        hint = item.hint
        options: dict = {"dest": SETTING + item.key, "default": None, "metavar": item.name.upper()}
        shown = "" if hint is bool or item.default is None else f" (default {_shown(item.default)})"
        text = f"on unless given: {item.help}" if item.default is True else item.help
        if hint is bool:
            options["action"] = "store_false" if item.default else "store_true"
            del options["metavar"]
        elif isinstance(hint, type) and issubclass(hint, enum.Enum):
            options["choices"] = [member.value for member in hint]
            del options["metavar"]
        elif item.choices is not None:
            options["choices"] = list(item.choices)
            del options["metavar"]
        elif tuple[float, float] in (hint, *typing.get_args(hint)):
            options["type"] = _span(item.low, item.high)
            options["metavar"] = "LOW-HIGH"
        elif typing.get_origin(hint) is tuple:
            options["type"] = split_list
        elif hint in (int, float) or float in typing.get_args(hint):
            options["type"] = _number(int if hint is int else float, item.low, item.high)
        options["help"] = text + shown
        parser.add_argument(item.option, **options)


def given_settings(args: argparse.Namespace, base: dict) -> dict:
    """The settings mapping ``base`` (a job file's) with the generated options that were given
    set in it, at their keys."""
    values = copy.deepcopy(base)
    for dest, value in vars(args).items():
        if dest.startswith(SETTING) and value is not None:
            *parents, name = dest.removeprefix(SETTING).split(".")
            node = values
            for parent in parents:  # a job file's nested values are mappings (read_config checks)
                node = node.setdefault(parent, {})
            node[name] = value
    return values


def split_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


class Renamed(argparse.Action):
    """An option's old spelling: using it is a one-line error naming the new one."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs) -> None:
        super().__init__(option_strings, argparse.SUPPRESS, nargs="?", help=argparse.SUPPRESS, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        parser.error(f"{option_string} is now {self.new}")


def add_renamed(parser: argparse.ArgumentParser, renamed: dict[str, str]) -> None:
    """Old spellings -> what replaced them (shown in the error)."""
    for old, new in renamed.items():
        parser.add_argument(old, action=Renamed, new=new)


PER_IMAGE = "--per-image N (objects per composite)"


ASSETS = "--assets NAMES (the object names)"


IMAGES = "--images N (composites to make)"


DEFAULT_OUT_HELP = (
    "output folder (must not exist, or be empty; default: a new numbered folder out/{0}-NNN "
    "in the current folder)"
)


DEFAULT_OUT_PARENT = Path("out")
"""Where place, compare, generate and sequence write when given no --out (out/COMMAND-NNN)."""


NUMBERED_OUTPUTS = ("place", "compare", "generate", "sequence")
"""The commands whose --out is optional."""


def check_source_outside_catalog(sources: list[Path], data: Path | None) -> None:
    """InputError if an import's source lies inside the catalog: replacing the entry it is
    in would delete it."""
    folder = catalog.data_dir(data)
    for source in sources:
        for part in (folder / "scenes", folder / "objects"):
            if Path(source).resolve().is_relative_to(part.resolve()):
                raise InputError(source, f"lies inside the catalog ({part}); copy it elsewhere to import it")
