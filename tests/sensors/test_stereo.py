"""Motion stereo on pairs drawn in code (``stereo_synth``): exact truth for ranges, rotation, baseline.

Targets are the refined-mode requirements (the ones the rendered paper-lab scene is held to): every marker
within 0.5 % without rotation, within 1 % with up to 2 mrad rotation; paper mode several percent.
"""
from __future__ import annotations

import os
from functools import lru_cache

import numpy as np
import pytest
import stereo_synth as S

from sensors.common import EncoderCounts, Frame, NoMeasurement, SensorInputError
from sensors.stereo import MotionStereo, StereoResult, StereoSensor, workspace

#: Required: each marker's range error without rotation [%].
MAX_ERR_PCT = 0.5
#: Required: RMS range error without rotation [%].
MAX_RMS_PCT = 0.3
#: Required: with up to 2 mrad rotation [%].
MAX_ERR_ROTATED_PCT = 1.0
#: A z-score beyond this on a drawn pair means the stated sigma is dishonest.
MAX_Z = 3.5
#: The rotation about the baseline and the optical axis is well observed (0.05 mrad, 3 % of the applied) [rad].
ROT_TOL_XZ_RAD = 5e-5
#: About the image vertical it is weakly observed; the staff fusion narrows it [rad].
ROT_TOL_Y_RAD = 1.5e-4
#: Paper mode under rotation: at least one marker this far off [%] (the paper's regime).
PAPER_MIN_WORST_PCT = 2.0

ROTATION = (0.0015, -0.0012, 0.001)


@lru_cache(maxsize=None)
def pair(rotation=(0.0, 0.0, 0.0), start_x_m=1.2345, drop=(), staff=True, only_first=()):
    scene = S.paper_lab_scene(staff=staff, drop=drop)
    p = S.draw_pair(scene=scene, rotation_rad=rotation, start_x_m=start_x_m)
    if only_first:
        # the second shot misses these markers (e.g. the board was taken away between the shots)
        p2 = S.draw_pair(scene=S.paper_lab_scene(staff=staff, drop=drop + only_first), rotation_rad=rotation,
                         start_x_m=start_x_m)
        p.second = p2.second
    return p


@lru_cache(maxsize=None)
def measured(rotation=(0.0, 0.0, 0.0), start_x_m=1.2345, mode="refined", **kw):
    p = pair(rotation, start_x_m, **kw)
    return p, MotionStereo(S.calibration(), mode).measure(p.first, p.second)


def rel_errors_pct(p, res):
    truth = p.scene.marker_ranges_m
    return np.array([(m.range_m - truth[m.index]) / truth[m.index] * 100 for m in res.markers])


def test_protocol_is_satisfied():
    assert isinstance(MotionStereo(S.calibration()), StereoSensor)


@pytest.mark.parametrize("start_x_m", [1.2345, 0.4567])
def test_marker_ranges_without_rotation(start_x_m):
    """Six markers, truths from the drawn geometry; start positions change the encoder quantisation."""
    p, res = measured(start_x_m=start_x_m)
    assert isinstance(res, StereoResult)
    assert [m.index for m in res.markers] == list(range(6))
    err = rel_errors_pct(p, res)
    assert np.max(np.abs(err)) <= MAX_ERR_PCT, err
    assert np.sqrt(np.mean(err ** 2)) <= MAX_RMS_PCT, err
    truth = p.scene.marker_ranges_m
    z = [(m.range_m - truth[m.index]) / m.sigma_m for m in res.markers]
    assert np.max(np.abs(z)) <= MAX_Z, z
    for m in res.markers:
        assert 0 < m.sigma_baseline_m <= m.sigma_m


