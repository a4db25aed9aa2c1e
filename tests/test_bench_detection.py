"""The detection benchmark's whole chain, small: renders, training sets, training, evaluation, report."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_quick_benchmark_runs_end_to_end_and_a_rerun_reuses_everything(tmp_path: Path) -> None:
    command = [sys.executable, str(REPO / "tools" / "bench_detection.py"), "--quick", "--out", str(tmp_path)]
    env = {**os.environ, "OMP_NUM_THREADS": "2"}
    first = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    assert first.returncode == 0, first.stderr[-2000:]
    report = (tmp_path / "report.md").read_text()
    rows = [
        line for line in report.splitlines() if line.startswith("| 3D |") or line.startswith("| SP-BL-SF |")
    ]
    assert len(rows) >= 2  # both methods scored on the test set (and its splits)
    assert "mAP@0.5(3D) - mAP@0.5(SP-BL-SF)" in report and "95% interval" in report
    models = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("model.pt"))
    assert [m.parts[-3:-1] for m in models] == [("3D", "seed_0"), ("SP-BL-SF", "seed_0")]
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("model.pt")}
    again = subprocess.run(command, capture_output=True, text=True, env=env, timeout=900)
    assert again.returncode == 0, again.stderr[-2000:]
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("model.pt")} == stamps  # nothing retrained
    assert (tmp_path / "report.md").read_text().split("\nTime (s)")[0] == report.split("\nTime (s)")[0]
