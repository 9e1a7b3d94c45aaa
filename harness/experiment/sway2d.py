"""The 2-axis down-looking sway sensor in an experiment: its frames and its scoring (the cheap half;
the render is :func:`harness.render.downlook.render_downlook_radiance`), beside the side camera's
rope sensor, and render adequacy judged on its view.

Where ``downlook.enabled``, :func:`harness.render.renders.render_experiment` adds the rig's
sequence (``downlook/radiance`` and truth ``downlook``) and :func:`harness.experiment.pipeline.evaluate`
scores the production sensor ``sensors.sway:DownlookSwaySensor`` on it with the rig's design
calibration (:func:`harness.experiment.downlook.nominal_calibration`): metrics ``sway2d.*``
(:mod:`harness.metrics.sway2d`). The side sensor keeps scoring θx of the same sway, so under a
2-axis sway its ``sway.*`` figures carry the cross-axis effect the down-looking sensor avoids.
The rig's camera and its exposure by design: :func:`harness.render.downlook.nir_camera` (render
code: the exposure sets the sub-frame times, so the render key must fix it).
"""
from __future__ import annotations

import math
import time

import numpy as np

from harness import seeds
from harness.experiment.downlook import capture_sequence, nominal_calibration
from harness.render.downlook import nir_camera, render_downlook_radiance
from scenes.rig import reference_pose
from sensors.common import Frame

#: The 2-axis sensor scored (not a module under test: the harness's own reference sensor).
SENSOR = "sensors.sway:DownlookSwaySensor"


def render_downlook(exp, *, progress=None) -> tuple[dict, dict]:
    """The rig's sequence as render-cache arrays and truth: ``({"downlook/radiance": ...}, truth)``."""
    radiance, truth = render_downlook_radiance(exp.scenario, progress=progress)
    return {"downlook/radiance": radiance}, truth


def downlook_frames(exp, radiance: np.ndarray, truth: dict) -> list[Frame]:
    """DN frames of the rig's camera (EMVA 1288 model, seeded per frame) with the hoist encoder's count."""
    return capture_sequence(exp.scenario, nir_camera(exp.scenario), radiance, truth, seed=exp.scenario.seed)


def evaluate_sway2d(exp, radiance: np.ndarray, truth: dict) -> tuple[dict, dict, dict, dict]:
    """The 2-axis sensor (one instance: it tracks) on every frame, scored: ``(metrics, counts,
    timings_ms, details)`` as :class:`~harness.experiment.pipeline.Outcome` holds them, with
    ``sway2d.*`` metrics, dropouts by reason and the per-frame series in the details. (No Outcome
    here: the pipeline imports this module.)"""
    from harness import metrics as metrics_lib
    from sensors.sway import DownlookSwaySensor
    frames = downlook_frames(exp, radiance, truth)
    cam = nir_camera(exp.scenario)
    sensor = DownlookSwaySensor(nominal_calibration(exp.scenario, black_level_dn=cam.spec.black_level_dn))
    est = np.full((len(frames), 4), np.nan)     # x, y, rope length, confidence
    lat, reasons = [], {}
    for i, f in enumerate(frames):
        t0 = time.perf_counter()
        r = sensor.measure(f)
        lat.append((time.perf_counter() - t0) * 1e3)
        if r:
            est[i] = (r.sway_x_deg, r.sway_y_deg, r.rope_length_m, r.confidence)
            if r.confidence == 0:
                reasons["zero_confidence"] = reasons.get("zero_confidence", 0) + 1
        else:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    scores = metrics_lib.score_sway2d(truth["sway_x_deg"], truth["sway_y_deg"], est[:, 0], est[:, 1],
                                      rope_length_true_m=truth["rope_length_m"], rope_length_est_m=est[:, 2],
                                      confidence=est[:, 3], latency_ms=lat)
    dropouts = len(frames) - scores.x.n_measured
    details = {"timestamp_s": list(truth["timestamp_s"]), "sway_x_true_deg": list(truth["sway_x_deg"]),
               "sway_y_true_deg": list(truth["sway_y_deg"]), "sway_x_est_deg": est[:, 0].tolist(),
               "sway_y_est_deg": est[:, 1].tolist(), "rope_length_true_m": list(truth["rope_length_m"]),
               "rope_length_est_m": est[:, 2].tolist(), "latency_ms": lat, "reasons": reasons,
               "exposure_s": cam.spec.exposure_s}
    return (scores.as_metrics(),
            {"sway2d.dropouts": dropouts, **{f"sway2d.no_measurement.{k}": v for k, v in reasons.items()}},
            {"sway2d.per_frame_median": float(np.median(lat))}, details)


def side_cross_axis_deg(scn, sway_truth: dict) -> np.ndarray:
    """Per frame of the side camera's sequence: the image angle of the true rope minus the one it
    would have with the same θx and no θy [deg] (``image_angle_deg`` of
    :func:`harness.render.sequence.frame_truth`): what the geometry alone adds to a side sensor's
    reading under a 2-axis sway (paper-lab: tan φ = tan θx / (1 + 0.75 tan θy)), whatever the
    sensor. Image degrees; the side sensor's calibration maps them to sway degrees (about 1:1 for a
    camera square to the sway plane)."""
    from harness.render.sequence import frame_truth
    ref = reference_pose(scn)
    out = []
    for i, angle in enumerate(sway_truth["image_angle_deg"]):
        planar = ref.moved(trolley_x_m=sway_truth["trolley_x_m"][i], bridge_y_m=sway_truth["bridge_y_m"][i],
                           sway_x_deg=sway_truth["sway_x_deg"][i], sway_y_deg=0.0,
                           rope_length_m=sway_truth["rope_length_m"][i])
        out.append(float(angle) - frame_truth(scn, planar)["image_angle_deg"])
    return np.asarray(out)


