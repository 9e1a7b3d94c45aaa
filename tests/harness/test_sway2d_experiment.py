"""The 2-axis rig in experiments: the side camera's cross-axis figure against the paper's formula,
the design exposure against a render, and a sweep task that scores the 2-axis sensor."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.experiment import sway2d
from harness.render.sequence import frame_truth
from scenes.rig import reference_pose
from scenes.scenario import load_preset


@pytest.mark.parametrize("sway_x_deg, sway_y_deg", [(5.0, -10.0), (5.0, 10.0), (2.0, 3.0), (-4.0, 5.0)])
def test_side_cross_axis_is_the_papers_formula_in_paper_lab(sway_x_deg, sway_y_deg):
    """tan φ = tan θx / (1 + 0.75 tan θy) in the paper-lab geometry, so the cross-axis part is φ - θx."""
    scn = load_preset("paper-lab")
    pose = reference_pose(scn).moved(sway_x_deg=sway_x_deg, sway_y_deg=sway_y_deg, rope_length_m=scn.rope.length_m)
    t = frame_truth(scn, pose)
    got = sway2d.side_cross_axis_deg(scn, {k: [v] for k, v in t.items()})[0]
    tx, ty = math.radians(sway_x_deg), math.radians(sway_y_deg)
    want = math.degrees(math.atan(math.tan(tx) / (1 + 0.75 * math.tan(ty)))) - sway_x_deg
    assert got == pytest.approx(want, abs=1e-9)
    assert abs(got) > 0.05                      # a real effect at these angles, not a zero that passes


@pytest.mark.parametrize("rope_m", [1.0, 2.5])
def test_design_exposure_puts_the_rendered_plateau_near_its_share(rope_m):
    """The exposure from R_A I / d^2 (no render) against the rendered target's brightest pixels."""
    from harness.camera.sensor import CameraSensor
    from harness.render.downlook import DownlookRenderer
    scn = load_preset("paper-lab", overrides=["downlook.enabled=true", "render.resolution_scale=0.25",
                                              f"rope.length_m={rope_m}"])
    cam = sway2d.camera(scn)
    img = DownlookRenderer(scn).radiance(spp=4, seed=0)
    dn = CameraSensor(cam.spec).expected_dn(img, input_unit="W/(m2 sr)")
    plateau = float(np.percentile(dn, 99.9))
    share = (plateau - cam.spec.black_level_dn) / (cam.spec.saturation_dn - cam.spec.black_level_dn)
    # the lamp's vignetting-free on-axis figure; cos^4 and the 1/cos(observation) term move it a little
    assert share == pytest.approx(sway2d.PLATEAU_SHARE, rel=0.1)