def test_marker_ranges_and_rotation_with_rotation():
    """A 2 mrad-class rotation, applied as the homography K R K^-1, is estimated and removed."""
    p, res = measured(rotation=ROTATION)
    err = rel_errors_pct(p, res)
    assert len(err) == 6 and np.max(np.abs(err)) <= MAX_ERR_ROTATED_PCT, err
    w = np.asarray(res.rotation_rad)
    assert abs(w[0] - ROTATION[0]) <= ROT_TOL_XZ_RAD
    assert abs(w[2] - ROTATION[2]) <= ROT_TOL_XZ_RAD
    assert abs(w[1] - ROTATION[1]) <= ROT_TOL_Y_RAD


def test_paper_mode_lands_in_the_papers_regime_under_rotation():
    """Whole pixels and no rectification: several percent, as in the paper's Tab. 2."""
    p, res = measured(rotation=ROTATION, mode="paper")
    assert res.rotation_rad is None
    err = rel_errors_pct(p, res)
    assert np.max(np.abs(err)) >= PAPER_MIN_WORST_PCT, err
    assert all(float(m.disparity_px).is_integer() for m in res.markers)


def test_baseline_is_fused_with_the_staff_and_the_boards():
    """The staff is drawn with 10 mm bands and the boards with 27 mm squares; read together at their
    different depths they bring B nearer the truth than the counts (and separate it from the
    rotation offset, which the staff alone cannot)."""
    p, res = measured(start_x_m=1.2345)
    b = res.baseline
    assert b.source in ("fused", "images")
    assert "staff" in b.references and sum(r.startswith("marker") for r in b.references) == 6
    assert b.staff_baseline_m is not None
    assert abs(b.baseline_m - p.baseline_m) < abs(b.encoder_baseline_m - p.baseline_m)
    assert b.sigma_m < b.encoder_sigma_m


def test_no_staff_leaves_the_boards_as_references():
    """Without the staff the boards' squares (and the floor) still separate B from the rotation offset."""
    p, res = measured(staff=False)
    assert res.baseline.staff_rejected is not None and res.baseline.staff_rejected.reason == "staff_not_found"
    assert sorted(res.baseline.references) == ["floor"] + [f"marker {i}" for i in range(6)]
    err = rel_errors_pct(p, res)
    assert np.max(np.abs(err)) <= MAX_ERR_PCT, err


def test_no_references_fall_back_to_encoders():
    """No staff, no boards and no dense map (so no floor): the counts are all there is, with their
    quantisation as sigma; with the dense map the floor is the one reference (beside the rotation
    fit's offset it narrows the baseline too)."""
    p = pair((0.0, 0.0, 0.0), 1.2345, staff=False, drop=(0, 1, 2, 3, 4, 5))
    res = MotionStereo(S.calibration(), compute_dense=False).measure(p.first, p.second)
    assert res.baseline.source == "encoders" and res.baseline.references == ()
    assert res.baseline.sigma_m == pytest.approx(S.calibration().trolley_m_per_count / np.sqrt(6))
    res = MotionStereo(S.calibration()).measure(p.first, p.second)
    assert res.baseline.references == ("floor",)
    assert res.baseline.source == "fused" and res.baseline.sigma_m < res.baseline.encoder_sigma_m


def test_dense_disparity_matches_truth():
    """Disparity on the first grid equals fx B / Z of the drawn depth (floor, staff, boards)."""
    p, res = measured()
    d = res.disparity_px
    assert d.shape == (S.HEIGHT, S.WIDTH) and d.dtype == np.float32
    ok = np.isfinite(d)
    assert ok.mean() > 0.8
    err = np.abs(d - p.truth_disparity_px)[ok]
    assert np.median(err) < 0.15 and np.mean(err > 1.0) < 0.05
    assert np.all(np.isfinite(res.depth_sigma_m[ok]))


def test_marker_missing_from_the_second_view_is_reported():
    p, res = measured(only_first=(2,))
    assert len(res.markers) == 5
    reasons = [m.reason for m in res.missing_markers]
    assert "marker_not_in_second_view" in reasons


