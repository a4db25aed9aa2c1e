"""Does memory stay flat? Peak memory per worker for a 1,000-image and a 10,000-image job.

    .venv/bin/python tools/bench_memory.py [--small 1000] [--large 10000] [--workers 2]
        [--out out/bench_memory]

Both jobs are the throughput benchmark's (tools/bench_throughput.py: the built-in rooms, five
objects, 4 per image, default settings), each in a fresh process with ``--workers`` workers.
The target: the large job's peak RSS per worker within 10% of the small one's. The
driver's peak is printed too (it keeps a few numbers per image and streams coco.json from the
record files). The 10,000-image job writes about 9 GB into a temporary folder and removes it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from bench_throughput import machine


def measure(images: int, workers: int) -> dict:
    """One throughput-benchmark job of ``images`` images in a fresh process."""
    script = Path(__file__).with_name("bench_throughput.py")
    child = subprocess.run(
        [sys.executable, str(script), "--job", f"3d:{workers}", "--images", str(images)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(child.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", type=int, default=1000)
    parser.add_argument("--large", type=int, default=10000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("out/bench_memory"))
    args = parser.parse_args()
    small, large = measure(args.small, args.workers), measure(args.large, args.workers)
    ratio = large["peak_rss_mb"]["worker"] / small["peak_rss_mb"]["worker"]
    lines = [
        f"Machine: {machine()}; {args.workers} workers.",
        "",
        f"| | {args.small} images | {args.large} images | ratio |",
        "|---|---:|---:|---:|",
    ]
    for label, key in (("peak RSS per worker, MB", "worker"), ("peak RSS of the driver, MB", "driver")):
        a, b = small["peak_rss_mb"][key], large["peak_rss_mb"][key]
        lines.append(f"| {label} | {a:.0f} | {b:.0f} | {b / a:.2f} |")
    lines.append(f"| composites/s | {small['rate_per_s']:.1f} | {large['rate_per_s']:.1f} | |")
    verdict = "met" if ratio <= 1.10 else "MISSED"
    lines += ["", f"Target: worker peak at {args.large} within 10% of {args.small}: {ratio:.3f}x, {verdict}"]
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(json.dumps({"small": small, "large": large}, indent=1) + "\n")
    (args.out / "result.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
