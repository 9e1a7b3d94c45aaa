"""A mapping run: the crane scans the hall stop by stop, takes a stereo pair at each stop with the
encoder counts it reports, and the production fusion maps the floor; the harness scores the map
against the exact truth map.

Scan plan (``[map]`` section of the scenario TOML, read by ``craneval map``; not a scene section):

======================  ==================================================================  =====
key                     meaning                                                             unit
======================  ==================================================================  =====
``cell_m``              map cell size                                                       m
``x_range_m``           map extent along crane x (default: the hall floor)                  m
``y_range_m``           map extent along crane y (default: the hall floor)                  m
``scan_x_m``            floor range the raster's stereo footprints cover along x            m
                        (default: the map extent, cut to the floor the crane can reach)
``scan_y_m``            likewise along y                                                    m
``overlap``             least share of a stereo footprint that neighbouring stops share     1
                        (one number, or [along x, along y])
``stops``               explicit stops ``[[trolley_x, bridge_y], ...]`` (replace the raster) m
``obstacle_threshold_m``  a cell higher than this above the floor is occupied               m
``obstacle_min_width_m``  the least obstacle width the planner needs (default 0.1): smaller   m
                        groups of occupied cells are no obstacle (:func:`.map_output.obstacle_map`)
======================  ==================================================================  =====

The section is optional: without it the raster covers the whole floor the crane can reach. The
obstacles are the scenario's own ``[objects]`` (rendered and in the truth alike).

Reach (:func:`crane_reach_m`): the trolley runs between the runway beams, the bridge's girders stay
inside the hall, and the stereo camera stays over the floor; the second shot of a stop, one
baseline further along the trolley travel, must be reachable too. A stop's stereo footprint is the
floor both shots see: the first camera's footprint less the strip of one baseline that the second
misses. The raster spaces the stops evenly, as few as cover the scan range with at least
``overlap``, and moves the outermost ones back into reach (the floor past them stays unseen).

At a stop the trolley stands at ``trolley_x`` for the first shot and ``trolley_x + baseline`` for
the second (``stereo.axis`` must be ``trolley``; the scenario's ``stereo`` section: baseline, time
between shots, rotation of the second shot); girders and trolley move with the stop. The counts come from
:func:`scenes.encoders.counts` (slip and count noise as the scenario's ``encoders`` say).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from harness import seeds
from harness.camera.sensor import CameraSensor
from harness.errors import HarnessError
from harness.experiment.calibration import stereo_calibration
from harness.experiment.modules import build_module
from harness.experiment.pipeline import sense
from harness.experiment.spec import Experiment, camera_sensor_spec
from harness.mapping.truth import TruthMap, floor_scene, seen_cells, truth_map
from harness.metrics.mapping import MapScores, score_map
from harness.render.hall import HallRenderer
from scenes import encoders
from scenes.camera import CameraPose
from scenes.hall import moving_transforms
from scenes.placement import scene_objects
from scenes.rig import CranePose, camera_pose, camera_spec, reference_pose, rope_length
from sensors.common import EncoderCounts, Frame
from sensors.stereo.map_output import footprint_block_cells, obstacle_map
from sensors.stereo.mapping import FusionConfig, MapFusion, MapGrid

#: Truth sub-rays per cell side (step cells: sub-rays differ by more than STEP_TOL_M).
TRUTH_SUPERSAMPLE = 3
STEP_TOL_M = 0.01
PLAN_KEYS = ("cell_m", "x_range_m", "y_range_m", "scan_x_m", "scan_y_m", "overlap", "stops",
             "obstacle_threshold_m", "obstacle_min_width_m")
#: Least share of a stereo footprint that neighbouring stops share (the even spacing adds to it).
DEFAULT_OVERLAP = 0.02
#: The stereo camera keeps this far inside the hall's walls [m] (a camera must be inside the hall).
WALL_CLEARANCE_M = 0.05


@dataclass(frozen=True)
class MapPlan:
    grid: MapGrid
    stops: tuple[tuple[float, float], ...]
    obstacle_threshold_m: float = 0.03
    obstacle_min_width_m: float = 0.1

    def obstacles(self, height_m: np.ndarray):
        """The production obstacle map of a fused height map under this plan (label image, list)."""
        return obstacle_map(height_m, self.grid, threshold_m=self.obstacle_threshold_m,
                            min_width_m=self.obstacle_min_width_m)


def footprint_half_m(exp: Experiment) -> tuple[float, float, float]:
    """Half-size (x, y) [m] of the stereo camera's floor footprint, and the camera height [m]."""
    scn = exp.scenario
    spec = camera_spec(scn, "stereo_camera")
    z = camera_pose(scn, "stereo_camera", reference_pose(scn)).centre_m[2]
    return spec.width_px / 2 / spec.fx_px * z, spec.height_px / 2 / spec.fx_px * z, float(z)  # square pixels