def assess_downlook(scn, *, spp: int, warn: bool = True):
    """:func:`harness.render.adequacy.assess` on the rig's view at its reference pose, twice at
    ``spp``, against its NIR camera at the design exposure, in band radiance."""
    from harness.render.adapter import stratified_spp
    from harness.render.adequacy import ASSESSMENT_SEEDS, assess
    from harness.render.downlook import DownlookRenderer
    renderer = DownlookRenderer(scn)
    a, b = (renderer.radiance(spp=spp, seed=s) for s in ASSESSMENT_SEEDS)
    return assess(a, b, nir_camera(scn).spec, spp=stratified_spp(spp), warn=warn, input_unit="W/(m2 sr)")


def sensor_adequacy(scn, *, spp: int, n_poses: int = 8, max_sway_deg: float = 5.0, seed: int = 0) -> dict:
    """Render adequacy judged by the 2-axis sensor's reading instead of per-pixel noise (which is
    blind to the disc's edge, :func:`assess_downlook`): at ``n_poses`` seeded 2-axis poses (within
    +-``max_sway_deg``; poses where a reading drops are left out), the reading's change between two
    render seeds under one camera noise draw (render noise) against its change between two camera
    noise draws of one render (camera noise). ``ratio`` = RMS of the first / RMS of the second over poses and both axes
    [1]; the bound is the renders' (1/3), and ``recommended_spp`` = ``spp (ratio / bound)^2``
    (render noise falls at least as 1/sqrt(spp)).

    "One camera noise draw" is the same noise in DN on both renders: one capture's deviation from
    its noise-free mean (:meth:`~harness.camera.sensor.CameraSensor.expected_dn`) added to the other
    render's mean. Capturing both renders with one seed would not hold it: the Poisson draws take a
    varying count of random numbers per pixel, so after the first pixel whose mean differs the two
    frames' shot, dark, read and quantisation noise are independent draws, and the render term then
    carries about the whole camera noise (a floor near 1 whatever the spp)."""
    from harness.render.adequacy import MAX_RENDER_TO_SENSOR_NOISE
    from harness.render.downlook import DownlookRenderer
    from sensors.sway import DownlookSwaySensor
    cam = nir_camera(scn)
    cal = nominal_calibration(scn, black_level_dn=cam.spec.black_level_dn)
    rng = np.random.default_rng(seed)
    ref = reference_pose(scn)
    renderer = DownlookRenderer(scn, ref)
    unit = "W/(m2 sr)"

    def noise_dn(img, noise_seed: int) -> np.ndarray:
        cap = cam.capture(img, seed=noise_seed, input_unit=unit)
        return cap.image_dn - cam.expected_dn(img, exposure_s=cap.exposure_s, input_unit=unit)

    def reading(img, noise: np.ndarray) -> np.ndarray:
        dn = np.clip(np.rint(cam.expected_dn(img, input_unit=unit) + noise), 0, cam.spec.saturation_dn)
        r = DownlookSwaySensor(cal).measure(Frame(dn.astype(np.uint16), 0.0, bit_depth=cam.spec.bit_depth))
        return np.array([r.sway_x_deg, r.sway_y_deg]) if r else np.full(2, np.nan)

    d_render, d_camera = [], []
    for k, (tx, ty) in enumerate(rng.uniform(-max_sway_deg, max_sway_deg, size=(n_poses, 2))):
        renderer.set_crane_pose(ref.moved(sway_x_deg=float(tx), sway_y_deg=float(ty)))
        a, b = (renderer.radiance(spp=spp, seed=seeds.render_seed(seed, "sway2d.adequacy", k, s)) for s in (1, 2))
        n0, n1 = (noise_dn(a, seeds.render_seed(seed, "sway2d.adequacy.noise", k, s)) for s in (1, 2))
        ra = reading(a, n0)
        d_render.append(ra - reading(b, n0))
        d_camera.append(ra - reading(a, n1))
    ok = np.isfinite(np.asarray(d_render)).all(axis=1) & np.isfinite(np.asarray(d_camera)).all(axis=1)
    if not ok.any():
        raise ValueError(f"the 2-axis sensor read none of the {n_poses} poses at {spp} spp")
    rms_r, rms_c = (float(np.sqrt(np.mean(np.square(np.asarray(d)[ok])))) for d in (d_render, d_camera))
    ratio = rms_r / rms_c
    return {"spp": int(spp), "poses": int(ok.sum()), "render_rms_deg": rms_r / math.sqrt(2),
            "camera_rms_deg": rms_c / math.sqrt(2), "ratio": ratio,
            "recommended_spp": max(1, math.ceil(spp * (ratio / MAX_RENDER_TO_SENSOR_NOISE) ** 2))}
