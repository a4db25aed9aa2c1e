"""Composites per second: the 3D compositor against the 2D baseline (SP-BL-SS), per stage, for 1
and 2 workers, with peak memory per worker. Everything is measured in one run of this script, so
the printed ratios compare like with like on a shared, noisy machine.

    .venv/bin/python tools/bench_throughput.py [--images 200] [--out out/bench_throughput]

Each configuration is one `scene3d generate` job (the built-in 640x480 rooms, five objects, 4 per
image, default settings: feathered blending, COCO, previews) run in a fresh process, so its peak
memory is its own. Throughput is the steady state: images finished per second between the first
and the last image (start-up, asset loading and scene analysis excluded; they are reported as
"start-up"). Per-stage times come from the 1-worker runs (scene3d.timing), where one process does
everything. Targets (issue 8): 3D >= 0.8x the 2D baseline; >= 15 composites/s per core with
feathered blending; 2 workers >= 1.8x one; support planes computed once per scene.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from scene3d.jobs.generate import JobConfig, generate
from scene3d.timing import STAGES, recording

SCENES = ("demo_kitchen_0001", "demo_office_0001", "demo_dining_0001", "demo_shelf_0001")
ASSETS = ("soda_can", "mug", "cereal_box", "bowl", "bottle")
METHODS = {"3D": "3d", "SP-BL-SS": "SP-BL-SS"}
WORKERS = (1, 2)


def run_job(method: str, workers: int, images: int) -> dict:
    """One generate job in this process (called in a fresh child process); its measurements."""
    config = JobConfig(
        scenes=SCENES, assets=ASSETS, images=images, objects_per_image=4, seed=0, method=method
    )
    out = Path(tempfile.mkdtemp(prefix="bench_throughput_"))
    try:
        started = time.perf_counter()
        with recording() as times:
            summary = generate(config, out / "dataset", workers=workers, progress=False)
        wall_s = time.perf_counter() - started
    finally:
        shutil.rmtree(out)
    ends = times.ends["write"]
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "images": len(ends),
        "objects_placed": summary["objects_placed"],
        "rate_per_s": (len(ends) - 1) / (ends[-1] - ends[0]),
        "startup_s": ends[0] - started,
        "wall_s": wall_s,
        "stage_ms_per_image": {s: 1000.0 * times.seconds[s] / len(ends) for s in STAGES if s != "planes"},
        "planes": {
            "calls": times.calls["planes"],
            "ms_per_call": 1000.0 * times.seconds["planes"] / max(1, times.calls["planes"]),
        },
        "peak_rss_mb": {"driver": own, "worker": own if workers == 1 else children},
    }


def _busy_work(_: int) -> float:
    """A fixed amount of CPU work (numpy and Python, like a composite); its seconds."""
    started = time.perf_counter()
    rng = np.random.default_rng(0)
    for _ in range(40):
        image = rng.random((480, 640, 3), dtype=np.float32)
        sum(float(row.mean()) for row in np.sort(image, axis=1)[::8])
    return time.perf_counter() - started


def machine_scaling() -> float:
    """How much faster two processes do the same fixed work than one: what this machine
    allows a 2-worker job at best (1 worker, then 2, each doing 8 tasks)."""
    context = multiprocessing.get_context("spawn")
    rates = []
    for workers in WORKERS:
        with context.Pool(workers) as pool:
            pool.map(_busy_work, range(workers))  # start-up and imports
            started = time.perf_counter()
            pool.map(_busy_work, range(8), chunksize=1)
            rates.append(8 / (time.perf_counter() - started))
    return rates[1] / rates[0]


def machine() -> str:
    """The CPU, its core count and the software renderer, in words."""
    model = "unknown CPU"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, Mesa llvmpipe (no GPU)"


def ratio_line(name: str, value: float, target: float, unit: str = "x") -> str:
    verdict = "met" if value >= target else "MISSED"
    return f"- {name}: {value:.2f}{unit} (target >= {target:g}{unit}): {verdict}"


def report(results: dict, images: int, scaling: float) -> str:
    """The results as a Markdown table and the targets with their verdicts."""
    one = {m: results[f"{m}-1"] for m in METHODS}
    two = {m: results[f"{m}-2"] for m in METHODS}
    lines = [
        f"Machine: {machine()}. {images} images per configuration, 640x480, 4 objects per image.",
        "",
        "| | 3D | SP-BL-SS | 3D / SP-BL-SS |",
        "|---|---:|---:|---:|",
    ]

    def row(label: str, values: dict, fmt: str = "{:.2f}", with_ratio: bool = True) -> None:
        ratio = f"{values['3D'] / values['SP-BL-SS']:.2f}" if with_ratio and values["SP-BL-SS"] else ""
        lines.append(f"| {label} | {fmt.format(values['3D'])} | {fmt.format(values['SP-BL-SS'])} | {ratio} |")

    row("composites/s, 1 worker", {m: one[m]["rate_per_s"] for m in METHODS})
    row("composites/s, 2 workers", {m: two[m]["rate_per_s"] for m in METHODS})
    row(
        "2 workers / 1 worker",
        {m: two[m]["rate_per_s"] / one[m]["rate_per_s"] for m in METHODS},
        with_ratio=False,
    )
    for stage in STAGES[1:]:
        row(f"{stage}, ms per image", {m: one[m]["stage_ms_per_image"][stage] for m in METHODS}, "{:.1f}")
    row(
        "planes: scene analyses (per worker run)",
        {m: one[m]["planes"]["calls"] for m in METHODS},
        "{:d}",
        False,
    )
    row("planes: ms per scene", {m: one[m]["planes"]["ms_per_call"] for m in METHODS}, "{:.0f}")
    row("start-up to first image, s, 1 worker", {m: one[m]["startup_s"] for m in METHODS}, "{:.1f}")
    row("peak RSS per worker, MB, 1 worker", {m: one[m]["peak_rss_mb"]["worker"] for m in METHODS}, "{:.0f}")
    row("peak RSS per worker, MB, 2 workers", {m: two[m]["peak_rss_mb"]["worker"] for m in METHODS}, "{:.0f}")
    row(
        "peak RSS of the driver, MB, 2 workers",
        {m: two[m]["peak_rss_mb"]["driver"] for m in METHODS},
        "{:.0f}",
    )
    per_core = one["3D"]["rate_per_s"]
    lines += [
        "",
        "Targets:",
        ratio_line("3D / SP-BL-SS, 1 worker", per_core / one["SP-BL-SS"]["rate_per_s"], 0.8),
        ratio_line("3D composites per second on one core (feathered)", per_core, 15.0, "/s"),
        ratio_line("3D, 2 workers / 1 worker", two["3D"]["rate_per_s"] / per_core, 1.8)
        + f" (plain CPU work scales {scaling:.2f}x from 1 to 2 processes on this machine)",
        f"- support planes once per scene: {one['3D']['planes']['calls']} analyses for {len(SCENES)} scenes "
        f"and {images} images: {'met' if one['3D']['planes']['calls'] == len(SCENES) else 'MISSED'}",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=200, help="images per configuration")
    parser.add_argument("--out", type=Path, default=Path("out/bench_throughput"))
    parser.add_argument("--job", help=argparse.SUPPRESS)  # internal: run one configuration, print JSON
    args = parser.parse_args()
    if args.job:
        method, workers = args.job.rsplit(":", 1)
        print(json.dumps(run_job(method, int(workers), args.images)))
        return
    results = {}
    for workers in WORKERS:
        for name, method in METHODS.items():
            child = subprocess.run(
                [sys.executable, __file__, "--job", f"{method}:{workers}", "--images", str(args.images)],
                check=True,
                capture_output=True,
                text=True,
            )
            results[f"{name}-{workers}"] = json.loads(child.stdout.strip().splitlines()[-1])
            print(
                f"{name}, {workers} worker(s): {results[f'{name}-{workers}']['rate_per_s']:.2f}/s",
                file=sys.stderr,
            )
    scaling = machine_scaling()
    text = report(results, args.images, scaling)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(
        json.dumps({"machine": machine(), "results": results}, indent=1) + "\n"
    )
    (args.out / "result.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
