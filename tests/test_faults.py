"""Fault injection: killed workers, killed jobs at random moments, a full disk.

Whatever happens, every visible file of the output folder is complete (it has the bytes
the uninterrupted job writes), only a finished job has a manifest, and ``--resume``
finishes the job with exactly the uninterrupted bytes.
"""

from __future__ import annotations

import errno
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import scene3d.io.files
from scene3d.generate import JobConfig, generate

from tests_support import (
    KillOnce,
    assert_partial_tree,
    assert_same_tree,
    processes,
    records_written,
    run_cli,
)

JOB = JobConfig(
    scenes=("demo_kitchen_0001",),
    assets=("soda_can", "mug"),
    images=6,
    objects_per_image=3,
    seed=21,
    formats=("coco", "bop"),
)
ARGS = [
    "generate", "--scenes", "demo_kitchen_0001", "--objects", "soda_can,mug", "--n", "6",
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
    generate(JOB, out, workers=2)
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


class FullDisk:
    """Stands in for the ``os`` module of scene3d.io.files: once ``budget`` bytes are
    written, a write stores what fits and fails with ENOSPC, like a full file system."""

    def __init__(self, budget: int) -> None:
        self.budget = budget

    def __getattr__(self, name: str):
        return getattr(os, name)

    def fdopen(self, fd: int, mode: str):
        return _BudgetedFile(os.fdopen(fd, mode), self)


class _BudgetedFile:
    def __init__(self, handle, disk: FullDisk) -> None:
        self.handle, self.disk = handle, disk

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.handle.close()

    def write(self, data: bytes) -> int:
        fits = max(0, min(len(data), self.disk.budget))
        self.handle.write(data[:fits])
        self.disk.budget -= fits
        if fits < len(data):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return fits


@pytest.mark.parametrize("budget_share", [0.0, 0.3, 0.97])
def test_a_full_disk_stops_the_job_in_one_line_and_resume_finishes_it(
    reference: Path, tmp_path: Path, capsys, monkeypatch, budget_share: float
) -> None:
    total = sum(p.stat().st_size for p in reference.rglob("*") if p.is_file())
    out = tmp_path / "out"
    monkeypatch.setattr(scene3d.io.files, "os", FullDisk(int(budget_share * total)))
    code, _, err = run_cli(capsys, *ARGS, "--out", str(out))
    assert code == 1
    assert len(err.strip().splitlines()) == 1
    assert "No space left on device" in err and str(out) in err and "--resume" in err
    assert_partial_tree(reference, out)
    monkeypatch.undo()
    again = "--resume" if (out / "job.json").is_file() else "--overwrite"
    code, _, err = run_cli(capsys, *ARGS, "--out", str(out), again)
    assert code == 0, err
    assert_same_tree(reference, out)
