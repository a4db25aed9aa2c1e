"""The Ray engine: the local engine's bytes, on a local Ray instance with 2 CPUs, even
when a Ray worker dies mid-job."""

from __future__ import annotations

from pathlib import Path

import pytest

from scene3d.jobs.generate import Execution, JobConfig, generate

from tests_support import KillOnce, assert_same_tree, processes, records_written, run_cli

ray = pytest.importorskip("ray", reason="the ray extra is not installed (make test installs it)")

JOB = JobConfig(
    scenes=("demo_kitchen_0001", "demo_office_0001"),
    assets=("soda_can", "mug", "bottle"),
    images=6,
    per_image=3,
    seed=13,
    formats=("coco", "yolo", "bop"),
)

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ray") / "local"
    generate(JOB, out, Execution(2))
    return out


def busy_ray_worker() -> int | None:
    """A Ray worker process running one of the job's tasks (Ray titles it after the task)."""
    found = processes(lambda parent, cmdline: cmdline.startswith("ray::_ray_task"))
    return found[0] if found else None


def test_ray_writes_the_local_engines_bytes(local_ray, local: Path, tmp_path: Path) -> None:
    out = tmp_path / "ray"
    generate(JOB, out, Execution(2, engine="ray"))
    assert_same_tree(local, out)


def test_a_killed_ray_worker_has_its_task_retried(local_ray, local: Path, tmp_path: Path) -> None:
    out = tmp_path / "ray"
    killer = KillOnce(busy_ray_worker, lambda: records_written(out) >= 1)
    killer.start()
    generate(JOB, out, Execution(2, engine="ray"))
    killer.done.set()
    assert killer.killed is not None, "a Ray worker must have been killed mid-job"
    assert_same_tree(local, out)


def test_only_ray_takes_an_address(tmp_path: Path, capsys) -> None:
    args = ["generate", "--scenes", "demo_shelf_0001", "--out", str(tmp_path / "out"), "--address", "auto"]
    code, _, err = run_cli(capsys, *args)
    assert code == 2
    assert err.strip() == "scene3d: error: --address: only the ray engine connects to a cluster"
    assert not (tmp_path / "out").exists()
