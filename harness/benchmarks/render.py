"""Render benchmark: one warm 640x480 view of the paper-lab hall (64 spp, no haze), and the exact
truth pass. The render budget: <= 2 s for the view and <= 0.5 s for the truth pass on this 2-core
machine with the CPU backend.

Haze series: the stereo view at 20 m visibility rendered by HazePath and by volpath, the same
with a dust plume (:data:`PLUME`, a grid medium) by both, and the clear view by DiffusePath,
each priced at EQUAL render noise: the time of one frame at the
spp where the adequacy ratio (render noise / camera temporal noise, :mod:`harness.render.adequacy`)
meets its bound of 1/3. Render time grows as spp and noise falls as 1/sqrt(spp), so that time is
``t(spp) * (ratio(spp) / bound)^2``, from two renders (seeds 1, 2) at a measured spp. They run at
:data:`HAZE_RESOLUTION_SCALE` (the same lens on bigger pixels, exposures scaled by the pixel area
so the cameras see the same photons per pixel) to keep volpath's frames affordable; compare the
three series with each other, within one run.

Down-looking series (the 2-axis rig's 640x480 NIR view, paper-lab, 1 m rope, night: the lamp at the
lens alone): ``render.downlook_view_<n>spp`` at the spp ``craneval adequacy`` asks for on that view
(:func:`harness.experiment.sway2d.assess_downlook`, recorded as ``render.downlook_adequacy_spp``),
``render.downlook_view_16spp`` (the spp of the rendered 2-axis tests) and
``render.downlook_view_16spp_path`` (the same with Mitsuba's ``path`` at depth 2, the integrator the
view had before ``direct`` was chosen for it); quote them as ratios to ``render.stereo_view_64spp``
of the same run. The budget: <= 0.3 s a frame at the adequacy spp.
"""
from __future__ import annotations

import gc
import time

from harness.render.hall import HallRenderer
from scenes.scenario import load_preset

HAZE_VISIBILITY_M = 20.0
HAZE_RESOLUTION_SCALE = 0.25
#: Measured spp per series: enough for a stable median noise, few for volpath's slow frames.
HAZE_SPP = {"clear": 64, "haze": 16, "volpath": 16, "plume": 16, "plume_volpath": 16}
#: The plume series' dust source: on the floor in the middle of the stereo view, three times the
#: background's extinction through its cross-section at the source.
PLUME = {"source_m": [3.0, 5.0, 0.2], "rate_m": 3.0, "spread_m": 0.6}


def run(*, repeats: int) -> dict[str, list[float]]:
    scn = load_preset("paper-lab", overrides=["render.spp=64"])
    r = HallRenderer(scn)
    r.radiance("stereo_camera", spp=64, seed=0)  # warm-up: kernel compilation
    r.truth("stereo_camera")
    out: dict[str, list[float]] = {"render.stereo_view_64spp": [], "render.truth_pass": [],
                                   "render.sway_view_64spp": []}
    for i in range(repeats):
        t0 = time.perf_counter()
        r.radiance("stereo_camera", spp=64, seed=i + 1)
        t1 = time.perf_counter()
        r.truth("stereo_camera")
        t2 = time.perf_counter()
        r.radiance("sway_camera", spp=64, seed=i + 1)
        t3 = time.perf_counter()
        out["render.stereo_view_64spp"].append((t1 - t0) * 1e3)
        out["render.truth_pass"].append((t2 - t1) * 1e3)
        out["render.sway_view_64spp"].append((t3 - t2) * 1e3)
    del r
    gc.collect()
    out.update(downlook_series(repeats=repeats))
    out.update(haze_at_equal_noise(repeats=repeats))
    return out


