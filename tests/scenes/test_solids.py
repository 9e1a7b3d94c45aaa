"""Exact point and segment tests of the solid primitives, against dense sampling of the segment."""
from __future__ import annotations

import numpy as np
import pytest

from scenes.objects import cylinder_object, yaw_matrix
from scenes.solids import box_solid, cylinder_solid, hits_matrix

#: Samples along each segment for the brute-force reference (a 1/4000 step of the segment).
N_SAMPLES = 4000


def _brute(solid, a, b) -> np.ndarray:
    t = (np.arange(N_SAMPLES) + 0.5) / N_SAMPLES
    return np.array([solid.contains(a[i] + t[:, None] * (b[i] - a[i])).any() for i in range(len(a))])


@pytest.mark.parametrize("solid", [
    box_solid("b", [1.0, 2.0, 0.5], [0.8, 0.3, 1.0], yaw_matrix(30.0)),
    cylinder_solid("c", [0.5, 1.5, 0.4], [1.0, 1.0, 0.2], 1.2, 0.35),
    cylinder_solid("u", [1.0, 2.0, 0.0], [0.0, 0.0, 1.0], 0.9, 0.5),
])
def test_segment_hits_agree_with_dense_sampling(solid):
    rng = np.random.default_rng(3)
    a = rng.uniform([-0.5, 0.5, -0.5], [2.5, 3.5, 1.5], (300, 3))
    b = rng.uniform([-0.5, 0.5, -0.5], [2.5, 3.5, 1.5], (300, 3))
    got = hits_matrix([solid], a, b)[0]
    want = _brute(solid, a, b)
    # Sampling can only miss a grazing hit shorter than one step; it never invents one.
    assert not (want & ~got).any()
    assert (got & ~want).sum() <= 3
    assert got.sum() > 30


def test_axis_parallel_segments_beside_a_box_do_not_hit():
    """A segment parallel to a face, outside the slab, misses (the first version counted it)."""
    b = box_solid("g", [10.0, 20.0, 9.5], [19.3, 0.5, 1.0])
    a = np.array([[5.0, 10.0, 0.0], [5.0, 20.0, 0.0]])
    e = np.array([[3.33, 10.0, 11.2], [5.0, 20.0, 11.2]])
    assert hits_matrix([b], a, e)[0].tolist() == [False, True]


def test_contains_and_lying_cylinder_pose():
    o = cylinder_object("coil", (5.0, 6.0, 0.0), 0.8, 1.5, "x", 90.0, (0.2, 0.2, 0.2), "k")
    s = o.solids()[0]
    lo, hi = s.aabb_m()
    assert lo == pytest.approx([4.2, 5.25, 0.0]) and hi == pytest.approx([5.8, 6.75, 1.6])
    assert s.contains([[5.0, 6.0, 0.8]])[0] and not s.contains([[5.0, 6.0, 1.7]])[0]
