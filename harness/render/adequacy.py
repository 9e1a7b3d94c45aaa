"""Render adequacy: is the path tracer's noise small against the simulated camera's own noise?

Two renders of the same view at the same spp with different seeds differ only by Monte-Carlo
noise, so ``(a - b) / sqrt(2)`` is one render's noise. Carried into DN through the camera's
noise-free response and compared with the EMVA 1288 temporal noise the camera adds itself
(``harness.camera.sensor.temporal_noise_dn``), it tells whether the render or the camera limits
what the sensor sees. Render noise falls as 1/sqrt(spp), so the spp that meets the bound follows.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from harness.camera.sensor import CameraSensor, CameraSensorSpec, temporal_noise_dn
from scenes.constants import REC709_LUMINANCE_WEIGHTS

#: The render-adequacy bound: render noise at most a third of the camera's temporal noise. Then the two
#: add in quadrature to at most sqrt(1 + 1/9) = 1.054 of the camera's noise alone.
MAX_RENDER_TO_SENSOR_NOISE = 1.0 / 3.0

_Y = np.array(REC709_LUMINANCE_WEIGHTS)


class RenderNoiseWarning(UserWarning):
    """Render noise exceeds the bound: the sensors are scored on the renderer's noise."""


@dataclass(frozen=True)
class Adequacy:
    """Median over the chosen pixels of render noise / camera noise, in DN, at ``spp``."""

    spp: int
    render_noise_dn: float      # median per-pixel render noise [DN]
    sensor_noise_dn: float      # median camera temporal noise [DN] at those pixels' signal
    ratio: float                # median of the per-pixel ratio
    recommended_spp: int        # spp at which the ratio meets MAX_RENDER_TO_SENSOR_NOISE

    @property
    def adequate(self) -> bool:
        return self.ratio <= MAX_RENDER_TO_SENSOR_NOISE


def assess(render_a: np.ndarray, render_b: np.ndarray, spec: CameraSensorSpec, *, spp: int,
           mask: np.ndarray | None = None, warn: bool = True, input_unit: str = "cd/m2") -> Adequacy:
    """Compare two same-spp renders (linear RGB, Y in cd/m²; or band radiance with ``input_unit``
    ``"W/(m2 sr)"``) of one view with ``spec``'s noise."""
    if render_a.shape != render_b.shape:
        raise ValueError(f"renders differ in shape: {render_a.shape} vs {render_b.shape}")
    cam = CameraSensor(spec)
    ya, yb = (r @ _Y if spec.colour == "mono" else r for r in (render_a, render_b))
    da, db = cam.expected_dn(ya, input_unit=input_unit), cam.expected_dn(yb, input_unit=input_unit)
    if da.ndim == 3:
        da, db = da.mean(axis=2), db.mean(axis=2)
    sat = (1 << spec.bit_depth) - 1
    mean_dn = 0.5 * (da + db)
    keep = (mean_dn > 1.0) & (mean_dn < 0.95 * sat)  # clipped pixels carry no noise of either kind
    if mask is not None:
        keep &= mask
    if not keep.any():
        raise ValueError("no pixel between dark and saturation to assess render noise on")
    render_dn = np.abs(da - db)[keep] / math.sqrt(2.0)
    sensor_dn = temporal_noise_dn(spec, mean_dn[keep])
    # |a-b|/sqrt2 is a half-normal draw: its median is 0.674 sigma, so rescale to a sigma.
    ratio = float(np.median(render_dn / sensor_dn) / 0.6745)
    rec = int(math.ceil(spp * (ratio / MAX_RENDER_TO_SENSOR_NOISE) ** 2))
    out = Adequacy(int(spp), float(np.median(render_dn) / 0.6745), float(np.median(sensor_dn)), ratio, max(1, rec))
    if warn and not out.adequate:
        _warn(out)
    return out


def _warn(out: Adequacy, prefix: str = "") -> None:
    warnings.warn(f"{prefix}render noise is {out.ratio:.2f} x the camera's temporal noise at {out.spp} spp "
                  f"(bound {MAX_RENDER_TO_SENSOR_NOISE:.2f}); about {out.recommended_spp} spp would meet it",
                  RenderNoiseWarning, stacklevel=3)


#: The two renders an assessment compares (any two distinct seeds would do; these are recorded).
ASSESSMENT_SEEDS = (1, 2)