def crane_reach_m(exp: Experiment) -> tuple[tuple[float, float], tuple[float, float]]:
    """Ranges [m] of the first shot's trolley x and bridge y a stop may take (module docstring)."""
    scn = exp.scenario
    sx, sy, _ = scn.hall.size_m
    c = scn.crane
    off = scn.stereo_camera.offset_m
    tx = c.runway_inset_m + c.runway_beam_m[0] / 2 + c.trolley_size_m[0] / 2
    x_lo = max(tx, WALL_CLEARANCE_M - off[0])
    x_hi = min(sx - tx, sx - WALL_CLEARANCE_M - off[0]) - scn.stereo.baseline_m
    gy = c.girder_spacing_m / 2 + c.girder_m[0] / 2
    y_lo, y_hi = max(gy, WALL_CLEARANCE_M - off[1]), min(sy - gy, sy - WALL_CLEARANCE_M - off[1])
    if x_lo > x_hi or y_lo > y_hi:
        raise HarnessError(f"the crane reaches no stop: trolley x in [{x_lo:.3f}, {x_hi:.3f}] m, bridge y in "
                           f"[{y_lo:.3f}, {y_hi:.3f}] m (runway, girders, baseline and camera offset leave no room)")
    return (x_lo, x_hi), (y_lo, y_hi)


def stereo_footprint_m(exp: Experiment) -> tuple[tuple[float, float], tuple[float, float]]:
    """The floor both shots of a stop see, relative to the first trolley / bridge position [m]."""
    hx, hy, _ = footprint_half_m(exp)
    off = exp.scenario.stereo_camera.offset_m
    return (off[0] - hx + exp.scenario.stereo.baseline_m, off[0] + hx), (off[1] - hy, off[1] + hy)


def _axis_stops(scan, foot, reach, overlap: float) -> np.ndarray:
    """Evenly spaced positions whose footprints ``foot`` (lo, hi offsets) cover ``scan``, in ``reach``."""
    width = foot[1] - foot[0]
    span = scan[1] - scan[0]
    n = max(1, math.ceil(max(span - width, 0.0) / (width * (1 - overlap)) - 1e-9) + 1)
    first, last = scan[0] - foot[0], scan[1] - foot[1]
    pos = np.linspace(first, last, n) if n > 1 else np.array([(first + last) / 2])
    return np.unique(np.clip(pos, *reach))


def raster_stops(exp: Experiment, scan_x_m, scan_y_m, overlap) -> list[tuple[float, float]]:
    """Trolley / bridge stops whose stereo footprints cover the scan ranges (module docstring);
    ``overlap``: one share for both axes or (along x, along y)."""
    ox, oy = (overlap, overlap) if isinstance(overlap, (int, float)) else tuple(overlap) if len(overlap) == 2 else (None, None)
    if not all(isinstance(o, (int, float)) and 0.0 <= o < 0.9 for o in (ox, oy)):
        raise HarnessError(f"map.overlap must be a share in [0, 0.9) or two of them [x, y], got {overlap!r}")
    fx, fy = stereo_footprint_m(exp)
    rx, ry = crane_reach_m(exp)
    xs = _axis_stops(scan_x_m, fx, rx, float(ox))
    ys = _axis_stops(scan_y_m, fy, ry, float(oy))
    return [(float(x), float(y)) for y in ys for x in xs]


def reachable_floor_m(exp: Experiment) -> tuple[tuple[float, float], tuple[float, float]]:
    """The floor [m] (x and y ranges) that some reachable stop's stereo footprint covers, in the hall."""
    sx, sy, _ = exp.scenario.hall.size_m
    out = []
    for foot, reach, size in zip(stereo_footprint_m(exp), crane_reach_m(exp), (sx, sy)):
        out.append((max(0.0, reach[0] + foot[0]), min(size, reach[1] + foot[1])))
    return out[0], out[1]