def downlook_series(*, repeats: int) -> dict[str, list[float]]:
    """The down-looking view's frame times [ms] (module docstring) at a swung pose."""
    from harness.experiment.sway2d import assess_downlook
    from harness.render import backend
    from harness.render.adapter import render
    from harness.render.downlook import DownlookRenderer
    from scenes.rig import reference_pose
    scn = load_preset("paper-lab", overrides=["downlook.enabled=true"])
    n = assess_downlook(scn, spp=4, warn=False).recommended_spp
    r = DownlookRenderer(scn, reference_pose(scn).moved(sway_x_deg=5.0, sway_y_deg=-3.0))
    path = backend.mitsuba().load_dict({"type": "path", "max_depth": 2})
    series = {f"render.downlook_view_{n}spp": (n, r.integrator), "render.downlook_view_16spp": (16, r.integrator),
              "render.downlook_view_16spp_path": (16, path)}
    for spp, integrator in series.values():
        render(r.scene, spp=spp, seed=0, integrator=integrator)   # warm-up: kernel compilation
    out: dict[str, list[float]] = {k: [] for k in series}
    for i in range(repeats):
        for key, (spp, integrator) in series.items():
            t0 = time.perf_counter()
            render(r.scene, spp=spp, seed=i + 1, integrator=integrator)
            out[key].append((time.perf_counter() - t0) * 1e3)
    out["render.downlook_adequacy_spp"] = [float(n)] * repeats
    del r
    gc.collect()
    return out


def _experiment(scale: float, haze: bool, plume: bool = False):
    from harness.experiment.spec import experiment_from_mapping
    area = (1.0 / scale) ** 2  # pixel area against paper-lab's
    ov = [f"render.resolution_scale={scale}", f"stereo_sensor.exposure_s={0.01 / area}"]
    if haze:
        ov += ["haze.enabled=true", f"haze.visibility_m={HAZE_VISIBILITY_M}"]
    return experiment_from_mapping({"preset": "paper-lab", **({"haze": {"plumes": [PLUME]}} if plume else {})},
                                   overrides=ov)


def _at_bound_ms(renderer, integrator, spec, spp: int) -> tuple[float, float]:
    """(ms of one frame at the spp where the adequacy ratio meets its bound, the ratio at ``spp``)."""
    from harness.render.adapter import render, stratified_spp
    from harness.render.adequacy import MAX_RENDER_TO_SENSOR_NOISE, assess
    imgs, times = [], []
    for seed in (1, 2):
        t0 = time.perf_counter()
        imgs.append(render(renderer.scene, spp=spp, seed=seed, sensor=0, integrator=integrator))
        times.append(time.perf_counter() - t0)
    ratio = assess(imgs[0], imgs[1], spec, spp=stratified_spp(spp), warn=False).ratio
    return min(times) * 1e3 * (ratio / MAX_RENDER_TO_SENSOR_NOISE) ** 2, ratio


def haze_at_equal_noise(*, repeats: int, scale: float = HAZE_RESOLUTION_SCALE,
                        spp: dict[str, int] | None = None) -> dict[str, list[float]]:
    """The stereo view priced at equal render noise [ms]: clear (DiffusePath), haze (HazePath), haze
    (volpath), haze with a plume (HazePath, volpath); plus the adequacy ratio x 1000 of each at its
    measured spp (``*.ratio_milli``)."""
    from harness.experiment.spec import camera_sensor_spec
    from harness.render.adapter import render
    spp = {**HAZE_SPP, **(spp or {})}
    out: dict[str, list[float]] = {}
    v = f"render.haze{HAZE_VISIBILITY_M:g}m"
    keys = {"clear": "render.clear_stereo_at_bound", "haze": f"{v}_stereo_at_bound",
            "volpath": f"{v}_volpath_stereo_at_bound", "plume": f"{v}_plume_stereo_at_bound",
            "plume_volpath": f"{v}_plume_volpath_stereo_at_bound"}
    for name, haze, own in (("clear", False, True), ("haze", True, True), ("volpath", True, False),
                            ("plume", True, True), ("plume_volpath", True, False)):
        exp = _experiment(scale, haze, plume=name.startswith("plume"))
        r = HallRenderer(exp.scenario)
        integrator = r.integrator if own else None
        render(r.scene, spp=1, seed=0, integrator=integrator)  # warm-up: kernel compilation
        spec = camera_sensor_spec(exp, "stereo")
        key = keys[name]
        for _ in range(repeats):
            ms, ratio = _at_bound_ms(r, integrator, spec, spp[name])
            out.setdefault(key, []).append(ms)
            out.setdefault(f"{key}.ratio_milli", []).append(ratio * 1e3)
        del r
        gc.collect()  # free the scene before the next loads (mitsuba.md: else a recompile)
    return out
