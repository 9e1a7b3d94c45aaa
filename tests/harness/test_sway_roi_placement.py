"""The sway calibration's ROI follows the rope, wherever the sway camera hangs (
a sway camera level with the pivot could not be calibrated, the ROI being fixed to the middle rows)."""
from __future__ import annotations

import pytest

from harness.experiment.calibration import SWAY_ROI_PIVOT_MARGIN_PX, sway_calibration
from harness.experiment.spec import experiment_from_mapping
from scenes.camera import project
from scenes.rig import camera_pose, camera_spec, reference_pose, rope_length, rope_pivot


def _scn(preset, *overrides):
    return experiment_from_mapping({"preset": preset}, overrides=list(overrides)).scenario


@pytest.mark.parametrize("preset", ["paper-lab", "industrial-bay", "coil-store"])
def test_presets_keep_the_middle_quarter(preset):
    """Where the rope hangs through the image middle the ROI is the middle quarter, as before."""
    assert sway_calibration(_scn(preset)).roi_rows == (180, 300)


@pytest.mark.parametrize("z_m", [0.0, 0.05])
def test_a_camera_level_with_or_above_the_pivot_gets_rows_below_it(z_m):
    scn = _scn("paper-lab", f"sway_camera.offset_m=[0.0, -0.8, {z_m}]")
    cal = sway_calibration(scn)
    top, bottom = cal.roi_rows
    assert top >= cal.pivot_px[1] + SWAY_ROI_PIVOT_MARGIN_PX and bottom - top == 120
    # the rope is there: its end at rest lies below the ROI (or beyond the image)
    pose = reference_pose(scn)
    end = rope_pivot(scn, pose) - [0.0, 0.0, rope_length(scn, pose)]
    v_end = project(camera_spec(scn, "sway_camera"), camera_pose(scn, "sway_camera", pose), end)[1]
    assert v_end >= bottom
