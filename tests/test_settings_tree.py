"""One settings tree: a setting declared once is an option of every command that takes it, a key
of the job file at its place in the tree, and range-checked on every path in."""

from __future__ import annotations

import argparse
import dataclasses
import enum
import typing
from pathlib import Path

import pytest

from scene3d.cli import _parser
from scene3d.cli.options import add_settings, given_settings
from scene3d.errors import InputError
from scene3d.jobs.generate import JobConfig, make_config
from scene3d.jobs.sequence import SequenceConfig
from scene3d.pipeline import CompositeParams
from scene3d.settings import check_ranges, from_mapping, setting, user_settings

from tests_support import run_cli

JOB_COMMANDS = ("place", "compare", "generate")


def option_value(item) -> list[str]:
    """A command-line value an option accepts (nothing for a flag)."""
    if item.hint is bool:
        return []
    if isinstance(item.hint, type) and issubclass(item.hint, enum.Enum):
        return [list(item.hint)[-1].value]
    if item.choices:
        return [item.choices[-1]]
    if tuple[float, float] in (item.hint, *typing.get_args(item.hint)):
        return ["0.3-0.7"]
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
        "composite.distractors_per_image",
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


def test_the_2d_method_refuses_settings_of_the_3d_compositor() -> None:
    with pytest.raises(InputError, match=r"composite.visibility: a 3D compositor setting"):
        make_config({"scenes": ["x"], "method": "SP-BL-SS", "composite": {"visibility": [0.3, 0.7]}}, "t")
    config = make_config({"scenes": ["x"], "method": "SP-BL-SS", "paste": {"max_overlap": 0.2}}, "t")
    assert config.paste.max_overlap == 0.2


def test_a_job_file_names_misplaced_keys_and_defers_rules_between_settings(capsys, tmp_path: Path) -> None:
    job = tmp_path / "job.yaml"
    job.write_text("scenes: [demo_kitchen_0001]\nmin_visible: 0.3\n")
    code, _, err = run_cli(capsys, "generate", "--config", str(job), "--out", str(tmp_path / "a"))
    assert code == 2 and "min_visible: belongs at composite.min_visible" in err
    job.write_text("scenes: [demo_kitchen_0001]\nworkers: 2\n")
    code, _, err = run_cli(capsys, "generate", "--config", str(job), "--out", str(tmp_path / "a"))
    assert code == 2 and "known: assets, composite, distractors, formats, images, method, paste," in err
    assert "objects_per_image" not in err
    job.write_text(
        "scenes: [demo_kitchen_0001]\nimages: 1\nper_image: 1\ncomposite: {visibility: [0.05, 0.7]}\n"
    )
    code, _, err = run_cli(capsys, "generate", "--config", str(job), "--out", str(tmp_path / "a"))
    assert code == 2 and "below min_visible 0.1" in err
    code, _, err = run_cli(
        capsys, "generate", "--config", str(job), "--min-visible", "0.05", "--out", str(tmp_path / "b")
    )
    assert code == 0, err


def test_numbers_are_read_as_written() -> None:
    with pytest.raises(SystemExit):
        parsed("generate", "--images", "1_0")
    with pytest.raises(SystemExit):
        parsed("generate", "--per-image", "\u0663")
    node = given_settings(parsed("generate", "--shadow", "-0", "--upright", "-0.0"), {})
    assert (
        str(node["composite"]["shadow"]) == "0.0" and str(node["composite"]["placement"]["upright"]) == "0.0"
    )
    file_zero = make_config({"scenes": ["x"], "composite": {"shadow": -0.0}}, "t")
    assert str(file_zero.composite.shadow) == "0.0"
    with pytest.raises(InputError, match=r"got 1.0000001"):
        make_config({"scenes": ["x"], "composite": {"colour_match": 1.0000001}}, "t")