def plan_from_mapping(section: dict, exp: Experiment) -> MapPlan:
    """The scan plan from the ``[map]`` section (module docstring); unknown keys fail, listed."""
    unknown = sorted(set(section) - set(PLAN_KEYS))
    if unknown:
        raise HarnessError(f"map: unknown keys {unknown}; known: {', '.join(PLAN_KEYS)}")
    if exp.scenario.stereo.axis != "trolley":
        raise HarnessError(f"stereo.axis = {exp.scenario.stereo.axis!r}: a mapping scan moves the trolley between "
                           "the two shots of a stop; expected 'trolley'")
    sx, sy, _ = exp.scenario.hall.size_m
    xr = tuple(section.get("x_range_m", (0.0, sx)))
    yr = tuple(section.get("y_range_m", (0.0, sy)))
    grid = MapGrid.covering(xr, yr, float(section.get("cell_m", 0.05)))
    if "stops" in section:
        stops = [tuple(map(float, s)) for s in section["stops"]]
        if not stops or any(len(s) != 2 for s in stops):
            raise HarnessError(f"map.stops must be a non-empty list of [trolley_x_m, bridge_y_m], got {section['stops']!r}")
    else:
        (fx0, fx1), (fy0, fy1) = reachable_floor_m(exp)
        scan_x = section.get("scan_x_m", (max(xr[0], fx0), min(xr[1], fx1)))
        scan_y = section.get("scan_y_m", (max(yr[0], fy0), min(yr[1], fy1)))
        stops = raster_stops(exp, scan_x, scan_y, section.get("overlap", DEFAULT_OVERLAP))
    min_width_m = float(section.get("obstacle_min_width_m", 0.1))
    try:
        footprint_block_cells(min_width_m, grid.cell_m)  # the obstacle map's own check, before any render
    except ValueError as exc:
        raise HarnessError(f"map.obstacle_min_width_m: {exc}") from None
    return MapPlan(grid, tuple(stops), float(section.get("obstacle_threshold_m", 0.03)), min_width_m)


def stop_poses(exp: Experiment, stop: tuple[float, float], k: int) -> tuple[list[CranePose], list[CameraPose]]:
    """The crane poses of stop ``k``'s two shots and the stereo camera's poses (the second turned by
    the scenario's ``stereo`` rotation and its seeded scatter)."""
    scn = exp.scenario
    x, y = stop
    crane = [CranePose(x, y), CranePose(x + scn.stereo.baseline_m, y)]
    rot = np.asarray(scn.stereo.rotation_mrad, float) * 1e-3
    if scn.stereo.rotation_sigma_mrad > 0:
        rot = rot + seeds.rng(scn.seed, "map.rotation", k).normal(0.0, scn.stereo.rotation_sigma_mrad * 1e-3, 3)
    cams = [camera_pose(scn, "stereo_camera", cp) for cp in crane]
    return crane, [cams[0], cams[1].rotated(rot)]


def capture_stop(exp: Experiment, renderer: HallRenderer, stop: tuple[float, float], k: int) -> list[Frame]:
    """The two DN frames of stop ``k`` with the counts the crane reports (module docstring)."""
    scn = exp.scenario
    cam = CameraSensor(camera_sensor_spec(exp, "stereo"))
    crane, cams = stop_poses(exp, stop, k)
    count_rng = seeds.rng(scn.seed, "map.encoders", k)
    ts = [0.0, scn.stereo.time_between_shots_s]
    exposure = exp.stereo_sensor.exposure_s
    frames = []
    for j, (cp, pose) in enumerate(zip(crane, cams)):
        renderer.set_shape_transforms({n: M for n, M in moving_transforms(scn, cp).items()
                                       if n.startswith(("girder_", "trolley"))})
        renderer.set_camera_pose("stereo_camera", pose)
        renderer.set_exposure_window(ts[j] - exposure / 2, ts[j] + exposure / 2)
        rad = renderer.radiance("stereo_camera", spp=scn.render.spp, seed=seeds.render_seed(scn.seed, "map.view", 2 * k + j))
        dn = sense(cam, rad, seed=seeds.render_seed(scn.seed, "map.noise", 2 * k + j))
        c = encoders.counts(cp.trolley_x_m, cp.bridge_y_m, rope_length(scn, cp), spec=scn.encoders, rng=count_rng)
        frames.append(Frame(image=dn, timestamp_s=ts[j], bit_depth=exp.stereo_sensor.bit_depth,
                            counts=EncoderCounts(**c)))
    return frames


def scan_truth(exp: Experiment, plan: MapPlan) -> tuple[TruthMap, np.ndarray]:
    """The exact truth map of the plan's grid and the cells the scan sees (:mod:`harness.mapping.truth`)."""
    scn = exp.scenario
    scene = floor_scene(scn)
    truth = truth_map(scn, plan.grid, supersample=TRUTH_SUPERSAMPLE, scene=scene)
    pairs = [stop_poses(exp, s, k)[1] for k, s in enumerate(plan.stops)]
    return truth, seen_cells(scene, truth, camera_spec(scn, "stereo_camera"), pairs)


