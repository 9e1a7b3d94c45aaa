"""Seeded goods: deterministic, inside the region, apart, and off the sight lines they must keep."""
from __future__ import annotations

import numpy as np

from scenes.objects import explicit_objects
from scenes.placement import _footprint, _sight_lines, place_goods
from scenes.scenario import load_preset
from scenes.solids import hits_matrix


def test_same_seed_same_goods_other_seed_other_goods():
    a, b = place_goods(load_preset("coil-store")), place_goods(load_preset("coil-store", overrides=["seed=0"]))
    c = place_goods(load_preset("coil-store", overrides=["seed=1"]))
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    assert all(np.array_equal(p.to_world, q.to_world) for o, r in zip(a.objects, b.objects)
               for p, q in zip(o.parts, r.parts))
    assert not all(np.array_equal(o.parts[0].to_world, r.parts[0].to_world) for o, r in zip(a.objects, c.objects))


def test_goods_stay_in_the_region_apart_and_off_the_sight_lines():
    scn = load_preset("coil-store")
    spec = scn.objects.procedural
    res = place_goods(scn)
    assert not res.missing
    x0, y0, x1, y1 = spec.region_m
    fps = [np.concatenate(_footprint(o)) for o in res.objects]
    listed = [np.concatenate(_footprint(o)) for o in explicit_objects(scn.objects)]
    assert len(listed) == 4  # the goods placed by hand in the camera's view
    for f in fps:
        for g in listed:
            assert max(g[0] - f[2], f[0] - g[2], g[1] - f[3], f[1] - g[3]) >= spec.clearance_m - 1e-9
    for i, f in enumerate(fps):
        assert f[0] >= x0 - 1e-9 and f[1] >= y0 - 1e-9 and f[2] <= x1 + 1e-9 and f[3] <= y1 + 1e-9
        for g in fps[i + 1:]:
            gap = max(g[0] - f[2], f[0] - g[2], g[1] - f[3], f[1] - g[3])
            assert gap >= spec.clearance_m - 1e-9
    a, b = _sight_lines(scn)
    solids = [s for o in res.objects for s in o.solids()]
    assert not hits_matrix(solids, a, b).any()
    counts = {k: sum(o.kind == k for o in res.objects) for k in ("container", "rack", "coil", "pallet")}
    assert counts == {"container": 2, "rack": 4, "coil": 24, "pallet": 16}


def test_two_hundred_goods_fit_the_whole_bay():
    scn = load_preset("coil-store", overrides=["objects.procedural.region_m=[0.5, 0.5, 19.5, 39.5]",
                                               "objects.procedural.coils.count=120",
                                               "objects.procedural.coils.diameter_m=[0.6, 1.0]",
                                               "objects.procedural.coils.width_m=[0.5, 1.0]",
                                               "objects.procedural.pallets.count=74",
                                               "objects.procedural.clearance_m=0.3"])
    assert len(place_goods(scn).objects) == 200
