"""Dust haze specification: the visibility convention, the medium dict and how it enters a scene."""
from __future__ import annotations

import math

import pytest

from scenes import haze as H

#: Published constants: ln(1/0.05) = 2.9957 (WMO meteorological optical range), ln(1/0.02) = 3.9120.
WMO_FACTOR = 2.995732273553991
KOSCHMIEDER_FACTOR = 3.912023005428146


def test_visibility_conventions_match_their_published_factors():
    """V = 3.0 / σt for the WMO 5 % threshold, 3.912 / σt for Koschmieder's 2 % (metrics.md)."""
    assert H.sigma_t_per_m(30.0) == pytest.approx(WMO_FACTOR / 30.0, rel=1e-12)
    assert H.sigma_t_per_m(30.0, convention="koschmieder-2%") == pytest.approx(KOSCHMIEDER_FACTOR / 30.0, rel=1e-12)
    assert H.DEFAULT_CONVENTION == "wmo-5%"


@pytest.mark.parametrize("convention", list(H.CONTRAST_THRESHOLDS))
def test_visibility_round_trip_and_definition(convention):
    """At d = V a black target's Koschmieder contrast is exactly the threshold ε."""
    s = H.sigma_t_per_m(42.0, convention=convention)
    assert H.visibility_m(s, convention=convention) == pytest.approx(42.0, rel=1e-12)
    assert -H.koschmieder_contrast(42.0, sigma_t_per_m=s) == pytest.approx(H.CONTRAST_THRESHOLDS[convention], rel=1e-12)


def test_spec_and_medium_dict():
    spec = H.HazeSpec(enabled=True, visibility_m=60.0, albedo=0.85, g=0.65, convention="koschmieder-2%")
    assert spec.sigma_t_per_m == pytest.approx(KOSCHMIEDER_FACTOR / 60.0)
    m = H.medium_dict(spec)
    assert m["type"] == "homogeneous" and m["sigma_t"] == pytest.approx(spec.sigma_t_per_m)
    assert m["albedo"] == 0.85 and m["phase"] == {"type": "hg", "g": 0.65}


def test_add_haze_puts_one_medium_on_every_sensor_and_switches_to_volpath():
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": 5, "hide_emitters": True},
             "stereo_camera": {"type": "perspective", "fov": 30.0},
             "sway_camera": {"type": "perspective", "fov": 50.0},
             "floor": {"type": "rectangle"}}
    out = H.add_haze(scene, H.HazeSpec(enabled=True, visibility_m=40.0))
    assert out["integrator"] == {"type": "volpath", "max_depth": H.DEFAULT_MAX_DEPTH, "hide_emitters": True}
    assert out[H.MEDIUM_ID]["sigma_t"] == pytest.approx(WMO_FACTOR / 40.0)
    for cam in ("stereo_camera", "sway_camera"):
        assert out[cam]["medium"] == {"type": "ref", "id": H.MEDIUM_ID}
        assert out[cam]["fov"] == scene[cam]["fov"]
    assert "medium" not in out["floor"]
    assert "medium" not in scene["stereo_camera"] and scene["integrator"]["type"] == "path"  # input untouched


def test_add_haze_disabled_changes_nothing():
    scene = {"type": "scene", "integrator": {"type": "path"}, "cam": {"type": "perspective"}}
    assert H.add_haze(scene, H.HazeSpec(enabled=False)) == scene


def test_add_haze_refuses_what_it_cannot_do():
    on = H.HazeSpec(enabled=True)
    with pytest.raises(ValueError, match="aov"):
        H.add_haze({"integrator": {"type": "aov"}, "cam": {"type": "perspective"}}, on)
    with pytest.raises(ValueError, match="no sensor"):
        H.add_haze({"integrator": {"type": "path"}}, on)
    with pytest.raises(ValueError, match="already has a medium"):
        H.add_haze({"cam": {"type": "perspective", "medium": {"type": "homogeneous"}}}, on)
    with pytest.raises(ValueError, match="max_depth"):
        H.add_haze({"cam": {"type": "perspective"}}, on, max_depth=0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(visibility_m=0.0), r"HazeSpec\.visibility_m must be > 0"),
    (dict(visibility_m=-5.0), r"HazeSpec\.visibility_m"),
    (dict(visibility_m=math.inf), r"HazeSpec\.visibility_m must be a finite number"),
    (dict(g=1.0), r"HazeSpec\.g must lie in the open interval \(-1, 1\)"),
    (dict(g=-1.0), r"HazeSpec\.g must lie in the open interval"),
    (dict(g=1.5), r"HazeSpec\.g"),
    (dict(albedo=1.1), r"HazeSpec\.albedo"),
    (dict(convention="3%"), r"HazeSpec\.convention must be one of wmo-5%, koschmieder-2%"),
])
def test_bad_values_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        H.HazeSpec(**kwargs)


def test_bad_arguments_of_the_converters():
    with pytest.raises(ValueError, match="visibility_m must be a finite number > 0"):
        H.sigma_t_per_m(0.0)
    with pytest.raises(ValueError, match="sigma_t_per_m"):
        H.visibility_m(-1.0)
    with pytest.raises(ValueError, match="unknown visibility convention '1%'; choose one of wmo-5%, koschmieder-2%"):
        H.sigma_t_per_m(10.0, convention="1%")
