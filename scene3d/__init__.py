"""scene3d: objects placed in metric 3D into real RGB-D scenes, with exact annotations.

The data flows one way, one module per stage::

    scene (RGB, depth m, intrinsics, labels) -> geometry (gravity, support surfaces)
    -> placement (poses in metres) -> render (object colour/depth) -> compose (z-test,
    blend) -> annotate (boxes, masks, visibility) -> writers (COCO, YOLO, VOC, BOP)

:mod:`scene3d.pipeline` chains the stages; :mod:`scene3d.cli` is a thin layer over it. The
names below are the facade, imported on first use (``import scene3d`` itself stays cheap)::

    scene = scene3d.load_scene("demo_kitchen_0001")
    geometry = scene3d.analyse_scene(scene)
    compositor = scene3d.Compositor(scene3d.PyrenderRenderer(), scene3d.CompositeParams())
    composite = compositor.make(compositor.prepare(scene, geometry), scene3d.load_objects(["mug"]), 4,
                                numpy.random.default_rng(0))
"""

from __future__ import annotations

import importlib

__version__ = "0.3.1"

_FACADE = {
    "load_scene": "scene3d.io.catalog",
    "load_objects": "scene3d.io.catalog",
    "analyse_scene": "scene3d.geometry",
    "prepare_scene": "scene3d.pipeline",
    "Compositor": "scene3d.pipeline",
    "CompositeParams": "scene3d.pipeline",
    "PyrenderRenderer": "scene3d.render",
    "JobConfig": "scene3d.jobs.generate",
    "generate": "scene3d.jobs.generate",
}
__all__ = sorted(_FACADE)


def __getattr__(name: str) -> object:
    if name not in _FACADE:
        raise AttributeError(f"module 'scene3d' has no attribute {name!r}")
    return getattr(importlib.import_module(_FACADE[name]), name)
