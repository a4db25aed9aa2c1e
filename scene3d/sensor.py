"""The depth sensor: its noise model, and readings of inserted objects as the scene's sensor would give them.

A composite's depth would betray the inserted objects if it held their exact rendered depth: no
noise, no quantisation steps, no holes. :func:`measure_depth_sensor` measures what the scene's
own depth shows of its sensor (noise against the Kinect model on its support surfaces, the
quantisation step of its readings by depth, how often readings drop out beside depth edges) and
:func:`simulate_readings` gives the objects' pixels readings with those errors: Gaussian noise
growing with the square of the distance, quantisation, holes at grazing angles and at silhouette
edges, and the projector's shadow band on the background beside each object. Annotations are
made from the exact depth and are not affected.

Conventions: depth is z-depth in metres, 0 = no reading; pixel (u, v) is column u, row v.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import cv2
import numpy as np
from scipy import ndimage

from scene3d.camera import Intrinsics
from scene3d.checks import is_number
from scene3d.masks import mask_region
from scene3d.scene import NO_READING

KINECT_BASELINE_M = 0.075
"""Projector-to-camera baseline of a Kinect-class structured-light sensor."""
DISCONTINUITY_M = 0.1
"""A depth step larger than this between neighbouring pixels is an edge the sensor loses readings at."""


def depth_noise_sigma_m(depth_m: np.ndarray | float) -> np.ndarray | float:
    """Axial noise standard deviation of a Kinect-class sensor at z-depth ``depth_m``.

    The quadratic model of Nguyen, Izadi and Lovell (2012), for a surface facing the camera.
    """
    return 0.0012 + 0.0019 * (np.asarray(depth_m) - 0.4) ** 2


def reading_tolerance_m(
    depth_m: np.ndarray | float, floor_m: float = 0.01, sigmas: float = 3.0
) -> np.ndarray:
    """How far (metres) a point may lie from a reading at z-depth ``depth_m`` and still count as
    on it: ``sigmas`` times the sensor's noise there, at least ``floor_m``. The one tolerance of
    visibility, support and plane membership."""
    return np.maximum(floor_m, sigmas * depth_noise_sigma_m(depth_m))


def robust_sigma(residuals: np.ndarray) -> float:
    """The standard deviation a normal spread of ``residuals`` about 0 would have, from their
    median absolute value (1.4826 median |r|), robust to outliers."""
    return float(1.4826 * np.median(np.abs(residuals)))


def fill_depth_holes(depth_m: np.ndarray) -> np.ndarray:
    """Depth (H, W) with every hole set to the depth of its nearest pixel with a reading."""
    holes = depth_m <= NO_READING
    if not np.any(holes):
        return depth_m
    _, (rows, cols) = ndimage.distance_transform_edt(holes, return_indices=True)
    return depth_m[rows, cols]


@dataclass(frozen=True)
class DepthSensor:
    """A depth camera's errors (see the module docstring).

    Attributes:
        noise_scale: axial noise is this times depth_noise_sigma_m(z).
        quantum_m, quantum_per_m2: readings are multiples of ``quantum_m + quantum_per_m2 * z^2``
            metres (a millimetre PNG: 0.001 and 0; a disparity sensor's step grows with z^2).
        edge_hole_share: share of the pixels beside a depth edge that have no reading.
        baseline_m: projector-to-camera baseline; the band of background beside a near object
            that the projector cannot light is ``f * baseline * (1 / z_near - 1 / z_far)`` wide.
        grazing_deg: readings start to drop out at this angle between the surface and the view
            ray's normal, and are all gone 15 degrees further.
    """

    noise_scale: float = 1.0
    quantum_m: float = 0.001
    quantum_per_m2: float = 0.0
    edge_hole_share: float = 0.5
    baseline_m: float = KINECT_BASELINE_M
    grazing_deg: float = 70.0

    def quantum_at(self, depth_m: np.ndarray) -> np.ndarray:
        """The quantisation step (metres) of readings at ``depth_m``."""
        return self.quantum_m + self.quantum_per_m2 * np.asarray(depth_m) ** 2

    def plausible(self) -> bool:
        """Whether every field is a finite number, for one read back from the cache."""
        return all(is_number(getattr(self, f.name)) for f in fields(self))


def _quantisation(depth_m: np.ndarray) -> tuple[float, float]:
    """(step at 0 m, growth per m^2) fitted to the median gap between the distinct readings of
    each 0.5 m band of depth (bands with at least 500 readings)."""
    readings = depth_m[depth_m > NO_READING].astype(np.float64)
    depths, gaps = [], []
    for start in np.arange(0.0, float(readings.max()) + 0.5, 0.5):
        band = readings[(readings >= start) & (readings < start + 0.5)]
        if band.size < 500:
            continue
        steps = np.diff(np.unique(band))
        if steps.size:
            depths.append(float(np.median(band)))
            gaps.append(float(np.median(steps)))
    if not gaps:
        return 0.001, 0.0
    if len(gaps) == 1:
        return gaps[0], 0.0
    design = np.stack([np.ones(len(depths)), np.square(depths)], axis=1)
    (constant, growth), *_ = np.linalg.lstsq(design, np.asarray(gaps), rcond=None)
    if growth < 0 or constant < 0:
        return float(np.median(gaps)), 0.0
    return float(constant), float(growth)


def depth_edges(depth_m: np.ndarray) -> np.ndarray:
    """Boolean (H, W): pixels with a reading next to one differing by more than DISCONTINUITY_M."""
    valid = depth_m > NO_READING
    high = cv2.dilate(np.where(valid, depth_m, 0.0).astype(np.float32), np.ones((3, 3), np.uint8))
    low = -cv2.dilate(np.where(valid, -depth_m, -1e3).astype(np.float32), np.ones((3, 3), np.uint8))
    return valid & (high - low > DISCONTINUITY_M)


NOISE_BLOCK_PX = 24
"""Depth noise is measured on square blocks of this many pixels of a smooth surface."""


def local_noise_scale(depth_m: np.ndarray, smooth: np.ndarray) -> float | None:
    """The depth noise of readings on smooth surfaces (``smooth`` (H, W) bool, e.g. support
    surfaces) as a multiple of depth_noise_sigma_m: in each NOISE_BLOCK_PX block with at least
    half its pixels read on the surface, the robust spread (1.4826 MAD) of the readings about
    the plane fitted to them (inverse depth is linear in the pixel coordinates on a plane) over
    the model's sigma at the block's depth; the median over the blocks. Small blocks keep a real
    table's bends out of the noise. None with fewer than 3 such blocks."""
    usable = smooth & (depth_m > NO_READING)
    height, width = depth_m.shape
    ratios = []
    size = NOISE_BLOCK_PX
    for top in range(0, height - size + 1, size):
        for left in range(0, width - size + 1, size):
            block = usable[top : top + size, left : left + size]
            if np.count_nonzero(block) < size * size // 2:
                continue
            rows, cols = np.nonzero(block)
            z = depth_m[top : top + size, left : left + size][block].astype(np.float64)
            design = np.stack([cols, rows, np.ones(len(z))], axis=1).astype(np.float64)
            coefficients, *_ = np.linalg.lstsq(design, 1.0 / z, rcond=None)
            residual = z - 1.0 / (design @ coefficients)
            spread = 1.4826 * np.median(np.abs(residual - np.median(residual)))
            ratios.append(spread / float(depth_noise_sigma_m(np.median(z))))
    return float(np.median(ratios)) if len(ratios) >= 3 else None


def measure_depth_sensor(depth_m: np.ndarray, smooth: np.ndarray) -> DepthSensor:
    """The DepthSensor a scene's depth (H, W) shows: the noise scale on its smooth surfaces
    (``smooth`` (H, W) bool, see local_noise_scale; 1 if too few), its quantisation, and the hole
    share in a 2-pixel band around its depth edges."""
    scale = local_noise_scale(depth_m, smooth)
    noise_scale = 1.0 if scale is None else float(np.clip(scale, 0.1, 4.0))
    constant, growth = _quantisation(depth_m)
    band = cv2.dilate(depth_edges(depth_m).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    edge_holes = float(np.mean(depth_m[band] <= NO_READING)) if band.any() else 0.5
    return DepthSensor(noise_scale, constant, growth, edge_holes)


def _incidence_deg(
    depth_m: np.ndarray, rows: np.ndarray, cols: np.ndarray, intrinsics: Intrinsics
) -> np.ndarray:
    """Angle (degrees, (N,)) between the view ray and the surface's normal at the pixels (rows,
    cols) of a depth image (h, w) whose camera is ``intrinsics``: the normal is the cross product
    of the back-projected points' central differences along u and v (one-sided at the image's
    edges, as numpy.gradient takes them); 0 where it is unknown."""
    height, width = depth_m.shape

    def points(r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = depth_m[r, c].astype(np.float64)
        return (c - intrinsics.cx) / intrinsics.fx * z, (r - intrinsics.cy) / intrinsics.fy * z, z

    def difference(
        before: tuple[np.ndarray, ...], after: tuple[np.ndarray, ...], step: np.ndarray
    ) -> list[np.ndarray]:
        spacing = np.maximum(step, 1)
        return [(a - b) / spacing for a, b in zip(after, before, strict=True)]

    left, right = np.maximum(cols - 1, 0), np.minimum(cols + 1, width - 1)
    up, down = np.maximum(rows - 1, 0), np.minimum(rows + 1, height - 1)
    ux, uy, uz = difference(points(rows, left), points(rows, right), right - left)
    vx, vy, vz = difference(points(up, cols), points(down, cols), down - up)
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    rx, ry = (cols - intrinsics.cx) / intrinsics.fx, (rows - intrinsics.cy) / intrinsics.fy
    scale = np.maximum(length * np.sqrt(rx * rx + ry * ry + 1.0), 1e-12)
    cosine = np.abs(nx * rx + ny * ry + nz) / scale
    return np.where(length > 0, np.degrees(np.arccos(np.clip(cosine, 0.0, 1.0))), 0.0)


def simulate_readings(
    exact_depth_m: np.ndarray,
    objects: np.ndarray,
    intrinsics: Intrinsics,
    sensor: DepthSensor,
    rng: np.random.Generator,
) -> np.ndarray:
    """The composite's depth (H, W) as the sensor reads it: ``exact_depth_m`` (the scene's own
    readings, with each visible object pixel, ``objects`` (H, W) bool, at its exact rendered
    depth) with the object pixels given noise, quantisation and dropouts (grazing angles,
    silhouette edges), and the background in each object's projector shadow dropped."""
    region = mask_region(objects)
    if region is None:
        return exact_depth_m
    height, width = objects.shape
    (rows, cols), pad = region, 10
    top, bottom = max(rows.start - pad, 0), min(rows.stop + pad, height)
    left, right = max(cols.start - pad, 0), min(cols.stop + pad, width)
    depth = exact_depth_m.copy()
    window = depth[top:bottom, left:right]
    mine = objects[top:bottom, left:right]
    z = window[mine].astype(np.float64)
    noisy = z + rng.standard_normal(z.shape) * sensor.noise_scale * depth_noise_sigma_m(z)
    step = sensor.quantum_at(noisy)
    readings = np.round(noisy / step) * step
    camera = intrinsics.window(left, top, right - left, bottom - top)
    grazing = np.clip(
        (_incidence_deg(window, *np.nonzero(mine), camera) - sensor.grazing_deg) / 15.0, 0.0, 1.0
    )
    edge = depth_edges(np.where(mine | (window > 0), window, 0.0))[mine] | _beside_hole(window, mine)
    dropped = (rng.random(z.shape) < grazing) | (edge & (rng.random(z.shape) < sensor.edge_hole_share))
    window[mine] = np.where(dropped, NO_READING, readings).astype(np.float32)
    window[_projector_shadow(exact_depth_m[top:bottom, left:right], mine, intrinsics.fx, sensor)] = NO_READING
    return depth


def _beside_hole(depth_m: np.ndarray, mine: np.ndarray) -> np.ndarray:
    """Object pixels (of ``mine``) next to a pixel without a reading."""
    holes = (depth_m <= NO_READING) & ~mine
    return cv2.dilate(holes.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)[mine]


def _projector_shadow(depth_m: np.ndarray, mine: np.ndarray, fx: float, sensor: DepthSensor) -> np.ndarray:
    """Background pixels (h, w) left of an object pixel whose row runs from the object to farther
    background: the band the projector beside the camera cannot light, as wide as the parallax
    ``fx * baseline * (1 / z_object - 1 / z_background)`` (1-8 px)."""
    shadow = np.zeros(mine.shape, bool)
    left_edge = mine[:, 1:] & ~mine[:, :-1] & (depth_m[:, :-1] - depth_m[:, 1:] > DISCONTINUITY_M)
    rows, cols = np.nonzero(left_edge)  # the background pixel left of each object's left edge
    near, far = depth_m[rows, cols + 1].astype(np.float64), depth_m[rows, cols].astype(np.float64)
    widths = np.clip(np.round(fx * sensor.baseline_m * (1.0 / near - 1.0 / far)), 1, 8)
    for step in range(8):  # the band: that pixel and up to 7 more to its left
        reach = (step < widths) & (cols >= step)
        band_rows, band_cols = rows[reach], cols[reach] - step
        shadow[band_rows, band_cols] |= ~mine[band_rows, band_cols]
    return shadow
