"""Objects inserted consistently across an RGB-D video: one world, many frames, tracks.

A :class:`Sequence` is frames (each read when needed) with one world-from-camera pose each
(4x4, metres, OpenCV camera axes), from a trajectory or from Open3D's RGB-D odometry. Then:

1. :func:`analyse_sequence`: the world's "up" is the confidence-weighted mean of the keyframes'
   gravity (known, or estimated from their planes), each turned into the world by its pose;
   every keyframe's support surfaces are found under that one "up", turned into the world and
   merged by height, so a surface seen in any keyframe can carry an object. A world surface
   keeps the union of its outlines in its plane's coordinates, its kind (floor or furniture)
   and label by the keyframes' majority.
2. :func:`place_in_world`: objects are stood once, in world coordinates, on the target world
   surfaces with the rules of single frames: the footprint on a seen outline, no scene point
   (of any keyframe) above it up to the object's height, no other object's cylinder met, a
   stable resting pose (upright or lying), seen within the plane-fitting range from some frame.
3. :func:`frame_composite`: every frame renders the objects from its pose, z-tested against its
   own depth, and is composited by the sequence's Compositor, under the same CompositeParams as
   single images (hole policy, blend, colour match, shadow darkness, blur and noise, sensor
   depth; the draw rules of single images, positions, visibility and overlap caps, do not
   apply to objects standing in a world); appearance is fixed per sequence (each object's colour gains
   measured once, on the keyframe that shows it best; the background's blur and noise level and
   the depth sensor measured on the first keyframe), and the contact shadows fall on the world
   surface. Annotations carry the object's number as ``track_id`` in every frame; an object out
   of view or hidden has none in that frame.
4. Drift: in every frame, the distance of each object's base from the frame's own readings of
   the surface around it (:func:`base_residuals_m`): with odometry the world slides under the
   objects, and this says by how much. :func:`pose_disagreement_m` measures how far each frame's
   readings land from the previous frame's through the poses; a sequence beyond a limit is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np
import shapely
from shapely.geometry import Polygon

from scene3d.appearance import (
    BlurNoiseProfile,
    ShadowParams,
    blur_noise_profile,
    colour_gains,
    footprint_outline,
    shadow_factors,
)
from scene3d.camera import Intrinsics
from scene3d.compose import OcclusionReference, occlusion_reference
from scene3d.composite import Composite
from scene3d.errors import InputError
from scene3d.geometry import (
    Gravity,
    PlaneCoordinates,
    PlaneParams,
    SupportSurface,
    estimate_gravity,
    extract_planes,
    placement_surfaces,
    plane_frame,
    refine_gravity,
    scene_cloud,
    support_surfaces,
)
from scene3d.light import SceneLight, parse_light, scene_light
from scene3d.objects import ObjectAsset, RestingPose
from scene3d.pipeline import (
    CompositeParams,
    Compositor,
    PreparedScene,
    cast_shadowed,
    visible_counts,
    visible_fraction,
    visible_instance_map,
)
from scene3d.placement import (
    Cylinder,
    Placement,
    choose_rest,
    cylinders_meet,
    disc_points,
    plane_obstacles,
    upright_pose,
)
from scene3d.render import Lighting, RenderedObject, Renderer, render_objects
from scene3d.scene import Scene
from scene3d.sensor import DepthSensor, measure_depth_sensor, reading_tolerance_m

if TYPE_CHECKING:
    import open3d as o3d


class Frame(Protocol):
    """A frame of a sequence: its id, and how to read it."""

    @property
    def frame_id(self) -> str: ...

    def load(self) -> Scene: ...


@dataclass(frozen=True, eq=False)
class FrameInMemory:
    """A frame already read (synthetic sequences, tests)."""

    scene: Scene

    @property
    def frame_id(self) -> str:
        return self.scene.scene_id

    def load(self) -> Scene:
        return self.scene


@dataclass(frozen=True, eq=False)
class Sequence:
    """An RGB-D video.

    Attributes:
        sequence_id: its name, used as the scene id of every frame's composite.
        frames: the frames, each read by its ``load()``.
        poses: world-from-camera transforms (N, 4, 4), metres; the world is the first frame's
            camera when the poses come from odometry.
        pose_source: where the poses come from ("odometry" when they were estimated here).
    """

    sequence_id: str
    frames: tuple[Frame, ...]
    poses: np.ndarray
    pose_source: str


def _rgbd(scene: Scene, max_depth_m: float) -> o3d.geometry.RGBDImage:
    import open3d as o3d

    colour = o3d.geometry.Image(np.ascontiguousarray(scene.rgb))
    depth = o3d.geometry.Image(np.ascontiguousarray(scene.depth_m))
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        colour, depth, depth_scale=1.0, depth_trunc=max_depth_m, convert_rgb_to_intensity=True
    )


def odometry_poses(frames: list, max_depth_m: float = 4.0) -> np.ndarray:
    """World-from-camera poses (N, 4, 4) chained from Open3D's RGB-D odometry (hybrid
    photometric and geometric terms) between consecutive frames; the world is frame 0's camera.
    InputError naming the frame where odometry fails. Open3D is imported only when odometry
    runs (about half a second of start-up that the other commands need not pay)."""
    import open3d as o3d

    poses = [np.eye(4)]
    previous = frames[0].load()
    k = previous.intrinsics
    camera = o3d.camera.PinholeCameraIntrinsic(k.width, k.height, k.fx, k.fy, k.cx, k.cy)
    option = o3d.pipelines.odometry.OdometryOption()
    jacobian = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    for frame in frames[1:]:
        scene = frame.load()
        ok, moving, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            _rgbd(scene, max_depth_m), _rgbd(previous, max_depth_m), camera, np.eye(4), jacobian, option
        )
        if not ok:
            raise InputError(
                frame.frame_id, "RGB-D odometry found no motion to the frame before; give a trajectory"
            )
        poses.append(poses[-1] @ np.asarray(moving))
        previous = scene
    return np.array(poses)


def pose_disagreement_m(
    previous: Scene, current: Scene, previous_pose: np.ndarray, current_pose: np.ndarray
) -> float:
    """The median distance (metres, along the view ray) between ``current``'s readings carried
    into ``previous``'s camera by the poses and ``previous``'s readings there (pixels seen by
    both and closer than 0.2 m, so occlusions do not count); inf if they share no pixel."""
    k = current.intrinsics
    points = k.backproject(current.depth_m.astype(np.float64))[current.valid_depth]
    moved = points @ (np.linalg.inv(previous_pose) @ current_pose)[:3, :3].T
    moved += (np.linalg.inv(previous_pose) @ current_pose)[:3, 3]
    ahead = moved[:, 2] > 0.1
    uv = np.round(k.project(moved[ahead])).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < k.width) & (uv[:, 1] >= 0) & (uv[:, 1] < k.height)
    seen = previous.depth_m[uv[inside, 1], uv[inside, 0]]
    difference = np.abs(seen - moved[ahead][inside, 2])[seen > 0]
    close = difference[difference < 0.2]
    return float(np.median(close)) if close.size else float("inf")


@dataclass(frozen=True, eq=False)
class WorldSurface(PlaneCoordinates):
    """A level support surface in the world frame.

    Attributes:
        normal: unit up (3,), world; ``normal . x + offset_m`` is the height above the surface.
        offset_m: the plane's offset.
        origin_m, axis_u, axis_v: the plane's coordinates: origin (3,) and in-plane axes (3,).
        outline: the union of what the keyframes saw of it, in plane coordinates (metres).
        kind: "floor" or "elevated", by the keyframes' majority; label: the majority label.
        height_above_floor_m: above the world's floor, where the floor is known.
        frames: the keyframes it was seen in.
    """

    normal: np.ndarray
    offset_m: float
    origin_m: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    outline: shapely.Geometry
    kind: str
    label: str | None
    height_above_floor_m: float | None
    frames: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class SequenceWorld:
    """What the keyframes show of the world: its up (3,), its support surfaces, those objects
    go on, the keyframes' readings (M, 3) in world metres (every 4th pixel), the keyframe
    indices, and the gravity each keyframe had (known or estimated)."""

    up: np.ndarray
    surfaces: tuple[WorldSurface, ...]
    targets: tuple[WorldSurface, ...]
    points_m: np.ndarray
    keyframes: tuple[int, ...]
    frame_gravity: tuple[Gravity, ...]


def _to_world(pose: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    return points_m @ pose[:3, :3].T + pose[:3, 3]


def analyse_sequence(
    sequence: Sequence, keyframe_step: int = 5, params: PlaneParams = PlaneParams()
) -> SequenceWorld:
    """The world the keyframes (every ``keyframe_step``-th frame and the last) show (see the
    module docstring); InputError if no surface can carry objects."""
    count = len(sequence.frames)
    keyframes = tuple(sorted({*range(0, count, keyframe_step), count - 1}))
    scenes = {i: sequence.frames[i].load() for i in keyframes}
    clouds = {i: scene_cloud(scenes[i]) for i in keyframes}
    gravities = []
    for i in keyframes:
        planes = [] if scenes[i].gravity is not None else extract_planes(clouds[i], params)
        gravities.append(refine_gravity(clouds[i], estimate_gravity(scenes[i], planes, params), params))
    weights = np.array([g.confidence for g in gravities])
    downs = np.array([sequence.poses[i][:3, :3] @ g.down for i, g in zip(keyframes, gravities, strict=True)])
    if weights.sum() <= 0:
        raise InputError(sequence.sequence_id, "gravity could not be estimated in any keyframe; give gravity")
    down = (weights[:, None] * downs).sum(axis=0)
    up = -down / np.linalg.norm(down)
    pieces: list[tuple[int, float, Polygon, str, str | None]] = []
    points = []
    for i in keyframes:
        pose = sequence.poses[i]
        camera_down = pose[:3, :3].T @ -up
        gravity = Gravity(camera_down, "the sequence's", 1.0)
        for surface in support_surfaces(scenes[i], clouds[i], gravity, params):
            pieces.append((i, *_world_piece(surface, pose, up), surface.kind, surface.label))
        sparse = clouds[i].points_m[::4, ::4][clouds[i].usable[::4, ::4]]
        points.append(_to_world(pose, sparse[sparse[:, 2] <= params.max_depth_m]))
    surfaces = _merge_by_height(pieces, up, params)
    targets = _world_targets(surfaces, params)
    if not targets:
        raise InputError(sequence.sequence_id, "no support surface in any keyframe")
    return SequenceWorld(
        up, tuple(surfaces), tuple(targets), np.concatenate(points), keyframes, tuple(gravities)
    )


def _world_piece(surface: SupportSurface, pose: np.ndarray, up: np.ndarray) -> tuple[float, Polygon]:
    """A keyframe surface's height along the world's up and its outline in the world plane's
    coordinates (origin under the world origin, axes from the up)."""
    outline_world = _to_world(pose, surface.from_plane_uv(surface.polygon_uv_m))
    holes_world = [_to_world(pose, surface.from_plane_uv(h)) for h in surface.holes_uv_m]
    height = float(np.median(outline_world @ up))
    axis_u, axis_v = plane_frame(up)
    polygon = Polygon(
        np.stack([outline_world @ axis_u, outline_world @ axis_v], axis=1),
        [np.stack([h @ axis_u, h @ axis_v], axis=1) for h in holes_world],
    )
    return height, polygon.buffer(0)


def _merge_by_height(
    pieces: list[tuple[int, float, Polygon, str, str | None]], up: np.ndarray, params: PlaneParams
) -> list[WorldSurface]:
    """World surfaces: the pieces at one height (within ``merge_distance_m``), their outlines
    united; kinds and labels by majority."""
    axis_u, axis_v = plane_frame(up)
    pieces = sorted(pieces, key=lambda p: p[1])
    groups: list[list] = []
    for piece in pieces:
        if groups and piece[1] - groups[-1][-1][1] <= params.merge_distance_m:
            groups[-1].append(piece)
        else:
            groups.append([piece])
    surfaces = []
    for group in groups:
        height = float(np.median([p[1] for p in group]))
        kinds = [p[3] for p in group]
        labels = [p[4] for p in group if p[4] is not None]
        surfaces.append(
            WorldSurface(
                normal=up,
                offset_m=-height,
                origin_m=height * up,
                axis_u=axis_u,
                axis_v=axis_v,
                outline=shapely.union_all([p[2] for p in group]),
                kind=max(set(kinds), key=kinds.count),
                label=max(set(labels), key=labels.count) if labels else None,
                height_above_floor_m=None,
                frames=tuple(sorted({p[0] for p in group})),
            )
        )
    floors = [s for s in surfaces if s.kind == "floor"]
    if floors:
        floor = min(-s.offset_m for s in floors)
        surfaces = [replace(s, height_above_floor_m=-s.offset_m - floor) for s in surfaces]
    return surfaces


def _world_targets(surfaces: list[WorldSurface], params: PlaneParams) -> list[WorldSurface]:
    """The world surfaces objects go on, by the rules of scene3d.geometry.placement_surfaces."""
    stand_ins = [
        SupportSurface(
            s.normal,
            s.offset_m,
            s.origin_m,
            s.axis_u,
            s.axis_v,
            np.zeros((0, 2)),
            (),
            np.zeros((1, 1), bool),
            float(s.outline.area),
            s.label,
            0,
            s.kind,
            s.height_above_floor_m,
        )
        for s in surfaces
    ]
    chosen = {id(s) for s in placement_surfaces(stand_ins, params)}
    return [s for s, stand_in in zip(surfaces, stand_ins, strict=True) if id(stand_in) in chosen]


@dataclass(frozen=True, eq=False)
class WorldObject:
    """An object standing in the world: its asset, world-from-object transform (4x4), the
    target surface it stands on, its base centre in that plane's coordinates, and its
    footprint radius and height as it rests."""

    asset: ObjectAsset
    world_from_object: np.ndarray
    surface_index: int
    base_uv_m: np.ndarray
    footprint_radius_m: float
    height_m: float


def _draw_in(outline: shapely.Geometry, rng: np.random.Generator) -> np.ndarray:
    low, high = np.array(outline.bounds[:2]), np.array(outline.bounds[2:])
    while True:
        uv = rng.uniform(low, high)
        if shapely.contains_xy(outline, uv[0], uv[1]):
            return uv


def place_in_world(
    world: SequenceWorld,
    sequence: Sequence,
    assets: list[ObjectAsset],
    count: int,
    rng: np.random.Generator,
    params: CompositeParams = CompositeParams(),
    renderer: Renderer | None = None,
) -> list[WorldObject]:
    """Up to ``count`` objects drawn from ``assets`` stood on the world's target surfaces (see
    the module docstring), by the placement settings of ``params`` (upright probability,
    clearance, margin, depth range, attempts per object) and its rejection budget: objects given
    up (no free spot after the attempts) before placement stops short of the count asked.

    With ``params.visibility`` (LOW, HIGH), occlusion on request on the first keyframe: each
    object gets a target visible fraction drawn in the range, and of up to three rounds of
    ``params.visibility_candidates`` free spots (rendered there with ``renderer``, against that
    frame's depth and the objects already standing), the one nearest the target that keeps every
    object's visible fraction in the range; an object with none is given up."""
    placed: list[WorldObject] = []
    given_up = 0
    spots = _FreeSpots(world, sequence, params)
    if params.visibility is not None and renderer is None:
        raise ValueError("occlusion on request renders candidates: give a renderer")
    view = None if params.visibility is None else _FirstView.of(world, sequence, params)
    for _ in range(count):
        if given_up >= params.rejection_budget:
            break
        asset = assets[int(rng.integers(len(assets)))]
        rest = choose_rest(asset, rng, params.placement.upright)
        if view is None:
            found = spots.draw(asset, rest, placed, rng)
        else:
            found = _visible_spot(spots, view, asset, rest, placed, rng, renderer)
        if found is None:
            given_up += 1
        else:
            placed.append(found)
    return placed


class _FreeSpots:
    """Where objects may stand in a world: free spots on its target surfaces, drawn as
    place_in_world draws them (area-weighted surface, uniform base, clear of the scene's points,
    the other objects and the surface's border, within the depth range of some camera)."""

    def __init__(self, world: SequenceWorld, sequence: Sequence, params: CompositeParams) -> None:
        self.world, self.sequence, self.params = world, sequence, params
        self.areas = np.array([s.outline.area for s in world.targets])
        for surface in world.targets:
            shapely.prepare(surface.outline)
        self.cameras = sequence.poses[:, :3, 3]
        clearance = params.placement.clearance_m
        self.obstacles = [plane_obstacles(world.points_m, surface, clearance) for surface in world.targets]

    def draw(
        self, asset: ObjectAsset, rest: RestingPose, placed: list[WorldObject], rng: np.random.Generator
    ) -> WorldObject | None:
        """A free spot for ``asset`` resting as ``rest`` among ``placed``, or None after the
        placement's attempts."""
        rules, targets = self.params.placement, self.world.targets
        radius = rest.footprint_radius_m + rules.margin_m
        for _ in range(rules.attempts_per_object):
            index = int(rng.choice(len(targets), p=self.areas / self.areas.sum()))
            surface = targets[index]
            uv = _draw_in(surface.outline, rng)
            disc = disc_points(uv, radius)
            if not shapely.contains_xy(surface.outline, disc[:, 0], disc[:, 1]).all():
                continue
            base = surface.from_plane_uv(uv)
            if np.min(np.linalg.norm(self.cameras - base, axis=1)) > rules.max_depth_m:
                continue
            if self.obstacles[index].blocks(uv, radius, rest.height_m + rules.margin_m):
                continue
            if any(
                cylinders_meet(
                    surface,
                    Cylinder(base, radius, rest.height_m),
                    Cylinder(
                        targets[other.surface_index].from_plane_uv(other.base_uv_m),
                        other.footprint_radius_m,
                        other.height_m,
                    ),
                    rules.margin_m,
                )
                for other in placed
            ):
                continue
            stand = upright_pose(surface, uv, float(rng.uniform(0.0, 2.0 * np.pi)))
            return WorldObject(
                asset, stand @ rest.transform, index, uv, rest.footprint_radius_m, rest.height_m
            )
        return None


@dataclass(frozen=True, eq=False)
class _FirstView:
    """What occlusion on request in a sequence measures against: the first keyframe's camera
    (intrinsics, camera-from-world 4x4), its occlusion reference and a key light from above."""

    intrinsics: Intrinsics
    camera_from_world: np.ndarray
    occlusion: OcclusionReference
    lighting: Lighting

    @classmethod
    def of(cls, world: SequenceWorld, sequence: Sequence, params: CompositeParams) -> _FirstView:
        first = world.keyframes[0]
        scene = sequence.frames[first].load()
        camera_from_world = np.linalg.inv(sequence.poses[first])
        lighting = Lighting(key_direction=tuple(camera_from_world[:3, :3] @ -world.up))
        occlusion = occlusion_reference(scene.depth_m, params.occlusion)
        return cls(scene.intrinsics, camera_from_world, occlusion, lighting)

    def render(self, objects: list[WorldObject], renderer: Renderer) -> list[RenderedObject]:
        """``objects`` rendered in the first keyframe."""
        placements = frame_placements(objects, self.camera_from_world)
        return render_objects(self.intrinsics, placements, renderer, self.lighting)


def _visible_spot(
    spots: _FreeSpots,
    view: _FirstView,
    asset: ObjectAsset,
    rest: RestingPose,
    placed: list[WorldObject],
    rng: np.random.Generator,
    renderer: Renderer,
) -> WorldObject | None:
    """place_in_world's spot for an object under occlusion on request (see there), or None."""
    params = spots.params
    low, high = params.visibility
    target = float(rng.uniform(low, high))
    standing = view.render(placed, renderer)
    for _ in range(3):
        drawn = [spots.draw(asset, rest, placed, rng) for _ in range(params.visibility_candidates)]
        candidates = [c for c in drawn if c is not None]
        if not candidates:
            return None
        fits = []
        for index, candidate in enumerate(view.render(candidates, renderer)):
            fractions = [visible_fraction(*c) for c in visible_counts(view.occlusion, [*standing, candidate])]
            if all(low <= f <= high for f in fractions):
                fits.append((abs(fractions[-1] - target), index))
        if fits:
            return candidates[min(fits)[1]]
    return None


def frame_placements(objects: list[WorldObject], camera_from_world: np.ndarray) -> list[Placement]:
    """The world objects as Placements in one frame's camera (their surface index is the world
    target's)."""
    return [
        Placement(
            o.asset,
            camera_from_world @ o.world_from_object,
            o.surface_index,
            o.base_uv_m,
            0.0,
            o.footprint_radius_m,
            o.height_m,
        )
        for o in objects
    ]


def world_shadow_light(
    scene: Scene,
    camera_from_world: np.ndarray,
    objects: list[WorldObject],
    targets: tuple[WorldSurface, ...],
    params: ShadowParams,
    tolerance_m: float = 0.02,
) -> np.ndarray:
    """Light factors (H, W) float32 of the objects' contact shadows on their world surfaces:
    on the pixels whose reading lies on the surface's plane near the footprint, darkened as in
    scene3d.appearance.shadow_factors by the distance to the footprint's outline."""
    k = scene.intrinsics
    light = np.ones(scene.depth_m.shape, np.float32)
    if params.strength == 0:
        return light
    rays = k.pixel_rays()
    world_from_camera = np.linalg.inv(camera_from_world)
    points = _to_world(world_from_camera, rays * scene.depth_m[..., None].astype(np.float64))
    for item in objects:
        surface = targets[item.surface_index]
        vertices = _to_world(item.world_from_object, item.asset.hull_vertices)
        uv = surface.to_plane_uv(vertices).astype(np.float32)
        outline = footprint_outline(cv2.convexHull(uv))
        falloff = params.falloff_m(item.footprint_radius_m)
        reach = item.footprint_radius_m + 4 * falloff
        close = np.abs(surface.height_m(points)) < reading_tolerance_m(scene.depth_m, tolerance_m)
        close &= scene.valid_depth
        plane_uv = surface.to_plane_uv(points[close])
        nearby = np.linalg.norm(plane_uv - item.base_uv_m, axis=1) < reach
        near, factor = shadow_factors(plane_uv[nearby], outline, falloff, params.strength)
        indices = np.flatnonzero(close.ravel())[np.flatnonzero(nearby)[near]]
        light.ravel()[indices] *= factor
    return light


def shadowed(rgb: np.ndarray, light: np.ndarray) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 times the light factors (H, W)."""
    shaded = light < 1.0
    result = rgb.copy()
    result[shaded] = np.clip(np.round(rgb[shaded] * light[shaded, None]), 0, 255).astype(np.uint8)
    return result


@dataclass(frozen=True, eq=False)
class SequenceLook:
    """Appearance fixed for the whole sequence: each object's colour gains (or None), the
    background's blur and noise, the depth sensor, and the keyframe each gain was measured on."""

    gains: tuple[np.ndarray | None, ...]
    blur_noise: BlurNoiseProfile | None
    depth_sensor: DepthSensor | None
    measured_on: tuple[int, ...] = field(default_factory=tuple)
    light: SceneLight | None = None

    def frame_light(self, world_from_camera: np.ndarray, world: SequenceWorld) -> SceneLight:
        """The sequence's light in the camera of a frame at pose ``world_from_camera`` (``light``
        holds its travel in the world frame; the overhead light when there is none)."""
        light = self.light or SceneLight("overhead", tuple(-world.up), 0.0, "asked: overhead")
        travel = world_from_camera[:3, :3].T @ np.asarray(light.travel)
        return replace(light, travel=(float(travel[0]), float(travel[1]), float(travel[2])))


def sequence_look(
    sequence: Sequence,
    world: SequenceWorld,
    objects: list[WorldObject],
    renderer: Renderer,
    params: CompositeParams,
) -> SequenceLook:
    """The sequence's fixed appearance (see SequenceLook): its light, from the first keyframe
    (scene3d.light.scene_light: a direction given in that keyframe's camera, or the one its
    shadows show), fixed in the world; gains on the keyframe where each object shows the most
    pixels, lit by it; the colour and depth sensors on the first keyframe (its depth noise on
    the readings of the world's target surfaces)."""
    light = sequence_light(sequence, world, params)
    look = SequenceLook((), None, None, light=light)
    best_pixels = [0] * len(objects)
    gains: list[np.ndarray | None] = [None] * len(objects)
    measured_on = [world.keyframes[0]] * len(objects)
    for i in world.keyframes:
        scene = sequence.frames[i].load()
        camera_from_world = np.linalg.inv(sequence.poses[i])
        lighting = _lighting(look.frame_light(sequence.poses[i], world), params)
        rendered = render_objects(
            scene.intrinsics,
            frame_placements(objects, camera_from_world),
            renderer,
            lighting,
            params.antialias,
        )
        instances = visible_instance_map(occlusion_reference(scene.depth_m, params.occlusion), rendered)
        measured = colour_gains(scene.rgb, [r.layer for r in rendered], instances, params.colour_match)
        for index in range(len(objects)):
            pixels = int(np.count_nonzero(instances == index + 1))
            if pixels > best_pixels[index]:
                best_pixels[index], gains[index], measured_on[index] = pixels, measured[index], i
    first = sequence.frames[world.keyframes[0]].load()
    points = _to_world(
        sequence.poses[world.keyframes[0]], first.intrinsics.backproject(first.depth_m.astype(np.float64))
    )
    on_targets = np.zeros(first.depth_m.shape, bool)
    for surface in world.targets:
        on_targets |= np.abs(surface.height_m(points)) < 0.02
    return SequenceLook(
        tuple(gains),
        blur_noise_profile(first.rgb) if params.blur_noise else None,
        measure_depth_sensor(first.depth_m, on_targets & first.valid_depth) if params.sensor_depth else None,
        tuple(measured_on),
        light,
    )


def sequence_light(sequence: Sequence, world: SequenceWorld, params: CompositeParams) -> SceneLight:
    """The light of ``params.light`` on the first keyframe (its support surfaces are found again
    for ``auto``), its travel turned into the world frame."""
    first = world.keyframes[0]
    scene, pose = sequence.frames[first].load(), sequence.poses[first]
    down = pose[:3, :3].T @ -world.up
    request = parse_light(params.light)
    surfaces: tuple[SupportSurface, ...] = ()
    if request.mode == "auto":
        gravity = Gravity(down, "the sequence's", 1.0)
        surfaces = tuple(support_surfaces(scene, scene_cloud(scene), gravity))
    light = scene_light(request, scene, surfaces, down, params.shadow)
    travel = pose[:3, :3] @ np.asarray(light.travel) if light.kind == "directional" else -world.up
    return replace(light, travel=(float(travel[0]), float(travel[1]), float(travel[2])))


def _lighting(light: SceneLight, params: CompositeParams) -> Lighting:
    """The renderer's key light along a frame's light (from above but for a directional one)."""
    return Lighting(key_direction=light.travel, key_intensity=params.lighting_intensity)


@dataclass(frozen=True, eq=False)
class PreparedSequence:
    """A sequence ready for its frames' composites: its frames and poses, its world, the objects
    standing in it and the appearance fixed for the whole sequence."""

    sequence: Sequence
    world: SequenceWorld
    objects: list[WorldObject]
    look: SequenceLook


def frame_composite(
    prepared: PreparedSequence, index: int, compositor: Compositor, rng: np.random.Generator
) -> tuple[Composite, list[float | None]]:
    """Frame ``index`` with the world's objects in it (see the module docstring), composited by
    ``compositor`` (its blend, colour match, shadow darkness, blur and noise, sensor depth), and
    each object's base residual in it (base_residuals_m)."""
    sequence, world, objects, look = prepared.sequence, prepared.world, prepared.objects, prepared.look
    params = compositor.params
    scene = sequence.frames[index].load()
    pose = sequence.poses[index]
    camera_from_world = np.linalg.inv(pose)
    light = look.frame_light(pose, world)
    rendered = render_objects(
        scene.intrinsics,
        frame_placements(objects, camera_from_world),
        compositor.renderer,
        _lighting(light, params),
        params.antialias,
    )
    occlusion = occlusion_reference(scene.depth_m, params.occlusion)
    frame = PreparedScene(scene, None, None, occlusion, look.blur_noise, look.depth_sensor, light)
    contact = params.contact_shadow_params(light.kind)
    contact_light = world_shadow_light(scene, camera_from_world, objects, world.targets, contact)
    background = shadowed(scene.rgb, contact_light)
    rendered, background = cast_shadowed(frame, rendered, background, compositor.renderer)
    composite = compositor.compose(frame, rendered, background, rng, list(look.gains))
    recorded = None if params.light == "overhead" else light
    composite = replace(composite, scene_id=sequence.sequence_id, light=recorded)
    return composite, base_residuals_m(scene, pose, objects, world.targets)


def base_residuals_m(
    scene: Scene, world_from_camera: np.ndarray, objects: list[WorldObject], targets: tuple[WorldSurface, ...]
) -> list[float | None]:
    """Per object, how far (metres) its base lies from this frame's readings of its surface: the
    median height, above the object's world plane, of the readings in a ring 2-10 cm beyond its
    footprint (those within the noise tolerance of the plane, max(1.5 cm, 3 sigma(z)): the
    surface, not things standing on it); None where the frame has fewer than 20 such readings
    (the base out of view or hidden)."""
    k = scene.intrinsics
    depths = scene.depth_m[scene.valid_depth]
    tolerance = reading_tolerance_m(depths, 0.015)
    points = _to_world(world_from_camera, k.backproject(scene.depth_m.astype(np.float64))[scene.valid_depth])
    residuals: list[float | None] = []
    for item in objects:
        surface = targets[item.surface_index]
        distance = np.linalg.norm(surface.to_plane_uv(points) - item.base_uv_m, axis=1)
        heights = surface.height_m(points)
        ring = (distance > item.footprint_radius_m + 0.02) & (distance < item.footprint_radius_m + 0.10)
        ring &= np.abs(heights) < tolerance
        residuals.append(float(np.median(heights[ring])) if np.count_nonzero(ring) >= 20 else None)
    return residuals


def with_poses(frames: list, poses: np.ndarray | None, sequence_id: str, max_disagreement_m: float = 0.05,
               estimate: Callable[[list], np.ndarray] = odometry_poses) -> Sequence:  # fmt: skip
    """A Sequence of ``frames`` with ``poses`` (or, without, poses from ``estimate``: RGB-D
    odometry), refused with InputError where a frame's readings land more than
    ``max_disagreement_m`` (median) from the frame before's through the poses."""
    source = "given"
    if poses is None:
        poses, source = estimate(frames), "odometry"
    sequence = Sequence(sequence_id, tuple(frames), np.asarray(poses, np.float64), source)
    previous = frames[0].load()
    for index in range(1, len(frames)):
        scene = frames[index].load()
        disagreement = pose_disagreement_m(previous, scene, sequence.poses[index - 1], sequence.poses[index])
        if disagreement > max_disagreement_m:
            raise InputError(
                frames[index].frame_id,
                f"the poses disagree with the depth: its readings land {disagreement * 100:.1f} cm (median) "
                f"from the previous frame's (limit {max_disagreement_m * 100:.0f} cm); check the trajectory",
            )
        previous = scene
    return sequence