@pytest.mark.parametrize("make, reason", [
    (lambda p: (p.first, Frame(p.second.image, 0.5, 8, p.first.counts)), "baseline_zero"),
    (lambda p: (p.first, Frame(np.zeros_like(p.second.image), 0.5, 8, p.second.counts)), "frame_black"),
    (lambda p: (p.first, Frame(np.full_like(p.second.image, 128), 0.5, 8, p.second.counts)), "frame_constant"),
    (lambda p: (p.first, Frame(np.full_like(p.second.image, 255), 0.5, 8, p.second.counts)), "frame_saturated"),
    (lambda p: (p.first, Frame(p.second.image[:, :320].copy(), 0.5, 8, p.second.counts)), "size_mismatch"),
])
def test_unusable_pairs_give_no_measurement(make, reason):
    p = pair()
    res = MotionStereo(S.calibration()).measure(*make(p))
    assert isinstance(res, NoMeasurement) and not res and res.reason == reason and res.detail


def test_wrong_types_raise():
    p = pair()
    sensor = MotionStereo(S.calibration())
    with pytest.raises(SensorInputError):
        sensor.measure(p.first.image, p.second)
    with pytest.raises(SensorInputError):
        sensor.measure(p.first, Frame(p.second.image, 0.5, 8, None))
    with pytest.raises(SensorInputError):
        Frame(np.zeros((0, 0), np.uint8), 0.0, 8, EncoderCounts(0, 0, 0))
    with pytest.raises(ValueError, match="valid: refined, paper"):
        MotionStereo(S.calibration(), "magic")


def test_height_map_and_ply(tmp_path):
    """The floor comes out at height ~0 and the boards at camera height minus their depth."""
    p, res = measured()
    cal = S.calibration()
    hm = workspace.height_map(res, cal, cell_m=0.05, statistic="median")
    floor = np.nanmedian(hm.height_m)
    assert abs(floor) < 0.02
    # the nearest board (1.267 m deep) stands 1.633 m above the floor
    assert np.nanmax(hm.height_m) == pytest.approx(S.FLOOR_Z_M - min(S.MARKER_Z_M), abs=0.03)
    assert workspace.height_map(res, cal, cell_m=0.1).height_m.shape[0] > 5
    path = tmp_path / "cloud.ply"
    n = workspace.export_ply(path, workspace.points_crane_m(res, cal, stride=4))
    head = path.read_bytes()[:200]
    assert head.startswith(b"ply\nformat binary_little_endian 1.0\n") and f"element vertex {n}".encode() in head
    assert not [f for f in os.listdir(tmp_path) if f != "cloud.ply"]


#: Column fit on drawn saturated boards (12 px squares, whites 1.2 to 1.8 times the clip): its
#: measured error is 0.0005 px rms, cornerSubPix's 0.013 to 0.021 px [px].
COLUMN_FIT_TOL_PX = 0.003
#: The staff read through carried edges: measured 0.001 px off [px].
STAFF_CARRIED_TOL_PX = 0.005
#: ... and through a bilinearly resampled second image: 0.047 px off at a 0.16 px shift [px].
STAFF_RESAMPLED_MIN_BIAS_PX = 0.03


@pytest.mark.parametrize("white_dn", [300.0, 450.0])
def test_column_fit_locates_saturated_boards(white_dn):
    """Boards whose white squares clip: the column fit's x is unbiased at every pixel phase, where
    the corners lock to the pixel grid (the rendered paper-lab boards clip at 1.2 to 2 times)."""
    from sensors.stereo import markers
    corner_err, fit_err = [], []
    for phase in np.linspace(0.0, 1.0, 10, endpoint=False):
        centre = (100.0 + phase, 80.3)
        img = S.draw_board(centre_px=centre, square_px=12.1625, white_dn=white_dn, noise_dn=1.0, seed=int(phase * 10))
        boards, _ = markers.detect_boards(img, (4, 3))
        fit = markers.fit_columns([(img, boards[0])], (4, 3), 255.0)[0]
        corner_err.append(boards[0].corners[:, 0].mean() - centre[0])
        fit_err.append(fit.centre_x_px - centre[0])
        assert fit.step_px == pytest.approx(12.1625, abs=0.01)
    rms_fit, rms_corners = np.sqrt(np.mean(np.square(fit_err))), np.sqrt(np.mean(np.square(corner_err)))
    assert rms_fit <= COLUMN_FIT_TOL_PX and rms_fit < 0.25 * rms_corners, (rms_fit, rms_corners)


