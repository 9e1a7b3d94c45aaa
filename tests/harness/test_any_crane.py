"""Any crane, on the harness side: stereo along the bridge, encoders of a standing axis, baselines
beyond the old 1 m cap, the paper job's rails that a user rotation must not replace, and its
exposure compensation that a user exposure must not replace."""
from __future__ import annotations

import numpy as np
import pytest

from harness.errors import UsageError
from harness.experiment.calibration import stereo_calibration
from harness.experiment.spec import experiment_from_mapping
from harness.paper.plan import PLANS, plan_experiments
from harness.render.capture import capture_stereo
from scenes.rig import camera_spec
from scenes.errors import ScenarioError
from scenes.scenario import load_preset

DISPARITY_DEPTH_TOL_PX = 1e-4


def test_stereo_along_the_bridge_truth_and_a_standing_trolley_count():
    """The camera turned so that image x runs along +y; the bridge moves B = 0.25 m between the
    shots: disparity x z = fx B, the trolley count is the same in both shots despite count jitter,
    and the bridge count moves by B / resolution (+- the jitter)."""
    scn = load_preset("industrial-bay", overrides=[
        "stereo.axis=bridge", "stereo_camera.image_down=[1.0, 0.0, 0.0]", "stereo_camera.offset_m=[2.0, 0.0, -1.5]",
        "staff.centre_m=[12.8, 20.0]", "encoders.count_noise_sigma=2.0", "render.resolution_scale=0.06", "render.spp=1"])
    cap = capture_stereo(scn)
    assert cap.crane_poses[1].bridge_y_m - cap.crane_poses[0].bridge_y_m == pytest.approx(0.25)
    spec = camera_spec(scn, "stereo_camera")
    v = np.isfinite(cap.disparity_px)
    assert v.mean() > 0.99
    err = np.abs(cap.disparity_px[v] - spec.fx_px * 0.25 / cap.views[0].depth_z_m[v])
    assert err.max() < DISPARITY_DEPTH_TOL_PX
    c0, c1 = cap.counts
    assert c0["trolley"] == c1["trolley"] and c0["hoist"] == c1["hoist"]
    assert abs((c1["bridge"] - c0["bridge"]) - 0.25 / scn.encoders.bridge_m_per_count) <= 20


def test_trolley_stereo_keeps_the_standing_bridge_count():
    scn = load_preset("paper-lab", overrides=["encoders.count_noise_sigma=3.0", "render.resolution_scale=0.1",
                                              "render.spp=1"])
    cap = capture_stereo(scn)
    assert cap.counts[0]["bridge"] == cap.counts[1]["bridge"]


def test_baselines_beyond_one_metre_where_the_markers_stay_in_view():
    """The 1 m cap is gone; what limits B is the markers leaving the second view (feasibility)."""
    scn = load_preset("industrial-bay", overrides=["stereo.baseline_m=1.05"])
    cal = stereo_calibration(scn)
    assert cal.disparity_range_px == (0, 624)   # ceil(2047.8 * 1.05 / 3.5 / 16) * 16
    with pytest.raises(ScenarioError, match="markers.markers.0.: inner corners leave the image in stereo shot 2"):
        load_preset("industrial-bay", overrides=["stereo.baseline_m=1.2"])


def test_paper_job_refuses_a_user_rotation_that_would_replace_its_rails():
    with pytest.raises(UsageError, match="the paper job sets stereo.rotation_mrad itself"):
        plan_experiments(PLANS["quick"], ["stereo.rotation_mrad=[0.0, 2.0, 0.0]"])
    stereo, _, _ = plan_experiments(PLANS["quick"], ["stereo.rotation_sigma_mrad=0.5"])
    assert stereo["rotated", 0].scenario.stereo.rotation_mrad == (0.0, 1.0, 0.0)


def test_quick_paper_compensates_a_users_exposure_for_its_half_resolution():
    """The quick plan's half-resolution sway frames get scale² = 1/4 the exposure; a user's
    exposure must be quartered too (it replaced the compensation before: 4x the light, 4.9 % of
    the pixels clipped). Without an override the value is the preset's times scale², as before."""
    scale = PLANS["quick"].sway_resolution_scale
    assert scale == 0.5
    preset_s = experiment_from_mapping({"preset": "paper-lab"}).sway_sensor.exposure_s
    _, sway, _ = plan_experiments(PLANS["quick"], [])
    assert sway.sway_sensor.exposure_s == preset_s * scale ** 2
    _, sway, _ = plan_experiments(PLANS["quick"], ["sway_sensor.exposure_s=0.004"])
    assert sway.sway_sensor.exposure_s == 0.004 * scale ** 2



def test_paper_job_keeps_needing_the_papers_six_markers():
    """``craneval paper`` is the replication (Tab. 2 row by row); another layout is ``evaluate``'s job."""
    two = "markers.markers=[{range_m = 1.3, image_target_px = [200.0, 150.0]}, {range_m = 1.8, image_target_px = [440.0, 330.0]}]"
    with pytest.raises(UsageError, match="needs the paper's 6 markers; the scenario has 2"):
        plan_experiments(PLANS["quick"], [two])
