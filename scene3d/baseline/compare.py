"""The 3D compositor against the 2D baseline on the same scene, seeds and objects.

Image ``i`` of every method places the same objects in the same order, drawn with
``numpy.random.default_rng([seed, i, 1])``; each method then uses its own generator
``default_rng([seed, i])``, as ``scene3d place`` does. Per method:

- depth-order violations: the share of visible object pixels where the scene surface is
  in front of the object's own depth (the rendered depth in 3D, the placement depth of a
  flat cut-out in 2D) by more than the visibility tolerance;
- support violations: the share of objects whose base point (in 3D the centre of the
  footprint on its plane; in 2D the pasted crop's bottom centre at its placement depth)
  is not on any support surface: within the tolerance of its plane, and where the image
  shows that surface or something in front of it;
- scale error: the mean of ``|h / (f H / z) - 1|`` over upright objects (every 2D paste,
  the 3D objects standing upright), ``h`` the object's full pixel height, ``H`` its real
  height, ``z`` the depth of its base (a first-order truth: seeing the top from above adds
  to ``h``, so 3D objects, exact by construction, score about 0.1-0.3);
- boxes with hidden parts: the share of boxes larger than the tight box of the pixels
  truly visible (not behind the scene surface, not under a later object);
- seconds per image (the composite alone: scene analysis and training views excluded).

``comparison.json`` and ``report.html`` depend only on the inputs; the measured timings go
to ``timing.json`` and ``timing.html``, which the report shows in a frame.
"""

from __future__ import annotations

import html
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from scene3d import __version__
from scene3d.baseline.paste import (
    PasteParams,
    Variant,
    base_point_m,
    object_views,
    paste_composite,
)
from scene3d.compose import OcclusionParams
from scene3d.composite import Composite
from scene3d.geometry import SceneGeometry
from scene3d.io.files import json_bytes
from scene3d.masks import tight_box
from scene3d.objects import ObjectAsset
from scene3d.pipeline import CompositeParams, Compositor
from scene3d.render import Renderer
from scene3d.scene import Scene
from scene3d.store.atomic import write_bytes_atomic
from scene3d.writers.dataset import DatasetSpec, finish_dataset, write_image

METHOD_3D = "3D"


@dataclass(frozen=True)
class MethodMetrics:
    """One method's numbers over the comparison's images (see the module docstring)."""

    method: str
    images: int
    objects: int
    object_pixels: int
    depth_order_violation_share: float
    support_violation_share: float
    mean_scale_error: float
    boxes_with_hidden_parts_share: float
    seconds_per_image: float


def _hidden_behind_scene(scene: Scene, composite: Composite, params: OcclusionParams) -> np.ndarray:
    """Boolean (H, W): visible object pixels whose depth is behind the scene surface there."""
    tolerance = params.tolerance_m(scene.depth_m)
    return (composite.instances > 0) & (scene.depth_m > 0) & (scene.depth_m + tolerance < composite.depth_m)


def _supported(scene: Scene, geometry: SceneGeometry, base_m: np.ndarray, params: OcclusionParams) -> bool:
    """Whether a base point lies on a support surface (see the module docstring)."""
    if base_m[2] <= 0:
        return False
    k = scene.intrinsics
    u, v = np.round(k.project(base_m[None])[0]).astype(int)
    if not (0 <= u < k.width and 0 <= v < k.height):
        return False
    tolerance = float(params.tolerance_m(np.array([base_m[2]]))[0])
    seen = float(scene.depth_m[v, u])
    hidden = 0 < seen < base_m[2] - tolerance
    return any(
        abs(float(s.height_m(base_m))) <= tolerance and (s.mask[v, u] or hidden) for s in geometry.surfaces
    )


@dataclass
class _Tally:
    images: int = 0
    objects: int = 0
    object_pixels: int = 0
    behind_scene_pixels: int = 0
    unsupported: int = 0
    scale_errors: list[float] = field(default_factory=list)
    boxes: int = 0
    boxes_with_hidden: int = 0
    seconds: float = 0.0

    def metrics(self, method: str) -> MethodMetrics:
        errors = self.scale_errors
        return MethodMetrics(
            method,
            self.images,
            self.objects,
            self.object_pixels,
            self.behind_scene_pixels / self.object_pixels if self.object_pixels else 0.0,
            self.unsupported / self.objects if self.objects else 0.0,
            float(np.mean(errors)) if errors else 0.0,
            self.boxes_with_hidden / self.boxes if self.boxes else 0.0,
            self.seconds / self.images if self.images else 0.0,
        )


