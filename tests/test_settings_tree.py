"""One settings tree: a setting declared once is an option of every command that takes it, a key
of the job file at its place in the tree, and range-checked on every path in."""

from __future__ import annotations

import argparse
import dataclasses
import enum
import typing

import pytest

from scene3d.cli import _parser
from scene3d.cli.options import add_settings, given_settings
from scene3d.errors import InputError
from scene3d.jobs.generate import JobConfig, make_config
from scene3d.jobs.sequence import SequenceConfig
from scene3d.pipeline import CompositeParams
from scene3d.settings import check_ranges, from_mapping, setting, user_settings

JOB_COMMANDS = ("place", "compare", "generate")


def option_value(item) -> list[str]:
    """A command-line value an option accepts (nothing for a flag)."""
    if item.hint is bool:
        return []
    if isinstance(item.hint, type) and issubclass(item.hint, enum.Enum):
        return [list(item.hint)[-1].value]
    if item.choices:
        return [item.choices[-1]]
    if typing.get_origin(item.hint) is tuple:
        return ["coco"]
    if item.hint is str:
        return ["3d"]
    number = item.high if item.high is not None else (item.low or 0) + 1
    return [str(int(number)) if item.hint is int else str(float(number))]


def parsed(command: str, *args: str) -> argparse.Namespace:
    required = {"generate": [], "sequence": ["--scene", "walk"]}.get(command, ["--scene", "demo"])
    return _parser().parse_args([command, *required, *args])


@pytest.mark.parametrize("command", [*JOB_COMMANDS, "sequence"])
def test_every_setting_with_help_is_an_option_that_sets_its_key(command: str) -> None:
    tree = SequenceConfig if command == "sequence" else JobConfig
    items = [i for i in user_settings(tree) if not (command == "sequence" and i.frames_only)]
    assert len(items) >= (14 if command == "sequence" else 18)
    for item in items:
        args = parsed(command, item.option, *option_value(item))
        node = given_settings(args, {})
        for part in item.path:
            node = node[part]  # the option set exactly this key, nested at its place
        assert node is (not item.default) if item.hint is bool else node is not None, item.key


def test_a_video_is_not_offered_what_means_nothing_in_a_world() -> None:
    frames_only = [i for i in user_settings(SequenceConfig) if i.frames_only]
    assert {i.key for i in frames_only} == {
        "composite.placement.positions",
        "composite.min_visible",
        "composite.max_overlap",
    }
    with pytest.raises(SystemExit):
        parsed("sequence", "--min-visible", "0.5")


def test_the_options_and_the_job_file_name_a_setting_alike() -> None:
    """One name from the flag to the field: the option is the key's last part."""
    for item in user_settings(JobConfig):
        name = item.option.removeprefix("--").removeprefix("no-").replace("-", "_")
        prefix = "paste_" if item.path[0] == "paste" else ""
        assert name == prefix + item.name, item.key
    assert make_config({"scenes": ["x"], "composite": {"placement": {"upright": 0.2}}}, "t").composite == (
        CompositeParams(placement=dataclasses.replace(CompositeParams().placement, upright=0.2))
    )


def test_ranges_hold_on_every_path_in() -> None:
    with pytest.raises(SystemExit):
        parsed("generate", "--colour-match", "1.5")
    with pytest.raises(InputError, match=r"composite.colour_match: must be between 0 and 1, got 1.5"):
        make_config({"scenes": ["x"], "composite": {"colour_match": 1.5}}, "job.yaml")
    with pytest.raises(InputError, match=r"composite.placement.attempts_per_object: must be between 1"):
        JobConfig(
            scenes=("x",),
            composite=CompositeParams(
                placement=dataclasses.replace(CompositeParams().placement, attempts_per_object=0)
            ),
        ).validate("python")
    with pytest.raises(InputError, match=r"composite.shadow: must be between 0 and 1, got -0.1"):
        check_ranges(SequenceConfig("walk", composite=CompositeParams(shadow=-0.1)), "python")


def test_a_new_setting_declared_in_its_record_appears_everywhere_by_itself() -> None:
    """The worked example of docs/api.md, on a record extended at run time: one declaration, and
    the option, the job-file key and the range check follow."""
    extended = dataclasses.make_dataclass(
        "ExtendedParams",
        [("object_gamma", float, setting(1.0, low=0.5, high=2.0, help="gamma of the objects' colour"))],
        bases=(CompositeParams,),
        frozen=True,
    )
    job = dataclasses.make_dataclass(
        "ExtendedJob",
        [("composite", extended, dataclasses.field(default_factory=extended))],
        bases=(JobConfig,),
        frozen=True,
    )
    parser = argparse.ArgumentParser()
    add_settings(parser, job)
    assert "--object-gamma" in parser.format_help()
    values = given_settings(parser.parse_args(["--object-gamma", "1.25"]), {"scenes": ["x"]})
    assert values["composite"] == {"object_gamma": 1.25}
    config = from_mapping(job, values, "t")
    assert config.composite.object_gamma == 1.25 and config.composite.blend == CompositeParams.blend
    with pytest.raises(SystemExit):
        parser.parse_args(["--object-gamma", "3"])
    with pytest.raises(InputError, match=r"composite.object_gamma: must be between 0.5 and 2, got 3"):
        check_ranges(
            from_mapping(job, {"scenes": ["x"], "composite": {"object_gamma": 3}}, "job.yaml"), "job.yaml"
        )