def test_staff_edges_are_carried_not_resampled():
    """A saturated 3.7 px band pattern shifted by 0.16 px in rectification: resampling the image
    first biases the staff's disparity (what the rendered pairs showed: +0.4 % of B), carrying the
    edges does not."""
    import cv2

    from sensors.stereo import staff
    p, d, shift = 3.7356, 11.15, 0.16
    u = np.arange(640, dtype=float)

    def rows(offset):
        prof = 174.5 + 152.5 * S._box_square(u - offset, p, np.ones_like(u))   # black 22, white 327 DN
        return np.repeat(np.minimum(prof, 254.0)[None, :], 9, axis=0)

    first, second = rows(-300.0), rows(-300.0 - d)
    carried = staff.staff_from_edges(staff.staff_edges(first, p), tuple(e + shift for e in staff.staff_edges(second, p)),
                                     predicted_period_px=p, predicted_disparity_px=d)
    resampled_second = cv2.warpAffine(second.astype(np.float32), np.float32([[1, 0, shift], [0, 1, 0]]), (640, 9),
                                      flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    resampled = staff.measure_staff(first, resampled_second.astype(np.float64), predicted_period_px=p,
                                    predicted_disparity_px=d)
    assert abs(carried.disparity_px - (d - shift)) <= STAFF_CARRIED_TOL_PX
    assert resampled.disparity_px - (d - shift) >= STAFF_RESAMPLED_MIN_BIAS_PX


def test_references_at_two_depths_separate_baseline_and_offset():
    """One reference reads only B / g + eps / p; a second at another depth pins both (exact data)."""
    from sensors.stereo.baseline import ScaleReading, fuse
    B, eps = 0.029924, -0.15
    refs = [ScaleReading("staff", 0.01, 3.7356, B / 0.01 + eps / 3.7356, 1e-4),
            ScaleReading("marker 0", 0.027, 23.18, B / 0.027 + eps / 23.18, 1e-4)]
    kw = dict(encoder_baseline_m=0.02983, encoder_sigma_m=1.28e-4, sigma_eps_px=0.2, translation_cam_m=np.array([B, 0, 0]))
    both = fuse(references=refs, **kw)
    assert both.estimate.baseline_m == pytest.approx(B, rel=2e-4) and both.eps_px == pytest.approx(eps, abs=0.01)
    staff_only = fuse(references=refs[:1], **kw)
    assert abs(staff_only.estimate.baseline_m - B) > 10 * abs(both.estimate.baseline_m - B)
    # leave-one-out: a marker's own reading does not move the baseline it is ranged with
    moved = [refs[0], ScaleReading("marker 0", 0.027, 23.18, refs[1].ratio * 1.01, 1e-4)]
    assert fuse(references=moved, **kw).without("marker 0")[0] == pytest.approx(both.without("marker 0")[0], rel=1e-12)


def test_no_depth_below_the_floor():
    """A disparity that puts a point more than a pixel of disparity beyond the floor is a hole."""
    p, res = measured()
    fB = S.FX_PX * res.baseline.baseline_m
    limit = fB / (fB / S.FLOOR_Z_M - 1.0)   # the camera looks straight down: the floor is at one depth
    assert np.nanmax(res.depth_m) <= limit * (1 + 1e-6)
    assert np.nanmax(res.depth_m) > S.FLOOR_Z_M       # the floor itself stays


def test_height_map_refuses_a_grid_sized_by_wild_depths():
    """One pixel at 5 km (a near-zero disparity) must not size the grid in kilometres."""
    from types import SimpleNamespace

    from sensors.stereo import StereoCalibration
    from sensors.stereo.workspace import height_map
    cal = StereoCalibration(fx_px=1081.081, fy_px=1081.081, cx_px=320.0, cy_px=240.0)
    depth = np.full((480, 640), 2.9, np.float32)
    fake = SimpleNamespace(depth_m=depth, camera_centre_crane_m=(3.0, 5.9, 2.9))
    assert height_map(fake, cal, cell_m=0.05).height_m.size < 2000
    depth[0, 0] = 5000.0
    with pytest.raises(ValueError, match="more than 4000000 cells"):
        height_map(fake, cal, cell_m=0.05)


@pytest.mark.parametrize("cols, rows", [(4, 3), (3, 4), (6, 2)])
def test_lattice_ordering_is_row_by_row_for_every_set_in_a_batch(cols, rows):
    """Shuffled, rotated (up to +-20 deg), noisy lattices come back row by row, left to right, each
    with its median step; a set with one point moved off the lattice is refused (NaN), without
    disturbing the others in the batch."""
    from sensors.stereo import markers
    rng = np.random.default_rng(cols * 10 + rows)
    gx, gy = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    truth, sets, steps = [], [], []
    for k in range(8):
        step, ang = rng.uniform(8, 30), rng.uniform(-0.35, 0.35)
        R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        P = np.column_stack([gx.ravel(), gy.ravel()]) * step @ R.T + rng.uniform(50, 500, 2)
        truth.append(P)
        steps.append(step)
        sets.append((P + rng.normal(0, 0.05, P.shape))[rng.permutation(len(P))])
    sets[3] = sets[3].copy()
    sets[3][0] += 0.6 * steps[3]  # no longer a lattice
    ordered, spacing = markers._order_lattices(np.stack(sets), cols, rows)
    for k in range(8):
        if k == 3:
            assert np.isnan(spacing[k])
            continue
        np.testing.assert_allclose(ordered[k], truth[k], atol=0.3)
        assert spacing[k] == pytest.approx(steps[k], rel=0.02)


@pytest.mark.parametrize("dtype, bad_dn, bit_depth", [
    (np.int16, -1, 8),             # a negative DN: np.bincount raised ValueError before the fix
    (np.int64, 2 ** 40, 8),        # one huge DN: bincount tried to allocate 8 TiB
    (np.uint16, 4096, 12),         # a 12-bit camera's frame with a 13-bit value
])
def test_dn_outside_the_bit_depth_is_an_input_error(dtype, bad_dn, bit_depth):
    """``Frame`` accepts any integer array; a value outside [0, 2**bit_depth - 1] is no camera's DN.

    The sensor must say so (SensorInputError naming the value and the range), without allocating
    by the value: the check must not build a histogram as long as the largest DN."""
    p = pair()
    img = p.second.image.astype(dtype) * (1 << (bit_depth - 8))
    img[17, 23] = bad_dn
    sensor = MotionStereo(S.calibration(), compute_dense=False)
    first = Frame(p.first.image.astype(dtype) * (1 << (bit_depth - 8)), 0.0, bit_depth, p.first.counts)
    with pytest.raises(SensorInputError, match=rf"second frame.*{bad_dn}.*0\.\.{(1 << bit_depth) - 1}"):
        sensor.measure(first, Frame(img, 0.5, bit_depth, p.second.counts))


def test_frame_stats_histogram_is_bounded_by_the_bit_depth():
    """The 8-bit and 12-bit frames in range still give the same checks as before (no new NoMeasurement)."""
    p = pair()
    sensor = MotionStereo(S.calibration(), compute_dense=False)
    f1 = Frame(p.first.image.astype(np.uint16) * 16, 0.0, 12, p.first.counts)
    f2 = Frame(p.second.image.astype(np.uint16) * 16, 0.5, 12, p.second.counts)
    assert isinstance(sensor.measure(f1, f2), StereoResult)