def _count(
    tally: _Tally,
    scene: Scene,
    geometry: SceneGeometry,
    composite: Composite,
    bases: list[tuple[np.ndarray, float, bool]],
    seconds: float,
) -> None:
    """Add one composite to ``tally``; ``bases`` are (base point, real height, upright) per placement."""
    params = OcclusionParams()
    behind = _hidden_behind_scene(scene, composite, params)
    focal = float(np.sqrt(scene.intrinsics.fx * scene.intrinsics.fy))
    tally.images += 1
    tally.seconds += seconds
    tally.objects += len(bases)
    tally.object_pixels += int((composite.instances > 0).sum())
    tally.behind_scene_pixels += int(behind.sum())
    tally.unsupported += sum(not _supported(scene, geometry, base, params) for base, _, _ in bases)
    for annotation in composite.annotations:
        base, height_m, upright = bases[annotation.instance_id - 1]
        if upright and base[2] > 0:
            expected = focal * height_m / base[2]
            tally.scale_errors.append(abs(annotation.amodal_bbox_xywh[3] / expected - 1))
        seen = annotation.mask & ~behind
        tally.boxes += 1
        tally.boxes_with_hidden += (not seen.any()) or annotation.bbox_xywh != tight_box(seen)


def object_order(assets: list[ObjectAsset], count: int, seed: int, index: int) -> list[ObjectAsset]:
    """The objects image ``index`` of a comparison places, in order."""
    draws = np.random.default_rng([seed, index, 1]).integers(len(assets), size=count)
    return [assets[int(d)] for d in draws]


@dataclass(frozen=True)
class ComparisonPlan:
    """What a comparison makes: ``images`` composites of ``per_image`` objects per method, image
    ``i`` seeded (``seed``, i); the 3D compositor's and the 2D method's settings."""

    images: int
    per_image: int
    seed: int
    composite: CompositeParams = CompositeParams()
    paste: PasteParams = PasteParams()


def compare(
    scene: Scene,
    geometry: SceneGeometry,
    assets: list[ObjectAsset],
    variants: list[Variant],
    plan: ComparisonPlan,
    renderer: Renderer,
    out: Path,
) -> list[MethodMetrics]:
    """Run the 3D compositor (blended as ``plan.composite.blend`` says) and each 2D variant
    (Poisson or plain paste as the variant says; the 3D overlap cap, if set, as theirs too); write
    each method's dataset under ``out`` (``out/3D``, ``out/SP-BL-SS``, ...),
    ``out/comparison.json`` and ``out/report.html``."""
    images, objects_per_image, seed = plan.images, plan.per_image, plan.seed
    spec = DatasetSpec.for_assets(assets, (scene.scene_id,))
    params = replace(plan.composite, sensor_depth=False)  # the yardstick is the geometry, not the sensor
    compositor = Compositor(renderer, params)
    prepared = compositor.prepare(scene, geometry)
    # the 2D methods keep their cap (the paper's 40%) unless the comparison sets one for all
    cap = params.max_overlap
    paste_params = plan.paste if cap is None else replace(plan.paste, max_overlap=cap)
    views = {a.name: object_views(a, renderer) for a in assets}
    for asset in assets:
        _ = asset.resting_poses  # computed once per asset: keep it out of the timings
    masks, kinds = [s.mask for s in geometry.targets], [s.kind for s in geometry.targets]
    tallies = {METHOD_3D: _Tally(), **{v.name: _Tally() for v in variants}}
    records: dict[str, list[dict]] = {method: [] for method in tallies}
    for index in range(images):
        order = object_order(assets, objects_per_image, seed, index)
        rng_seed = [seed, index]
        start = time.perf_counter()
        composite = compositor.make_ordered(prepared, order, np.random.default_rng(rng_seed))
        seconds = time.perf_counter() - start
        bases = []
        for p in composite.placements:
            surface = geometry.targets[p.surface_index]
            upright = float(p.pose[:3, 2] @ surface.normal) > 0.999
            bases.append((surface.from_plane_uv(p.base_uv_m), p.height_m, upright))
        _count(tallies[METHOD_3D], scene, geometry, composite, bases, seconds)
        records[METHOD_3D].append(write_image(out / METHOD_3D, index, composite, rng_seed, spec))
        for variant in variants:
            start = time.perf_counter()
            pasted = paste_composite(
                scene, masks, kinds, [views[a.name] for a in order], variant,
                np.random.default_rng(rng_seed), paste_params,
            )  # fmt: skip
            seconds = time.perf_counter() - start
            bases = [
                (base_point_m(scene.intrinsics, p), p.view.asset.height_m, True) for p in pasted.placements
            ]
            _count(tallies[variant.name], scene, geometry, pasted, bases, seconds)
            records[variant.name].append(write_image(out / variant.name, index, pasted, rng_seed, spec))
    for method, method_records in records.items():
        finish_dataset(out / method, method_records, spec, assets, f"scene3d {__version__} {method}")
    metrics = [tally.metrics(method) for method, tally in tallies.items()]
    summary = {
        "scene_id": scene.scene_id,
        "images": images,
        "objects_per_image": objects_per_image,
        "seed": seed,
        "assets": [a.name for a in assets],
        "methods": [{k: v for k, v in asdict(m).items() if k != "seconds_per_image"} for m in metrics],
    }
    timing = {m.method: round(m.seconds_per_image, 4) for m in metrics}
    write_bytes_atomic(out / "comparison.json", json_bytes(summary))
    write_bytes_atomic(out / "timing.json", json_bytes({"seconds_per_image": timing}))
    write_bytes_atomic(out / "report.html", report_html(summary, metrics).encode())
    write_bytes_atomic(out / "timing.html", timing_html(metrics).encode())
    return metrics