@dataclass
class MapRun:
    plan: MapPlan
    fusion: MapFusion
    truth: TruthMap
    seen: np.ndarray
    scores: MapScores
    fuse_ms: list[float]
    sense_ms: list[float]
    no_measurement: dict[int, str] = field(default_factory=dict)
    render_s: float = 0.0
    true_obstacles: list[str] = field(default_factory=list)  # name of truth label k at k - 1
    objects: list[dict] = field(default_factory=list)          # the scenario's objects: name, kind, key, sizes
    obstacles: tuple | None = None  # the map's obstacle decision (label image, obstacles): MapPlan.obstacles


def run_map(exp: Experiment, plan: MapPlan, *, config: FusionConfig | None = None, progress=None,
            count_faults: dict[int, tuple[int, int]] | None = None) -> MapRun:
    """Scan, sense, fuse, score (module docstring). ``progress(k, n)`` after each stop.

    ``count_faults`` (tests): stop index -> (trolley, bridge) counts added to both shots' reports, a
    slipped encoder that the overlap check must catch.
    """
    scn = exp.scenario
    renderer = HallRenderer(scn)
    cal = stereo_calibration(scn)
    module = build_module(exp.modules.stereo, cal, mode=exp.modules.stereo_mode, role="stereo")
    fusion = MapFusion(plan.grid, cal, config)
    fuse_ms, sense_ms, missing = [], [], {}
    render_s = 0.0
    for k, stop in enumerate(plan.stops):
        t0 = time.perf_counter()
        f1, f2 = capture_stop(exp, renderer, stop, k)
        if count_faults and k in count_faults:
            dt, db = count_faults[k]
            f1, f2 = (replace(f, counts=replace(f.counts, trolley=f.counts.trolley + dt, bridge=f.counts.bridge + db))
                      for f in (f1, f2))
        t1 = time.perf_counter()
        result = module.measure(f1, f2)
        t2 = time.perf_counter()
        render_s += t1 - t0
        sense_ms.append((t2 - t1) * 1e3)
        if not result:
            missing[k] = getattr(result, "reason", "?")
        else:
            fusion.add_pair(result, pair_id=k)
            fuse_ms.append((time.perf_counter() - t2) * 1e3)
        if progress:
            progress(k + 1, len(plan.stops))
    truth, seen = scan_truth(exp, plan)
    labels, names = truth.obstacle_labels(plan.obstacle_threshold_m)
    obstacles = plan.obstacles(fusion.height_m)
    scores = score_map(truth.height_m, fusion.height_m, fusion.sigma_m, seen=seen, true_labels=labels,
                       step_cells=truth.step_cells(STEP_TOL_M), cell_m=plan.grid.cell_m,
                       threshold_m=plan.obstacle_threshold_m, occupied=obstacles[0] > 0,
                       time_per_pair_ms=float(np.median(fuse_ms)) if fuse_ms else float("nan"))
    table = [{"name": o.name, "kind": o.kind, "key": o.key, **o.info} for o in scene_objects(scn)]
    return MapRun(plan, fusion, truth, seen, scores, fuse_ms, sense_ms, missing, render_s, names, table, obstacles)


#: ``--quick``'s render resolution scale and samples per pixel.
QUICK_SCALE, QUICK_SPP = 0.5, 4


def at_resolution(exp: Experiment, scale: float, spp: int | None = None) -> Experiment:
    """The stereo views rendered at ``scale`` times the resolution (and ``spp`` samples per pixel),
    the exposure shortened by the pixel area's growth (the same lens on bigger pixels would
    saturate); the map's geometry unchanged."""
    scn = exp.scenario
    render = replace(scn.render, resolution_scale=scale * scn.render.resolution_scale, spp=spp or scn.render.spp)
    sensor = replace(exp.stereo_sensor, exposure_s=exp.stereo_sensor.exposure_s * scale ** 2)
    return replace(exp, scenario=replace(scn, render=render), stereo_sensor=sensor)


def with_quick(exp: Experiment) -> Experiment:
    """``--quick``: half resolution, 4 spp (:func:`at_resolution`)."""
    return at_resolution(exp, QUICK_SCALE, QUICK_SPP)


def load_map_scenario(path, *, overrides=()) -> tuple[Experiment, dict]:
    """The experiment and the raw ``[map]`` section (``{}`` if absent: the whole reachable floor) of a
    mapping scenario TOML."""
    from pathlib import Path

    from harness.experiment.spec import experiment_from_mapping
    from scenes.scenario import _read_toml
    data = _read_toml(Path(path))
    section = data.pop("map", {})
    if not isinstance(section, dict):
        raise HarnessError(f"{path}: map must be a table (the scan plan), got {type(section).__name__}")
    return experiment_from_mapping(data, source=str(path), overrides=overrides), section
