"""Composites per second: the 3D compositor against the 2D baseline (SP-BL-SS), per stage, for 1
and 2 workers, with peak memory per worker. Everything is measured in one run of this script, so
the printed ratios compare like with like on a shared, noisy machine.

    .venv/bin/python tools/bench_throughput.py [--images 200] [--rounds 3] [--out out/bench_throughput]

Each configuration is one `scene3d generate` job (the built-in 640x480 rooms, five objects, 4 per
image, default settings: feathered blending, COCO, previews) run in a fresh process, so its peak
memory is its own. Throughput is the steady state: images finished per second between the first
and the last image (start-up, asset loading and scene analysis excluded; they are reported as
"start-up"). Per-stage times come from the 1-worker runs (scene3d.timing), where one process does
everything; so does the CPU time per image (all the process's threads, the software renderer's
too), which gives composites per second per core. The ceilings are tight loops, in a fresh
process, over one composite of the built-in kitchen: rendering its objects again, blending them
again, encoding its files again, each alone; they say how close each stage of the job comes to
what this machine allows it. The scaling ceiling is that loop's work (kitchen composites made and
encoded, no engine, no files) in one process and in two at once: what two workers could reach
here at best (this machine's two virtual cores share more than plain CPU work shows: it is
printed too). Scene analyses and preparations come from scene3d's cache once the first round
has filled it (as in any job on scenes seen before); one more 3D job per round starts with a cache
that holds none of them (the rest of it, stable poses and textures, copied), for the start-up of a
job on new scenes. Targets: 3D >= 1.0x the 2D baseline in the same run;
>= 20 composites/s per worker core with default settings; 2 workers >= 1.85x one; start-up to
the first image under 3 s; support planes computed once per scene.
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

from scene3d.jobs.generate import Execution, JobConfig, generate
from scene3d.store.cache import cache_dir
from scene3d.timing import STAGES, recording

SCENES = ("demo_kitchen_0001", "demo_office_0001", "demo_dining_0001", "demo_shelf_0001")
ASSETS = ("soda_can", "mug", "cereal_box", "bowl", "bottle")
METHODS = {"3D": "3d", "SP-BL-SS": "SP-BL-SS"}
WORKERS = (1, 2)


def run_job(method: str, workers: int, images: int) -> dict:
    """One generate job in this process (called in a fresh child process); its measurements."""
    config = JobConfig(scenes=SCENES, assets=ASSETS, images=images, per_image=4, seed=0, method=method)
    out = Path(tempfile.mkdtemp(prefix="bench_throughput_"))
    try:
        started = time.perf_counter()
        with recording() as times:
            summary = generate(config, out / "dataset", Execution(workers, progress=False))
        wall_s = time.perf_counter() - started
    finally:
        shutil.rmtree(out)
    ends, cpu_ends = times.ends["write"], times.cpu_ends["write"]
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {
        "images": len(ends),
        "objects_placed": summary["objects_placed"],
        "rate_per_s": (len(ends) - 1) / (ends[-1] - ends[0]),
        "cpu_ms_per_image": 1000.0 * (cpu_ends[-1] - cpu_ends[0]) / (len(ends) - 1),
        "startup_s": ends[0] - started,
        "wall_s": wall_s,
        "stage_ms_per_image": {s: 1000.0 * times.seconds[s] / len(ends) for s in STAGES if s != "planes"},
        "planes": {
            "calls": times.calls["planes"],
            "ms_per_call": 1000.0 * times.seconds["planes"] / max(1, times.calls["planes"]),
        },
        "peak_rss_mb": {"driver": own, "worker": own if workers == 1 else children},
    }


def median_of(runs: list[dict]) -> dict:
    """The measurements of several runs of one configuration, each number their median."""
    first = runs[0]
    return {
        key: median_of([r[key] for r in runs])
        if isinstance(first[key], dict)
        else float(np.median([r[key] for r in runs]))
        for key in first
    }


class _Kitchen:
    """The built-in kitchen analysed and prepared, the library objects, a renderer, and one
    composite of it: what the ceiling loops work on."""

    def __init__(self) -> None:
        from scene3d.geometry import analyse_scene
        from scene3d.io import catalog
        from scene3d.pipeline import CompositeParams, Compositor
        from scene3d.render import PyrenderRenderer
        from scene3d.writers.dataset import DatasetSpec

        self.scene = catalog.load_scene(SCENES[0])
        self.geometry = analyse_scene(self.scene)
        self.assets = catalog.load_objects(list(ASSETS))
        self.params = CompositeParams()
        self.renderer = PyrenderRenderer()
        self.compositor = Compositor(self.renderer, self.params)
        self.prepared = self.compositor.prepare(self.scene, self.geometry)
        self.spec = DatasetSpec.for_assets(self.assets, (self.scene.scene_id,))
        self.composite = self.make(0)

    def make(self, seed: int):
        """A composite with 4 objects drawn by ``seed``."""
        return self.compositor.make(self.prepared, self.assets, 4, np.random.default_rng(seed))


def run_ceilings(loops: int = 50) -> dict:
    """Milliseconds per image of each stage alone, repeated ``loops`` times over one composite of
    the built-in kitchen (called in a fresh child process)."""
    from scene3d.compose import FeatherBlender
    from scene3d.pipeline import visible_instance_map
    from scene3d.render import Lighting, render_objects
    from scene3d.writers.dataset import encode_image

    kitchen = _Kitchen()
    scene, geometry, renderer, composite = (
        kitchen.scene,
        kitchen.geometry,
        kitchen.renderer,
        kitchen.composite,
    )
    prepared, spec = kitchen.prepared, kitchen.spec
    lighting = Lighting(key_direction=tuple(geometry.gravity.down))
    placements = list(composite.placements)
    objects = render_objects(scene.intrinsics, placements, renderer, lighting)
    layers, instances = [o.layer for o in objects], visible_instance_map(prepared.occlusion, objects)
    loops_of = {
        "render": lambda: render_objects(scene.intrinsics, placements, renderer, lighting),
        "blend": lambda: FeatherBlender().blend(scene.rgb, layers, instances),
        "encode": lambda: encode_image(0, composite, [0, 0], spec),
    }
    result = {}
    for name, work in loops_of.items():
        work()
        started = time.perf_counter()
        for _ in range(loops):
            work()
        result[name] = 1000.0 * (time.perf_counter() - started) / loops
    renderer.close()
    return result


def _busy_work(_: int) -> float:
    """A fixed amount of CPU work (numpy and Python, like a composite); its seconds."""
    started = time.perf_counter()
    rng = np.random.default_rng(0)
    for _ in range(40):
        image = rng.random((480, 640, 3), dtype=np.float32)
        sum(float(row.mean()) for row in np.sort(image, axis=1)[::8])
    return time.perf_counter() - started


def _composite_loop(barrier, rates, seconds: float) -> None:
    """In a fresh process: kitchen composites made and encoded over and over for ``seconds``
    once every process is set up (``barrier``); composites per second put in ``rates``."""
    from scene3d.writers.dataset import encode_image

    kitchen = _Kitchen()
    for seed in range(3):  # shaders, textures
        kitchen.make(seed)
    barrier.wait()
    started, made = time.perf_counter(), 0
    while time.perf_counter() - started < seconds:
        encode_image(0, kitchen.make(made), [0, made], kitchen.spec)
        made += 1
    rates.put(made / (time.perf_counter() - started))


def composite_scaling(rounds: int = 3, seconds: float = 4.0) -> float:
    """How many more composites two processes make at once than one (placement, rendering,
    compose and encoding of kitchen composites; no engine, no files): what this machine allows
    a 2-worker job at best. The median of ``rounds`` ratios, 1 and 2 processes in turn."""
    context = multiprocessing.get_context("spawn")
    ratios = []
    for _ in range(rounds):
        totals = []
        for processes in WORKERS:
            barrier, rates = context.Barrier(processes), context.Queue()
            children = [
                context.Process(target=_composite_loop, args=(barrier, rates, seconds))
                for _ in range(processes)
            ]
            for child in children:
                child.start()
            totals.append(sum(rates.get() for _ in children))
            for child in children:
                child.join()
        ratios.append(totals[1] / totals[0])
    return float(np.median(ratios))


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


def report(
    results: dict, images: int, rounds: int, scaling: float, own_scaling: float, ceilings: dict
) -> str:
    """The results as a Markdown table and the targets with their verdicts."""
    one = {m: results[f"{m}-1"] for m in METHODS}
    two = {m: results[f"{m}-2"] for m in METHODS}
    lines = [
        f"Machine: {machine()}. {images} images per configuration, 640x480, 4 objects per image; "
        f"every configuration run {rounds} times, in turn, and each number the median of its runs.",
        "",
        "| | 3D | SP-BL-SS | 3D / SP-BL-SS |",
        "|---|---:|---:|---:|",
    ]

    def row(label: str, values: dict, fmt: str = "{:.2f}", with_ratio: bool = True) -> None:
        ratio = f"{values['3D'] / values['SP-BL-SS']:.2f}" if with_ratio and values["SP-BL-SS"] else ""
        lines.append(f"| {label} | {fmt.format(values['3D'])} | {fmt.format(values['SP-BL-SS'])} | {ratio} |")

    row("composites/s, 1 worker", {m: one[m]["rate_per_s"] for m in METHODS})
    row(
        "composites per CPU-second (per core), 1 worker",
        {m: 1000.0 / one[m]["cpu_ms_per_image"] for m in METHODS},
    )
    row(
        "cores busy, 1 worker",
        {m: one[m]["cpu_ms_per_image"] * one[m]["rate_per_s"] / 1000.0 for m in METHODS},
    )
    row("composites/s, 2 workers", {m: two[m]["rate_per_s"] for m in METHODS})
    row(
        "2 workers / 1 worker",
        {m: two[m]["rate_per_s"] / one[m]["rate_per_s"] for m in METHODS},
        with_ratio=False,
    )
    for stage in STAGES[1:]:
        row(f"{stage}, ms per image", {m: one[m]["stage_ms_per_image"][stage] for m in METHODS}, "{:.1f}")
    row(
        "planes: scene analyses (+ preparations for 3D)",
        {m: one[m]["planes"]["calls"] for m in METHODS},
        "{:.0f}",
        False,
    )
    row("planes: ms per call", {m: one[m]["planes"]["ms_per_call"] for m in METHODS}, "{:.0f}")
    row("start-up to first image, s, 1 worker", {m: one[m]["startup_s"] for m in METHODS}, "{:.1f}")
    fresh = results["3D-1-new-scenes"]
    lines.append(f"| start-up, s, 1 worker, scenes not in the cache | {fresh['startup_s']:.1f} | | |")
    lines.append(f"| composites/s, 1 worker, scenes not in the cache | {fresh['rate_per_s']:.2f} | | |")
    row("peak RSS per worker, MB, 1 worker", {m: one[m]["peak_rss_mb"]["worker"] for m in METHODS}, "{:.0f}")
    row("peak RSS per worker, MB, 2 workers", {m: two[m]["peak_rss_mb"]["worker"] for m in METHODS}, "{:.0f}")
    row(
        "peak RSS of the driver, MB, 2 workers",
        {m: two[m]["peak_rss_mb"]["driver"] for m in METHODS},
        "{:.0f}",
    )
    per_core = 1000.0 / one["3D"]["cpu_ms_per_image"]
    stage_3d = one["3D"]["stage_ms_per_image"]
    lines += [
        "",
        "Ceilings (each stage alone in a tight loop over one kitchen composite, ms per image):",
        "",
        "| stage | in the 3D job | alone | job / alone |",
        "|---|---:|---:|---:|",
    ]
    job_stage = {"render": stage_3d["render"], "encode": stage_3d["encode"]}
    for name, alone in ceilings.items():
        in_job = job_stage.get(name)
        shown = "(in compose)" if in_job is None else f"{in_job:.1f}"
        ratio = "" if in_job is None else f"{in_job / alone:.2f}"
        lines.append(f"| {name} | {shown} | {alone:.1f} | {ratio} |")
    lines += [
        "",
        "Targets:",
        ratio_line("3D / SP-BL-SS, 1 worker", one["3D"]["rate_per_s"] / one["SP-BL-SS"]["rate_per_s"], 1.0),
        ratio_line("3D composites per second per core (default settings)", per_core, 20.0, "/s")
        + f" ({one['3D']['rate_per_s']:.2f}/s of wall-clock time on one worker)",
        ratio_line("3D, 2 workers / 1 worker", two["3D"]["rate_per_s"] / one["3D"]["rate_per_s"], 1.85)
        + f" (the same work without the engine, composites made and encoded in a loop, scales"
        f" {own_scaling:.2f}x from 1 to 2 processes on this machine; plain CPU work {scaling:.2f}x)",
        f"- 3D start-up to the first image: {one['3D']['startup_s']:.2f} s (target < 3 s): "
        + ("met" if one["3D"]["startup_s"] < 3.0 else "MISSED")
        + f" ({fresh['startup_s']:.2f} s on scenes not in the cache)",
        f"- support planes once per scene: {one['3D']['planes']['calls']:.0f} analyses and preparations for "
        f"{len(SCENES)} scenes and {images} images: "
        + ("met" if one["3D"]["planes"]["calls"] == 2 * len(SCENES) else "MISSED"),
    ]
    return "\n".join(lines)


def _in_child(job: str, images: int, cache: Path | None = None) -> dict:
    """What this script prints for ``--job job`` run in a fresh Python process (with the cache
    folder ``cache``, if given)."""
    env = dict(os.environ) if cache is None else {**os.environ, "SCENE3D_CACHE": str(cache)}
    child = subprocess.run(
        [sys.executable, __file__, "--job", job, "--images", str(images)],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    return json.loads(child.stdout.strip().splitlines()[-1])


def _without_scenes(folder: Path) -> Path:
    """``folder``, a copy of scene3d's cache without its scene analyses and preparations."""
    shutil.rmtree(folder, ignore_errors=True)
    source = cache_dir()
    if source is not None and source.is_dir():
        shutil.copytree(source, folder, ignore=lambda at, names: ["scenes"] if Path(at) == source else [])
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=200, help="images per configuration")
    parser.add_argument(
        "--rounds", type=int, default=3, help="runs of every configuration (medians are shown)"
    )
    parser.add_argument("--out", type=Path, default=Path("out/bench_throughput"))
    parser.add_argument("--job", help=argparse.SUPPRESS)  # internal: run one configuration, print JSON
    args = parser.parse_args()
    if args.job == "ceilings":
        print(json.dumps(run_ceilings()))
        return
    if args.job:
        method, workers = args.job.rsplit(":", 1)
        print(json.dumps(run_job(method, int(workers), args.images)))
        return
    runs: dict[str, list[dict]] = {}
    for round_number in range(args.rounds):
        for workers in WORKERS:
            for name, method in METHODS.items():
                run = _in_child(f"{method}:{workers}", args.images)
                runs.setdefault(f"{name}-{workers}", []).append(run)
                print(
                    f"round {round_number + 1}: {name}, {workers} worker(s): {run['rate_per_s']:.2f}/s",
                    file=sys.stderr,
                )
        with tempfile.TemporaryDirectory(prefix="bench_cache_") as scratch:
            run = _in_child("3d:1", args.images, _without_scenes(Path(scratch) / "cache"))
        runs.setdefault("3D-1-new-scenes", []).append(run)
        started = run["startup_s"]
        print(f"round {round_number + 1}: 3D on new scenes: start-up {started:.2f} s", file=sys.stderr)
    results = {key: median_of(values) for key, values in runs.items()}
    scaling, own_scaling = machine_scaling(), composite_scaling()
    ceilings = _in_child("ceilings", args.images)
    text = report(results, args.images, args.rounds, scaling, own_scaling, ceilings)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "result.json").write_text(
        json.dumps(
            {
                "machine": machine(),
                "results": results,
                "runs": runs,
                "ceilings": ceilings,
                "scaling": {"plain_cpu": scaling, "composite_loop": own_scaling},
            },
            indent=1,
        )
        + "\n"
    )
    (args.out / "result.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
