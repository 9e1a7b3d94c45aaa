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
``scan_x_m``            floor range the raster's first-camera footprints cover along x      m
``scan_y_m``            likewise along y                                                    m
``overlap``             share of a footprint that neighbouring stops share                  1
``stops``               explicit stops ``[[trolley_x, bridge_y], ...]`` (replace the raster) m
``obstacle_threshold_m``  a cell higher than this above the floor is occupied               m
``objects``             test-only floor objects (:mod:`harness.mapping.objects`)
======================  ==================================================================  =====

At a stop the trolley stands at ``trolley_x`` for the first shot and ``trolley_x + baseline`` for
the second (the scenario's ``stereo`` section: baseline, time between shots, rotation of the
second shot); girders and trolley move with the stop. The counts come from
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
from harness.mapping import objects as objects_mod
from harness.mapping.truth import TruthMap, truth_map
from harness.metrics.mapping import MapScores, score_map
from harness.render.hall import HallRenderer
from scenes import encoders
from scenes.hall import moving_transforms
from scenes.rig import CranePose, camera_pose, camera_spec, reference_pose, rope_length
from sensors.common import EncoderCounts, Frame
from sensors.stereo.mapping import FusionConfig, MapFusion, MapGrid

#: Truth sub-rays per cell side (step cells: sub-rays differ by more than STEP_TOL_M).
TRUTH_SUPERSAMPLE = 3
STEP_TOL_M = 0.01
PLAN_KEYS = ("cell_m", "x_range_m", "y_range_m", "scan_x_m", "scan_y_m", "overlap", "stops",
             "obstacle_threshold_m", "objects")


@dataclass(frozen=True)
class MapPlan:
    grid: MapGrid
    stops: tuple[tuple[float, float], ...]
    obstacle_threshold_m: float = 0.03
    objects: tuple[objects_mod.FloorObject, ...] = ()


def footprint_half_m(exp: Experiment) -> tuple[float, float, float]:
    """Half-size (x, y) [m] of the stereo camera's floor footprint, and the camera height [m]."""
    scn = exp.scenario
    spec = camera_spec(scn, "stereo_camera")
    z = camera_pose(scn, "stereo_camera", reference_pose(scn)).centre_m[2]
    return spec.width_px / 2 / spec.fx_px * z, spec.height_px / 2 / spec.fx_px * z, float(z)  # square pixels


def raster_stops(exp: Experiment, scan_x_m, scan_y_m, overlap: float) -> list[tuple[float, float]]:
    """Trolley / bridge stops whose first-camera footprints cover the scan ranges with ``overlap``."""
    if not 0.0 <= overlap < 0.9:
        raise HarnessError(f"map.overlap must be a share in [0, 0.9), got {overlap!r}")
    hx, hy, _ = footprint_half_m(exp)
    off = exp.scenario.stereo_camera.offset_m
    centres = []
    for (a, b), h in (((scan_x_m[0], scan_x_m[1]), hx), ((scan_y_m[0], scan_y_m[1]), hy)):
        span, step = b - a, 2 * h * (1 - overlap)
        n = max(1, math.ceil(max(span - 2 * h, 0.0) / step - 1e-9) + 1)
        first = a + h if n > 1 else (a + b) / 2
        last = b - h if n > 1 else first
        centres.append(np.linspace(first, last, n))
    return [(float(x - off[0]), float(y - off[1])) for y in centres[1] for x in centres[0]]


def plan_from_mapping(section: dict, exp: Experiment) -> MapPlan:
    """The scan plan from the ``[map]`` section (module docstring); unknown keys fail, listed."""
    unknown = sorted(set(section) - set(PLAN_KEYS))
    if unknown:
        raise HarnessError(f"map: unknown keys {unknown}; known: {', '.join(PLAN_KEYS)}")
    sx, sy, _ = exp.scenario.hall.size_m
    xr = tuple(section.get("x_range_m", (0.0, sx)))
    yr = tuple(section.get("y_range_m", (0.0, sy)))
    grid = MapGrid.covering(xr, yr, float(section.get("cell_m", 0.05)))
    if "stops" in section:
        stops = [tuple(map(float, s)) for s in section["stops"]]
        if not stops or any(len(s) != 2 for s in stops):
            raise HarnessError(f"map.stops must be a non-empty list of [trolley_x_m, bridge_y_m], got {section['stops']!r}")
    else:
        stops = raster_stops(exp, section.get("scan_x_m", xr), section.get("scan_y_m", yr),
                             float(section.get("overlap", 0.3)))
    objs = tuple(objects_mod.from_mapping(section.get("objects", [])))
    return MapPlan(grid, tuple(stops), float(section.get("obstacle_threshold_m", 0.03)), objs)


