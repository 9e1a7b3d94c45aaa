"""The dense matcher's "accurate" profile: its input checks, its fills, and the real-pair bounds against plain SGBM.

The dev set is ``<repo>/../shared/data/stereo-dev`` (Middlebury 2005/2006 and ETH3D; see
``harness.benchmarks.stereo_real`` for the conditions, the reference SGBM and the levels); the tests
that need it are skipped, saying where it was looked for, when it is absent.
"""
from __future__ import annotations

import numpy as np
import pytest

from sensors.common import SensorInputError
from sensors.stereo.dense import PROFILES, DenseMatcherSpec, match

#: The real-pair bounds, per pair and condition, against plain SGBM.
TOTBAD2_RATIO_MAX = 0.7


def _textured_pair(shift_px: int, h: int = 60, w: int = 160, seed: int = 4):
    """A random-texture left image and the right image that sees it ``shift_px`` further left
    (every pixel's disparity is ``shift_px``); smoothed so that SGBM's sub-pixel step has a slope."""
    import cv2
    rng = np.random.default_rng(seed)
    scene = cv2.GaussianBlur(rng.integers(0, 256, (h, w + shift_px)).astype(np.float32), (0, 0), 1.0)
    scene = cv2.normalize(scene, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return np.ascontiguousarray(scene[:, :w]), np.ascontiguousarray(scene[:, shift_px:])  # left[u] = right[u - d]


@pytest.mark.parametrize("profile", PROFILES)
def test_bad_input_gets_an_error_naming_the_value(profile):
    a = np.zeros((40, 120), np.uint8)
    spec = DenseMatcherSpec(num_disparities=16, profile=profile)
    with pytest.raises(SensorInputError, match=r"\(40, 120\) and \(40, 100\)"):
        match(a, a[:, :100], spec)
    with pytest.raises(SensorInputError, match="float32"):
        match(a.astype(np.float32), a.astype(np.float32), spec)
    rgb = np.zeros((40, 120, 3), np.uint8)
    with pytest.raises(SensorInputError, match=r"\(40, 120, 3\)"):
        match(rgb, rgb, spec)
    with pytest.raises(SensorInputError, match=r"0\.\.128 px .*120 px wide"):
        match(a, a, DenseMatcherSpec(num_disparities=128, profile=profile))
    assert issubclass(SensorInputError, ValueError)


@pytest.mark.parametrize("profile", PROFILES)
def test_a_constant_image_gives_all_holes(profile):
    left, _ = _textured_pair(8)
    flat = np.full_like(left, 97)
    spec = DenseMatcherSpec(num_disparities=16, profile=profile)
    for a, b in ((flat, flat), (left, flat), (flat, left)):
        d = match(a, b, spec)
        assert d.shape == a.shape and d.dtype == np.float32
        assert np.isnan(d).all()


def test_accurate_leaves_the_strip_without_correspondence_unknown():
    """Pixels ``u < d`` match left of the right image: no value may be reported there."""
    shift = 12
    left, right = _textured_pair(shift)
    d = match(left, right, DenseMatcherSpec(num_disparities=32, profile="accurate"))
    assert np.isnan(d[:, :shift]).all()
    inner = d[:, shift + 2:]
    assert np.mean(np.abs(inner - shift) <= 0.5) > 0.95  # the rest is matched, the strip as well
    assert np.isfinite(d[:, shift:32]).mean() > 0.9  # beyond u < d: the coarse, padded match reaches it


def test_hidden_pixels_take_the_farther_surface_only_across_the_occluded_band():
    """A row: background 10 px, a hole, foreground 16 px. The band the right view cannot see is
    ``16 - 10 = 6`` px wide left of the foreground; only holes in it are filled (with 10)."""
    from sensors.stereo.holes import HoleRuns
    rows = np.full((3, 60), np.nan, np.float32)
    rows[:, 20:30] = 10.0  # background, ends at u = 29
    rows[:, 40:50] = 16.0  # foreground from u = 40: the hole is u = 30..39, 10 px wide
    rows[1, 40:50] = 10.5  # second row: no nearer surface, nothing is hidden
    rows[2, 36:40] = 16.0  # third row: the foreground reaches u = 36, the band moves with it
    flat = rows.ravel()
    hole = np.flatnonzero(np.isnan(flat))
    hidden, farther = HoleRuns(hole, 60, flat).hidden(1.0)
    # u - 10 >= 40 - 16 - 1  <=>  u >= 33: the 6 px band and the 1 px tolerance; the left border
    # strip (u < 20, no valid pixel on its left) and the right end (u >= 50) are never hidden
    assert hole[hidden].tolist() == list(range(33, 40)) + [120 + u for u in range(30, 36)]
    np.testing.assert_array_equal(farther, 10.0)


def test_border_holes_whose_right_surface_would_match_outside_get_no_value():
    """A row whose first valid pixel (u = 15) has disparity 12: continued leftwards, that surface
    matches left of the right image for u < 12; those holes are 'outside', u = 12..14 are not."""
    from sensors.stereo.holes import HoleRuns
    rows = np.full((2, 40), np.nan, np.float32)
    rows[0, 15:] = 12.0
    rows[1, 5:] = 3.0  # a far surface: only u < 3 of its strip is outside
    flat = rows.ravel()
    hole = np.flatnonzero(np.isnan(flat))
    assert hole[HoleRuns(hole, 40, flat).outside()].tolist() == list(range(12)) + [40, 41, 42]


# --------------------------------------------------------------------------- the dev set
def _dev_pairs() -> list[str]:
    import json
    from harness.benchmarks.stereo_real import DEV_SET
    try:
        return [p["name"] for p in json.loads((DEV_SET / "MANIFEST.json").read_text())["pairs"]]
    except FileNotFoundError:
        return []


DEV_PAIRS = _dev_pairs()
CONDITIONS = ("clean", "noise", "gain")
BOUNDS = ("totbad2", "bad2_common", "a50")

#: Real-pair bounds the "accurate" profile does not meet, with what `craneval bench stereo-real`
#: measured (ours vs plain SGBM). Strict: a bound that starts to hold fails here until it is removed.
KNOWN_GAPS = {
    ("clean", "mb2005_laundry_third", "totbad2"): "0.796 x SGBM's (25.2 vs 31.6 %)",
    ("noise", "mb2005_art_third", "totbad2"): "0.730 x SGBM's (31.1 vs 42.6 %)",
    ("noise", "mb2005_art_third", "a50"): "0.366 vs 0.333 px",
    ("noise", "mb2005_laundry_third", "totbad2"): "0.734 x SGBM's (28.9 vs 39.3 %)",
    ("noise", "mb2006_wood2_half", "a50"): "0.500 vs 0.438 px",
    ("gain", "mb2005_laundry_third", "totbad2"): "0.737 x SGBM's (26.6 vs 36.0 %)",
}


@pytest.fixture(scope="module")
def dev_rows():
    from harness.benchmarks import stereo_real as B
    from harness.errors import UsageError
    try:
        pairs = B.load_pairs()
    except UsageError as exc:
        pytest.skip(str(exc))
    rows = B.evaluate(pairs, profiles=("accurate",), repeats=1)
    return {(r.condition, r.pair): r for r in rows if r.matcher == "accurate"}


def _cases():
    for condition in CONDITIONS:
        for pair in DEV_PAIRS or ["(dev set absent)"]:
            for bound in BOUNDS:
                gap = KNOWN_GAPS.get((condition, pair, bound))
                marks = [pytest.mark.xfail(strict=True, reason=f"known gap: {gap}")] if gap else []
                yield pytest.param(condition, pair, bound, marks=marks, id=f"{condition}-{pair}-{bound}")


@pytest.mark.slow
@pytest.mark.parametrize("condition, pair, bound", list(_cases()))
def test_accurate_meets_the_real_pair_bounds_on_the_dev_set(dev_rows, condition, pair, bound):
    """Per pair and condition against plain SGBM: total bad-2 <= 0.7 x, bad-2 over the pixels both
    estimate <= SGBM's there, A50 <= SGBM's (``harness.benchmarks.stereo_real``)."""
    r = dev_rows[(condition, pair)]
    if bound == "totbad2":
        assert r.totbad2_ratio <= TOTBAD2_RATIO_MAX, f"total bad-2 {r.totbad2_pct:.2f} % = {r.totbad2_ratio:.3f} x SGBM's"
    elif bound == "bad2_common":
        assert r.bad2_common_pct <= r.sgbm_bad2_common_pct, (r.bad2_common_pct, r.sgbm_bad2_common_pct)
    else:
        assert r.a50_px <= r.sgbm_a50_px, (r.a50_px, r.sgbm_a50_px)


@pytest.mark.slow
def test_craneval_bench_stereo_real_prints_the_table_and_json(monkeypatch, capsys):
    """``craneval bench stereo-real [--json]`` (two pairs here, to keep it short)."""
    import json
    from harness.benchmarks import stereo_real as B
    from harness.cli import main
    from harness.errors import UsageError
    try:
        pairs = B.load_pairs()[:2]
    except UsageError as exc:
        pytest.skip(str(exc))
    monkeypatch.setattr(B, "load_pairs", lambda: pairs)
    assert main(["bench", "stereo-real", "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    assert "stereo_real.accurate.noise.cpu" in text and "totbad2%" in text
    assert text.count(pairs[0].name) == 3 * (1 + len(B.PROFILES))  # SGBM and each profile, 3 conditions
    assert main(["bench", "stereo-real", "--repeats", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)["reports"]["stereo-real"]
    assert len(data["rows"]) == 2 * 3 * (1 + len(B.PROFILES))
    assert set(data["time"]) == set(B.PROFILES)
    row = next(r for r in data["rows"] if r["matcher"] == "accurate")
    assert set(row["verdicts"]) == {"totbad2", "bad2_common", "a50"}


@pytest.mark.parametrize("bound", [
    pytest.param("bad2", marks=pytest.mark.xfail(strict=True, reason="known gap: bad-2 7.96 % > 4 % (plain SGBM's "
                                                                     "own 5.4 % are kept as they are)")),
    "totbad2", "a50", "density"])
def test_accurate_on_motorcycle(bound):
    """Motorcycle keeps its bounds (bad-2 <= 4 %, total bad-2 <= 12 %, A50 <= 0.15 px,
    density >= 90 %; scikit-image's quarter-size pair, 64 levels)."""
    import cv2
    from harness.metrics.disparity import eth3d, middlebury
    data = pytest.importorskip("skimage.data")
    left, right, truth = data.stereo_motorcycle()
    left, right = (cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in (left, right))
    cv2.setNumThreads(1)
    d = match(left, right, DenseMatcherSpec(num_disparities=64, profile="accurate"))
    mb, e = middlebury(truth, d), eth3d(truth, d)
    if bound == "bad2":
        assert e.bad_pct[2.0] <= 4.0
    elif bound == "totbad2":
        assert mb.totbad_pct[2.0] <= 12.0
    elif bound == "a50":
        assert mb.quantiles_px[50] <= 0.15
    else:
        assert e.coverage_pct >= 90.0
