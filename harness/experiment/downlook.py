"""The 2-axis sway sensor's calibration from the down-looking rig's design values (issue 15)."""
from __future__ import annotations

from harness.render.downlook import camera_spec
from scenes import downlook
from scenes.rig import reference_pose, rope_pivot
from sensors.sway import DownlookCalibration, TargetPattern


def nominal_calibration(scn, *, black_level_dn: float = 0.0) -> DownlookCalibration:
    """The 2-axis sensor's calibration from the rig's design values (no rest-frame fit)."""
    spec = camera_spec(scn)
    dl = scn.downlook
    pivot = rope_pivot(scn, reference_pose(scn))
    cam = downlook.camera_pose(dl, pivot)
    t = dl.target
    return DownlookCalibration(fx=spec.fx_px, fy=spec.fx_px, cx=spec.cx_px, cy=spec.cy_px,
                               width_px=spec.width_px, height_px=spec.height_px,
                               cam_to_trolley=tuple(map(tuple, cam.R_world_from_cv)),
                               pivot_m=tuple(float(v) for v in pivot - cam.centre_m),
                               pattern=TargetPattern(t.radius_m, t.marker_radius_m, t.marker_offset_m),
                               black_level_dn=black_level_dn)