def capture_stop(exp: Experiment, renderer: HallRenderer, stop: tuple[float, float], k: int) -> list[Frame]:
    """The two DN frames of stop ``k`` with the counts the crane reports (module docstring)."""
    scn = exp.scenario
    cam = CameraSensor(camera_sensor_spec(exp, "stereo"))
    x, y = stop
    poses = [CranePose(x, y), CranePose(x + scn.stereo.baseline_m, y)]
    rot = np.asarray(scn.stereo.rotation_mrad, float) * 1e-3
    if scn.stereo.rotation_sigma_mrad > 0:
        rot = rot + seeds.rng(scn.seed, "map.rotation", k).normal(0.0, scn.stereo.rotation_sigma_mrad * 1e-3, 3)
    count_rng = seeds.rng(scn.seed, "map.encoders", k)
    ts = [0.0, scn.stereo.time_between_shots_s]
    exposure = exp.stereo_sensor.exposure_s
    frames = []
    for j, cp in enumerate(poses):
        renderer.set_shape_transforms({n: M for n, M in moving_transforms(scn, cp).items()
                                       if n.startswith(("girder_", "trolley"))})
        pose = camera_pose(scn, "stereo_camera", cp)
        renderer.set_camera_pose("stereo_camera", pose.rotated(rot) if j else pose)
        renderer.set_exposure_window(ts[j] - exposure / 2, ts[j] + exposure / 2)
        rad = renderer.radiance("stereo_camera", spp=scn.render.spp, seed=seeds.render_seed(scn.seed, "map.view", 2 * k + j))
        dn = sense(cam, rad, seed=seeds.render_seed(scn.seed, "map.noise", 2 * k + j))
        c = encoders.counts(cp.trolley_x_m, cp.bridge_y_m, rope_length(scn, cp), spec=scn.encoders, rng=count_rng)
        frames.append(Frame(image=dn, timestamp_s=ts[j], bit_depth=exp.stereo_sensor.bit_depth,
                            counts=EncoderCounts(**c)))
    return frames


def seen_mask(exp: Experiment, plan: MapPlan) -> np.ndarray:
    """Cells whose centre lies in both floor footprints of some stop (the floor the scan sees in stereo:
    the first camera's footprint less the strip the second shot, ``baseline`` further, misses)."""
    hx, hy, _ = footprint_half_m(exp)
    off = exp.scenario.stereo_camera.offset_m
    xs, ys = plan.grid.centres_m()
    X, Y = np.meshgrid(xs, ys)
    seen = np.zeros(X.shape, bool)
    for x, y in plan.stops:
        cx, cy = x + off[0], y + off[1]
        b = exp.scenario.stereo.baseline_m
        seen |= (X >= cx - hx + b) & (X <= cx + hx) & (np.abs(Y - cy) <= hy)
    return seen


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


def run_map(exp: Experiment, plan: MapPlan, *, config: FusionConfig | None = None, progress=None,
            count_faults: dict[int, tuple[int, int]] | None = None) -> MapRun:
    """Scan, sense, fuse, score (module docstring). ``progress(k, n)`` after each stop.

    ``count_faults`` (tests): stop index -> (trolley, bridge) counts added to both shots' reports, a
    slipped encoder that the overlap check must catch.
    """
    scn = exp.scenario
    extra = objects_mod.shapes(list(plan.objects))
    renderer = HallRenderer(scn, extra_shapes=extra)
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
    truth = truth_map(scn, plan.grid, extra_shapes=extra, supersample=TRUTH_SUPERSAMPLE)
    seen = seen_mask(exp, plan)
    scores = score_map(truth.height_m, fusion.height_m, fusion.sigma_m, seen=seen,
                       step_cells=truth.step_cells(STEP_TOL_M), cell_m=plan.grid.cell_m,
                       threshold_m=plan.obstacle_threshold_m,
                       time_per_pair_ms=float(np.median(fuse_ms)) if fuse_ms else float("nan"))
    return MapRun(plan, fusion, truth, seen, scores, fuse_ms, sense_ms, missing, render_s)


#: ``--quick``'s render resolution scale and samples per pixel.
QUICK_SCALE, QUICK_SPP = 0.5, 4


def with_quick(exp: Experiment) -> Experiment:
    """``--quick``: half resolution, 4 spp, and the exposure shortened by the pixel area's growth
    (the same lens on 4x bigger pixels would saturate); the map's geometry unchanged."""
    scn = exp.scenario
    render = replace(scn.render, resolution_scale=QUICK_SCALE * scn.render.resolution_scale, spp=QUICK_SPP)
    sensor = replace(exp.stereo_sensor, exposure_s=exp.stereo_sensor.exposure_s * QUICK_SCALE ** 2)
    return replace(exp, scenario=replace(scn, render=render), stereo_sensor=sensor)


def load_map_scenario(path, *, overrides=()) -> tuple[Experiment, dict]:
    """The experiment and the raw ``[map]`` section of a mapping scenario TOML."""
    from pathlib import Path

    from harness.experiment.spec import experiment_from_mapping
    from scenes.scenario import _read_toml
    data = _read_toml(Path(path))
    section = data.pop("map", None)
    if section is None:
        raise HarnessError(f"{path}: no [map] section (the scan plan); see harness.mapping.run")
    return experiment_from_mapping(data, source=str(path), overrides=overrides), section
