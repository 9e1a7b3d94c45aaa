"""What the render cache stores for one experiment, and the render that makes it: the stereo pair and
the sway sequence as plain arrays and JSON-able truth (the expensive, cacheable half of an experiment;
:mod:`harness.experiment.pipeline` is the cheap half that senses and scores)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.render import backend
from harness.render.adequacy import assess_task
from harness.render.capture import capture_stereo
from harness.render.hall import HallRenderer
from harness.render.sequence import render_sway_sequence
from scenes.feasibility import lamps_reaching
from scenes.hall import object_table


@dataclass
class Renders:
    """What the render cache stores for one experiment: arrays and JSON-able truth."""

    arrays: dict[str, np.ndarray]
    truth: dict


def stereo_renders(exp, renderer: HallRenderer, st) -> Renders:
    """The stereo half of the renders (everything ``evaluate_stereo`` reads) from a capture."""
    view = st.views[0]
    arrays = {
        "stereo/radiance": np.stack(st.radiance).astype(np.float32),
        "stereo/disparity_px": st.disparity_px.astype(np.float32),
        "stereo/visible_both": st.visible_both,
        "stereo/depth_z_m": view.depth_z_m.astype(np.float32),
        "stereo/position_m": view.position_m.astype(np.float32),
        "stereo/object_id": view.object_id,
    }
    truth = {
        "objects": renderer.object_names,
        "scene_objects": object_table(exp.scenario, renderer.object_names),
        "stereo": {"counts": st.counts, "timestamps_s": st.timestamps_s, "rotation_rad": st.rotation_rad.tolist(),
                   "true_baseline_m": float(np.linalg.norm(st.poses[1].centre_m - st.poses[0].centre_m)),
                   "markers": st.markers[0], "render_seeds": st.render_seeds,
                   "camera_centre_m": np.asarray(st.poses[0].centre_m).tolist()},
        "lighting": {"lamp_scale": renderer.lamp_scale,
                     "target_illuminance_lux": exp.scenario.lighting.target_illuminance_lux,
                     "lamps_reaching_target": lamps_reaching(exp.scenario)["lit"]},
    }
    return Renders(arrays, truth)


def render_experiment(exp, *, progress=None) -> Renders:
    scn = exp.scenario
    r = HallRenderer(scn)
    st = capture_stereo(scn, r, exposure_s=exp.stereo_sensor.exposure_s, progress=progress)
    out = stereo_renders(exp, r, st)
    seq = render_sway_sequence(scn, r, exposure_s=exp.sway_sensor.exposure_s, progress=progress)
    out.arrays["sway/radiance"] = seq.radiance
    out.truth["sway"] = seq.truth
    out.truth["render"] = {"backend": backend.info().variant}  # a cache hit elsewhere still says what rendered it
    # Each task checks its own render noise against its cameras (flagged in results and report).
    out.truth["adequacy"] = assess_task(exp, r)
    if scn.downlook.enabled:
        del r   # one loaded scene at a time
        from harness.render.downlook import render_downlook_radiance
        out.arrays["downlook/radiance"], out.truth["downlook"] = render_downlook_radiance(scn, progress=progress)
    return out


def rendered_by(renders: Renders) -> str | None:
    """The backend variant that rendered ``renders`` (None: an entry cached before it was recorded)."""
    return (renders.truth.get("render") or {}).get("backend")
