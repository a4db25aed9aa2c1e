"""Fault injection: killed workers, killed jobs at random moments, stop signals, a full disk.

Whatever happens, every visible file of the output folder is complete (it has the bytes
the uninterrupted job writes), only a finished job has a manifest, and ``--resume``
finishes the job with exactly the uninterrupted bytes. A stopped or failed ``place`` leaves
nothing behind and offers no ``--resume``.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import scene3d.store.atomic
from scene3d.jobs.generate import Execution, JobConfig, generate

from tests_support import (
    FullDisk,
    KillOnce,
    assert_partial_tree,
    assert_same_tree,
    one_line_error,
    process_group,
    processes,
    records_written,
    run_cli,
    wait_until,
)

JOB = JobConfig(
    scenes=("demo_kitchen_0001",),
    assets=("soda_can", "mug"),
    images=6,
    per_image=3,
    seed=21,
    formats=("coco", "bop"),
)

pytestmark = pytest.mark.slow  # every test here takes seconds (see docs/testing.md)
ARGS = [
    "generate", "--scenes", "demo_kitchen_0001", "--assets", "soda_can,mug", "--images", "6",
    "--per-image", "3", "--seed", "21", "--formats", "coco,bop",
]  # fmt: skip


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("faults") / "reference"
    generate(JOB, out)
    return out


def local_workers() -> int | None:
    """A spawned worker process of this test process, if one is running."""
    found = processes(lambda parent, cmdline: parent == os.getpid() and "spawn_main" in cmdline)
    return found[0] if found else None


def test_a_killed_worker_is_replaced_and_its_images_made_again(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    killer = KillOnce(local_workers, lambda: records_written(out) >= 1)
    killer.start()
    generate(JOB, out, Execution(2))
    killer.done.set()
    assert killer.killed is not None, "a worker must have been killed mid-job"
    assert_same_tree(reference, out)


def test_sigkill_at_random_moments_then_resume(reference: Path, tmp_path: Path) -> None:
    """Four trials, each killing the whole job (all its processes) at a random moment."""
    rng = random.Random(8)
    command = [sys.executable, "-m", "scene3d", *ARGS]
    started = time.monotonic()
    subprocess.run([*command, "--out", str(tmp_path / "timed")], check=True, capture_output=True)
    duration_s = time.monotonic() - started
    for trial in range(4):
        out = tmp_path / f"trial{trial}"
        workers = str(1 + trial % 2)
        process = subprocess.Popen(
            [*command, "--out", str(out), "--workers", workers],
            start_new_session=True,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(rng.uniform(0.2, duration_s))
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        assert_partial_tree(reference, out)
        again = "--resume" if (out / "job.json").is_file() else "--overwrite"
        finished = subprocess.run([*command, "--out", str(out), again], capture_output=True, text=True)
        assert finished.returncode == 0, finished.stderr
        assert_same_tree(reference, out)


def test_ctrl_c_stops_the_job_in_one_line_and_resume_finishes_it(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    command = [sys.executable, "-m", "scene3d", *ARGS, "--workers", "2", "--out", str(out)]
    process = subprocess.Popen(command, start_new_session=True, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while records_written(out) < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    os.killpg(process.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    assert err.strip().splitlines() == [
        "scene3d: interrupted; what is written is complete, --resume finishes the job"
    ]
    assert_partial_tree(reference, out)
    finished = subprocess.run([*command, "--resume"], capture_output=True, text=True)
    assert finished.returncode == 0, finished.stderr
    assert_same_tree(reference, out)


@pytest.mark.parametrize(
    ("budget_share", "hint"),
    [
        (0.0, "nothing was written; run the command again"),
        (0.3, "what is written is complete, --resume finishes the job"),
        (0.97, "what is written is complete, --resume finishes the job"),
    ],
)
def test_a_full_disk_stops_the_job_in_one_line_and_resume_finishes_it(
    reference: Path, tmp_path: Path, capsys, monkeypatch, budget_share: float, hint: str
) -> None:
    total = sum(p.stat().st_size for p in reference.rglob("*") if p.is_file())
    out = tmp_path / "out"
    monkeypatch.setattr(scene3d.store.atomic, "os", FullDisk(int(budget_share * total)))
    code, _, err = run_cli(capsys, *ARGS, "--out", str(out))
    assert code == 1
    assert len(err.strip().splitlines()) == 1
    assert "No space left on device" in err and str(out) in err and err.strip().endswith(hint)
    assert_partial_tree(reference, out)
    monkeypatch.undo()
    again = "--resume" if (out / "job.json").is_file() else "--overwrite"
    code, _, err = run_cli(capsys, *ARGS, "--out", str(out), again)
    assert code == 0, err
    assert_same_tree(reference, out)


def group_workers(pgid: int) -> list[int]:
    """The spawned worker processes in the process group ``pgid``."""
    found = []
    for pid in process_group(pgid):
        with contextlib.suppress(OSError):
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.append(pid)
    return found


@pytest.fixture
def start_job() -> Iterator[Callable[..., subprocess.Popen]]:
    """Starts 2-worker jobs, each in a new session (its own process group) with its pipes
    captured, returning once it has finished an image with both workers running; whatever
    is left of those groups after the test is killed."""
    groups: list[int] = []

    def start(out: Path, *prefix: str) -> subprocess.Popen:
        command = [*prefix, sys.executable, "-m", "scene3d", *ARGS, "--workers", "2", "--out", str(out)]
        process = subprocess.Popen(
            command, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        groups.append(process.pid)
        assert wait_until(lambda: records_written(out) >= 1, 180), "the job must finish an image"
        assert wait_until(lambda: len(group_workers(process.pid)) == 2, 30)
        return process

    yield start
    for pgid in groups:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, signal.SIGKILL)


@pytest.mark.parametrize(
    ("how", "status", "line"),
    [
        ("timeout -s TERM", 143, "scene3d: interrupted by SIGTERM"),
        ("SIGTERM to the driver alone", 143, "scene3d: interrupted by SIGTERM"),
        ("SIGHUP to the process group", 129, "scene3d: interrupted by SIGHUP"),
    ],
)
def test_a_stop_signal_ends_the_job_and_every_process_in_one_line_and_resume_finishes_it(
    reference: Path, tmp_path: Path, start_job, how: str, status: int, line: str
) -> None:
    out = tmp_path / "out"
    if how.startswith("timeout"):
        process = start_job(out, "timeout", "--preserve-status", "-s", "TERM", "600")
        os.kill(process.pid, signal.SIGALRM)  # what timeout does when its time is up: TERM to the group
    else:
        process = start_job(out)
        if how.endswith("alone"):
            os.kill(process.pid, signal.SIGTERM)  # as Kubernetes stops a container
        else:
            os.killpg(process.pid, signal.SIGHUP)
    _, err = process.communicate(timeout=60)  # returns only once nothing holds the pipes
    assert process.returncode == status
    assert err.splitlines() == [f"{line}; what is written is complete, --resume finishes the job"]
    assert wait_until(lambda: process_group(process.pid) == [], 10), "no process of the job may remain"
    assert_partial_tree(reference, out)
    finished = subprocess.run(
        [sys.executable, "-m", "scene3d", *ARGS, "--out", str(out), "--resume"],
        capture_output=True,
        text=True,
    )
    assert finished.returncode == 0, finished.stderr
    assert_same_tree(reference, out)


def test_workers_die_with_a_driver_killed_outright(tmp_path: Path, start_job) -> None:
    process = start_job(tmp_path / "out")
    os.kill(process.pid, signal.SIGKILL)
    process.communicate(timeout=60)
    assert wait_until(lambda: process_group(process.pid) == [], 10), "the workers must die with their driver"


@pytest.mark.slow
def test_sigterm_during_place_leaves_no_staging_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    command = [sys.executable, "-m", "scene3d", "place", "--scene", "demo_shelf_0001", "--images", "400"]
    process = subprocess.Popen(
        [*command, "--no-compare", "--out", str(out)],
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
    )
    staged = lambda: any((s / "records").is_dir() for s in tmp_path.glob(".out.partial-*"))  # noqa: E731
    assert wait_until(staged, 180), "place must have started writing"
    os.kill(process.pid, signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert err.splitlines() == ["scene3d: interrupted by SIGTERM"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_place_on_a_full_disk_does_not_offer_a_resume_it_lacks(capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scene3d.store.atomic, "os", FullDisk(20_000))
    code, _, err = run_cli(
        capsys, "place", "--scene", "demo_shelf_0001", "--no-compare", "--out", str(tmp_path / "o")
    )
    monkeypatch.undo()
    assert code == 1
    one_line_error(err, "No space left on device")
    assert "resume" not in err
    assert list(tmp_path.iterdir()) == []