def assess_experiment(exp, renderer=None, *, spp: int | None = None, warn: bool = True) -> dict[str, Adequacy]:
    """Render each camera's view twice (seeds :data:`ASSESSMENT_SEEDS`) at ``spp`` (default the
    scenario's) and assess each against its own camera: ``{"stereo": ..., "sway": ...}`` (the
    2-axis rig's view: :func:`harness.experiment.sway2d.assess_downlook`)."""
    from harness.experiment.spec import camera_sensor_spec
    from harness.render.adapter import stratified_spp
    from harness.render.hall import HallRenderer

    spp = int(exp.scenario.render.spp if spp is None else spp)
    renderer = renderer or HallRenderer(exp.scenario)
    out = {}
    for which in ("stereo", "sway"):
        a, b = (renderer.radiance(f"{which}_camera", spp=spp, seed=s) for s in ASSESSMENT_SEEDS)
        out[which] = assess(a, b, camera_sensor_spec(exp, which), spp=stratified_spp(spp), warn=False)
        if warn and not out[which].adequate:
            _warn(out[which], f"{which} camera: ")
    return out



#: A sweep task checks its own renders at this share of its spp (two renders per camera), then
#: scales the ratio to the task's spp by sqrt(assessed spp / task spp): render noise falls as
#: 1/sqrt(spp) for independent samples, and no slower for stratified ones, so the scaled ratio
#: is an upper estimate. Half the spp twice costs about one extra frame per camera.
TASK_SPP_SHARE = 0.5


def assess_task(exp, renderer) -> dict:
    """Render adequacy of one sweep task, JSON-able, for its renders' truth (the render cache keeps it).

    Per camera ``{"noise_ratio": r, "spp": task spp, "assessed_spp": n}``, where ``r`` is render
    noise over the camera's temporal noise at the task's spp (:func:`assess`), or None with a
    ``"reason"`` where no pixel lies between dark and saturation; then ``"noise_ratio"``, the worst
    camera's (None if neither was assessed), and ``"inadequate"``: 1 where it exceeds
    :data:`MAX_RENDER_TO_SENSOR_NOISE`, else 0. ``renderer`` is the task's HallRenderer (no reload).
    """
    from harness.experiment.spec import camera_sensor_spec
    from harness.render.adapter import stratified_spp

    spp = stratified_spp(int(exp.scenario.render.spp))
    half = stratified_spp(max(1, round(spp * TASK_SPP_SHARE)))
    out: dict = {}
    for which in ("stereo", "sway"):
        a, b = (renderer.radiance(f"{which}_camera", spp=half, seed=s) for s in ASSESSMENT_SEEDS)
        entry: dict = {"spp": spp, "assessed_spp": half}
        try:
            ad = assess(a, b, camera_sensor_spec(exp, which), spp=half, warn=False)
            entry["noise_ratio"] = ad.ratio * math.sqrt(half / spp)
        except ValueError as exc:  # every pixel dark or saturated: nothing to compare
            entry.update(noise_ratio=None, reason=str(exc))
        out[which] = entry
    ratios = [v["noise_ratio"] for v in out.values() if v["noise_ratio"] is not None]
    out["noise_ratio"] = max(ratios) if ratios else None
    out["inadequate"] = int(bool(ratios) and max(ratios) > MAX_RENDER_TO_SENSOR_NOISE)
    return out


def task_scores(adequacy: dict | None) -> tuple[dict[str, float], dict[str, int]]:
    """(metrics, counts) of :func:`assess_task`'s result for a task's outcome: ``render.noise_ratio``
    (and per camera), count ``render.inadequate``; count ``render.unassessed`` (cameras that could
    not be assessed). NaN and no counts for renders cached before tasks were assessed."""
    if adequacy is None:
        return {"render.noise_ratio": math.nan}, {}

    def num(v):
        return math.nan if v is None else float(v)
    metrics = {"render.noise_ratio": num(adequacy["noise_ratio"])}
    metrics.update({f"render.noise_ratio_{w}": num(adequacy[w]["noise_ratio"]) for w in ("stereo", "sway")})
    unassessed = sum(adequacy[w]["noise_ratio"] is None for w in ("stereo", "sway"))
    return metrics, {"render.inadequate": int(adequacy["inadequate"]), "render.unassessed": int(unassessed)}