_COLUMNS = (
    ("depth_order_violation_share", "object pixels behind the scene"),
    ("support_violation_share", "objects not on a support surface"),
    ("mean_scale_error", "mean scale error"),
    ("boxes_with_hidden_parts_share", "boxes holding hidden parts"),
)

_PREVIEW_W, _PREVIEW_H = 320, 240


def _bar_chart(metrics: list[MethodMetrics], key: str, title: str) -> str:
    """An inline SVG bar chart of one metric per method."""
    values = [getattr(m, key) for m in metrics]
    top = max(max(values), 1e-9)
    bar_w, gap, height = 70, 20, 160
    width = len(values) * (bar_w + gap) + gap
    parts = [f'<svg width="{width}" height="{height + 50}" role="img"><title>{html.escape(title)}</title>']
    for i, (m, value) in enumerate(zip(metrics, values, strict=True)):
        h = value / top * height
        x = gap + i * (bar_w + gap)
        colour = "#2e7d32" if m.method == METHOD_3D else "#c62828"
        parts.append(
            f'<rect x="{x}" y="{height - h + 15:.1f}" width="{bar_w}" height="{h:.1f}" fill="{colour}"/>'
        )
        parts.append(
            f'<text x="{x + bar_w / 2}" y="{height - h + 10:.1f}" text-anchor="middle">{value:.3f}</text>'
        )
        label = html.escape(m.method)
        parts.append(
            f'<text x="{x + bar_w / 2}" y="{height + 35}" text-anchor="middle" font-size="11">{label}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def timing_html(metrics: list[MethodMetrics]) -> str:
    """The measured seconds per image per method, as a page the report embeds."""
    rows = "".join(
        f"<tr><td>{html.escape(m.method)}</td><td>{m.seconds_per_image:.3f}</td>"
        f"<td>{1 / m.seconds_per_image if m.seconds_per_image else 0:.1f}</td></tr>"
        for m in metrics
    )
    return (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>timing</title></head>'
        '<body style="font-family: sans-serif; margin: 0"><table border="1" cellpadding="4">'
        "<tr><th>method</th><th>seconds per image</th><th>images per second</th></tr>"
        f"{rows}</table></body></html>\n"
    )


def report_html(summary: dict, metrics: list[MethodMetrics]) -> str:
    """The comparison as one HTML page: image 0 of every method side by side (fixed 320 x 240
    tiles from the top-left corner), image 1 likewise if there is one, the metrics table,
    bar charts and a sentence with the numbers."""
    methods = [m.method for m in metrics]
    rows = []
    for index in range(min(summary["images"], 2)):
        tiles = "".join(
            f'<figure><img src="{html.escape(m)}/previews/{index:06d}.jpg" width="{_PREVIEW_W}" '
            f'height="{_PREVIEW_H}"><figcaption>{html.escape(m)}, image {index}</figcaption></figure>'
            for m in methods
        )
        rows.append(f'<div class="tiles">{tiles}</div>')
    header = "".join(f"<th>{html.escape(title)}</th>" for _, title in _COLUMNS)
    body = "".join(
        f"<tr><td>{html.escape(m.method)}</td><td>{m.objects}</td>"
        + "".join(f"<td>{getattr(m, key):.3f}</td>" for key, _ in _COLUMNS)
        + "</tr>"
        for m in metrics
    )
    charts = "".join(
        f"<div class='chart'><h3>{html.escape(title)}</h3>{_bar_chart(metrics, key, title)}</div>"
        for key, title in _COLUMNS
    )
    findings = "; ".join(
        f"{m.method}: {m.depth_order_violation_share:.1%} of object pixels behind the scene, "
        f"{m.support_violation_share:.0%} of objects unsupported"
        for m in metrics
    )
    scene_id = html.escape(summary["scene_id"])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>scene3d: 3D vs 2D on {scene_id}</title>
<style>
body {{ margin: 0; font-family: sans-serif; color: #222; }}
.tiles {{ display: flex; margin: 0; }}
figure {{ margin: 0; width: {_PREVIEW_W}px; }}
figure img {{ display: block; }}
figcaption {{ font-size: 12px; height: 18px; }}
main {{ padding: 12px; }}
table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #999; padding: 4px 8px; text-align: right; }}
.chart {{ display: inline-block; margin-right: 16px; }}
</style></head>
<body>
{"".join(rows)}
<main>
<h1>3D compositor vs the 2D baseline on {scene_id}</h1>
<p>{summary["images"]} images, {summary["objects_per_image"]} objects each, seed {summary["seed"]};
the same objects in the same order for every method.</p>
<table><tr><th>method</th><th>objects</th>{header}</tr>{body}</table>
<p id="findings">{html.escape(findings)}.</p>
<h2>Throughput (measured, so not part of the deterministic output)</h2>
<iframe src="timing.html" title="seconds per image" width="600" height="120"></iframe>
{charts}
</main></body></html>
"""
