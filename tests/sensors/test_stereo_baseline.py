"""Refined motion stereo when the encoder counts contradict the images.

The drawn paper-lab pair (``stereo_synth``) has exact truth: six boards of known square and the
levelling staff give the baseline independently of the counts. Wrong counts are the scenario's own
faults (``encoders.slip_fraction = 0.1`` loses a tenth of the travel) and gross ones (x2, x10,
+1e9 counts); a stationary axis whose count flickers is the bridge standing still while the trolley
moves. Expected values come from the drawn geometry; ``MAX_Z`` and ``MAX_ERR_PCT`` are the bounds
of ``test_stereo.py``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from sensors.common import EncoderCounts, Frame, NoMeasurement
from sensors.stereo import MotionStereo, StereoResult

import stereo_synth as S

#: A z-score beyond this on a drawn pair means the stated sigma is dishonest (as in test_stereo.py).
MAX_Z = 3.5
#: Each marker's range error on the drawn pair without rotation [%] (the refined-mode bound, as in
#: test_stereo.py).
MAX_ERR_PCT = 0.5
#: Rotation about the baseline and the optical axis on a pair drawn without rotation [rad]
#: (test_stereo.py's ROT_TOL_XZ_RAD: 0.05 mrad).
ROT_TOL_XZ_RAD = 5e-5


@lru_cache(maxsize=None)
def _pair():
    return S.draw_pair()


def _measure(first_counts: EncoderCounts, second_counts: EncoderCounts, **kw):
    p = _pair()
    f1 = Frame(p.first.image, 0.0, 8, first_counts)
    f2 = Frame(p.second.image, 0.5, 8, second_counts)
    return p, MotionStereo(S.calibration(), compute_dense=False).measure(f1, f2)


def _z_and_err(p, res):
    truth = p.scene.marker_ranges_m
    z = np.array([(m.range_m - truth[m.index]) / m.sigma_m for m in res.markers])
    err = np.array([(m.range_m - truth[m.index]) / truth[m.index] * 100 for m in res.markers])
    return z, err


def _wrong_second_count(kind: str) -> int:
    c1, c2 = _pair().first.counts.trolley, _pair().second.counts.trolley
    dt = c2 - c1
    return {"slip_0.1": c1 + int(round(0.9 * dt)), "x2": c1 + 2 * dt, "x10": c1 + 10 * dt, "+1e9": c2 + 10 ** 9}[kind]


@pytest.mark.parametrize("kind", ["slip_0.1", "x2", "x10", "+1e9"])
def test_counts_that_contradict_the_images_fall_back_to_the_images(kind):
    """Today (before the fix) every image reference that disagrees with the counts was dropped and the
    markers ranged from the counts alone (z = 14 to 320 on this pair). The six boards agree with each
    other, so the baseline comes from them, says that the encoders were rejected, and every marker's
    truth lies inside its stated sigma's bound."""
    p = _pair()
    c1 = p.first.counts
    p, res = _measure(c1, EncoderCounts(_wrong_second_count(kind), 0, 0))
    assert isinstance(res, StereoResult), res
    b = res.baseline
    assert b.source == "images"
    assert b.encoders_rejected is not None and b.encoders_rejected.reason == "baseline_inconsistent"
    assert b.encoders_rejected.detail
    assert sum(r.startswith("marker") for r in b.references) >= 2
    assert len(res.markers) == 6
    z, err = _z_and_err(p, res)
    assert np.max(np.abs(z)) <= MAX_Z, z
    assert np.max(np.abs(err)) <= MAX_ERR_PCT, err
    assert abs(b.baseline_m - p.baseline_m) <= MAX_Z * b.sigma_m


def test_counts_contradicted_by_a_single_reference_give_no_measurement():
    """With one board and no staff nothing tells a slipped encoder from a misread board: no baseline."""
    scene = S.paper_lab_scene(staff=False, drop=(0, 1, 2, 3, 4))
    p = S.draw_pair(scene=scene)
    c1, c2 = p.first.counts, p.second.counts
    slipped = EncoderCounts(c1.trolley + int(round(0.9 * (c2.trolley - c1.trolley))), 0, 0)
    res = MotionStereo(S.calibration(), compute_dense=False).measure(p.first, Frame(p.second.image, 0.5, 8, slipped))
    assert isinstance(res, NoMeasurement) and res.reason == "baseline_inconsistent" and "marker 0" in res.detail


def test_right_counts_are_not_rejected():
    p, res = _measure(_pair().first.counts, _pair().second.counts)
    assert res.baseline.encoders_rejected is None and res.baseline.source in ("fused", "images")


@pytest.mark.parametrize("jitter_counts", [1, -3, 5])
def test_a_stationary_axis_count_change_is_jitter_not_motion(jitter_counts):
    """The bridge stands still (truth: a pure trolley move) but its count flickers. Before the fix the
    flicker was taken as motion: the baseline tilted (3 counts: 4.5 deg), the rotation fit invented
    up to 1.9 mrad, the staff was rejected and markers fell to z = 3.9. The crane drives one axis per
    pair, so the direction is the trolley's; the flicker widens the encoders' sigma instead."""
    p = _pair()
    c1, c2 = p.first.counts, p.second.counts
    p, res = _measure(EncoderCounts(c1.trolley, 100, 0), EncoderCounts(c2.trolley, 100 + jitter_counts, 0))
    assert isinstance(res, StereoResult), res
    t = np.asarray(res.baseline.translation_cam_m)
    assert t[1] == 0.0 and t[2] == 0.0 and t[0] > 0
    assert "staff" in res.baseline.references
    w = np.asarray(res.rotation_rad)
    assert abs(w[0]) <= ROT_TOL_XZ_RAD and abs(w[2]) <= ROT_TOL_XZ_RAD, w
    z, err = _z_and_err(p, res)
    assert np.max(np.abs(z)) <= MAX_Z, z
    res_m = S.calibration().trolley_m_per_count
    assert res.baseline.encoder_sigma_m == pytest.approx(res_m * np.sqrt(1 / 6 + jitter_counts ** 2))


def test_two_axes_moving_is_inconsistent():
    """A bridge change far beyond count flicker while the trolley moves: not one axis per pair."""
    p = _pair()
    c1, c2 = p.first.counts, p.second.counts
    _, res = _measure(EncoderCounts(c1.trolley, 100, 0), EncoderCounts(c2.trolley, 140, 0))
    assert isinstance(res, NoMeasurement) and res.reason == "baseline_inconsistent"
    assert "40" in res.detail and "bridge" in res.detail


def test_a_pure_bridge_move_keeps_its_quantisation_sigma():
    """A move along one axis with the other's count unchanged is what it always was."""
    from sensors.stereo.baseline import encoder_translation
    cal = S.calibration()
    t, sigma = encoder_translation(cal, EncoderCounts(10, 0, 0), EncoderCounts(10, 40, 0))
    assert t.tolist() == [0.0, 40 * cal.bridge_m_per_count, 0.0]
    assert sigma == pytest.approx(cal.bridge_m_per_count / np.sqrt(6))
