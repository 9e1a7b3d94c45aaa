"""The down-looking target renderer (tests/sensors/downlook_synth.py) is exact where the sensor's tests rely on it.

The expected values are independent of the renderer's ray casting: the forward pinhole projection
of the disc's centre (a small disc's image centre tends to it), the closed-form section of a
circular cone by the image plane (:func:`sensors.sway.downlook_geometry.section_of_cone`, derived
analytically), and the EMVA 1288 photon-transfer relation (variance = K * signal + read noise^2).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from downlook_synth import DownlookScene, HookPose, coverage, expose, mean_signal_dn, project, target_frame
from sensors.sway.downlook import TargetPattern
from sensors.sway.downlook_geometry import disc_image_centre, section_of_cone

#: a small disc's image centre against the projection of its centre [px] (the brief's bound)
SMALL_CENTRE_PX = 0.01
#: a large disc's image against the closed-form cone section: centre [px], variance and area [relative]
SECTION_CENTRE_PX = 0.01
SECTION_REL = 0.002
DISTORTED = (-0.15, 0.05, 0.001, -0.0005, 0.01)
SMALL = TargetPattern(radius_m=0.02, marker_radius_m=0.005, marker_offset_m=0.04)


def _disc_moments(cov: np.ndarray, centre_px, radius_px: float):
    """Coverage-weighted centroid (u, v), 2x2 second moments and total of the pixels near one disc."""
    v, u = np.mgrid[0:cov.shape[0], 0:cov.shape[1]] + 0.5
    near = (u - centre_px[0]) ** 2 + (v - centre_px[1]) ** 2 < (1.5 * radius_px) ** 2
    w = cov * near
    sw = w.sum()
    uc, vc = (w * u).sum() / sw, (w * v).sum() / sw
    du, dv = u - uc, v - vc
    m = np.array([[(w * du * du).sum(), (w * du * dv).sum()], [(w * du * dv).sum(), (w * dv * dv).sum()]]) / sw
    return np.array([uc, vc]), m, sw


@pytest.mark.parametrize("dist", [(0.0,) * 5, DISTORTED], ids=["pinhole", "distorted"])
@pytest.mark.parametrize("sway", [(0.0, 0.0), (10.0, 0.0), (-7.0, 9.0), (14.0, -14.0)])
def test_small_disc_centroid_is_its_projected_centre(dist, sway):
    scene = DownlookScene(dist=dist, pattern=SMALL)
    pose = HookPose(sway[0], sway[1], 4.0, hook_rotation_deg=30.0)
    centre = target_frame(scene, pose)[0]
    uv = project(scene, centre[None, :])[0]
    got, _m, _sw = _disc_moments(coverage(scene, pose), uv, scene.fx * SMALL.radius_m / 4.0)
    assert np.abs(got - uv).max() <= SMALL_CENTRE_PX


@pytest.mark.parametrize("sway", [(10.0, 0.0), (-7.0, 9.0), (0.0, -12.0)])
def test_large_disc_image_is_the_cone_section(sway):
    """A 0.125 m disc at 2 m: its image centre sits ~0.6 px off the projected centre, as the section says."""
    scene = DownlookScene()
    pose = HookPose(sway[0], sway[1], 2.0)
    centre, e1, e2 = target_frame(scene, pose)
    cam = centre @ np.asarray(scene.cam_to_trolley)            # camera coordinates of the disc centre
    theta = math.atan2(math.hypot(cam[0], cam[1]), cam[2])
    alpha = math.atan(scene.pattern.radius_m / np.linalg.norm(cam))
    off, semi_r, semi_t = section_of_cone(theta, alpha)
    radial = cam[:2] / math.hypot(cam[0], cam[1])
    expect_uv = np.array([scene.cx, scene.cy]) + scene.fx * off * radial
    got, m, sw = _disc_moments(coverage(scene, pose), project(scene, centre[None, :])[0], scene.fx * semi_t)
    assert np.abs(got - expect_uv).max() <= SECTION_CENTRE_PX
    assert np.linalg.norm(got - project(scene, centre[None, :])[0]) > 0.3     # the effect is real here
    tang = np.array([-radial[1], radial[0]])
    # pixel-integrated coverage: a uniform ellipse's a^2 / 4 plus the pixel's 1/12 (Sheppard)
    assert radial @ m @ radial == pytest.approx((scene.fx * semi_r) ** 2 / 4 + 1 / 12, rel=SECTION_REL)
    assert tang @ m @ tang == pytest.approx((scene.fx * semi_t) ** 2 / 4 + 1 / 12, rel=SECTION_REL)
    assert sw == pytest.approx(math.pi * scene.fx ** 2 * semi_r * semi_t, rel=SECTION_REL)


def test_exposure_follows_photon_transfer_and_is_seeded():
    scene = DownlookScene(gain_dn_per_e=0.1, read_noise_dn=2.0, black_dn=8.0, bit_depth=8)
    signal = np.full((400, 400), 100.0)
    a = expose(scene, signal, np.random.default_rng(3)).astype(float)
    assert a.mean() == pytest.approx(108.0, abs=0.05)
    assert a.var() == pytest.approx(0.1 * 100 + 4 + 1 / 12, rel=0.03)    # shot + read + quantisation
    b = expose(scene, signal, np.random.default_rng(3))
    assert np.array_equal(a, b)
    clipped = expose(scene, np.full((4, 4), 500.0), np.random.default_rng(0))
    assert clipped.dtype == np.uint8 and (clipped == 255).all()


def test_motion_blur_averages_the_sub_frame_poses():
    """Motion blur is the mean signal over the sub-frame poses: it smears along the motion only."""
    scene = DownlookScene(background_dn=0.0)
    poses = [HookPose(5.0 + 0.2 * k, 0.0, 3.0) for k in range(5)]
    blurred = mean_signal_dn(scene, poses)
    assert np.allclose(blurred, sum(mean_signal_dn(scene, [p]) for p in poses) / 5)
    sharp = mean_signal_dn(scene, [poses[2]])
    v, u = np.mgrid[0:scene.height_px, 0:scene.width_px] + 0.5
    spread = lambda img, c: float((img * (c - (img * c).sum() / img.sum()) ** 2).sum() / img.sum())
    assert spread(blurred, u) > spread(sharp, u) + 10.0     # ~0.06 rad of sway at 700 px: 40 px of travel
    assert spread(blurred, v) == pytest.approx(spread(sharp, v), rel=1e-3)


@pytest.mark.parametrize("sway", [(0.0, 0.0), (10.0, -6.0)])
def test_oblique_disc_image_centre(sway):
    """Pivot 0.3 m off the optical centre: the disc (perpendicular to the rope) is seen ~8 deg obliquely."""
    scene = DownlookScene(pivot_m=(0.3, -0.1, 0.0))
    pose = HookPose(sway[0], sway[1], 2.0)
    centre, e1, e2 = target_frame(scene, pose)
    r = np.asarray(scene.cam_to_trolley)
    x, y = disc_image_centre(r.T @ centre, r.T @ np.cross(e1, e2), scene.pattern.radius_m)
    expect_uv = np.array([scene.fx * x + scene.cx, scene.fy * y + scene.cy])
    got, _m, _sw = _disc_moments(coverage(scene, pose), expect_uv, scene.fx * scene.pattern.radius_m / 2.0)
    assert np.abs(got - expect_uv).max() <= SECTION_CENTRE_PX
