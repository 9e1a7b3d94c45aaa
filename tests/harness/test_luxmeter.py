"""The virtual lux meter against photometric laws, and the target-illuminance mode.

Every expected value comes from a closed-form law of photometry (inverse square and cosine law,
Mitsuba's spot falloff, the configuration factor of a rectangle, a uniform sky), not from an
earlier render.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.errors import ScenarioError
from harness.render import adapter as render
from harness.render import luxmeter as M
from scenes import lighting as L
from scenes.haze import HazeSpec, add_haze

#: Required: a lux meter reading within 2 % of the target or the law.
LUX_TOL = 0.02
#: The patch lies 1 mm above P (luxmeter.LIFT_M), which moves a reading at 2 m by 0.1 %; delta
#: lights are otherwise noise-free, so ratios of such readings hold far better than LUX_TOL.
RATIO_TOL = 0.003
#: Monte Carlo readings (area lamps, daylight, interreflections) must be this precise to test anything.
MAX_REL_STDERR = 0.005
#: Readings of noisy scenes use this many samples per meter pixel (16 pixels): about 0.1 s each.
NOISY_SPP = 8192


def open_scene(spec: L.LightingSpec, *, max_depth: int = 3) -> dict:
    """Lamps in empty space: nothing interreflects, so the meter sees only direct light."""
    return {"type": "scene", "integrator": {"type": "path", "max_depth": max_depth}, **L.emitters(spec)}


def _rect(centre, normal, half_u, half_v, reflectance) -> dict:
    n = np.asarray(normal, float)
    m = M._frame(np.asarray(centre, float), n / np.linalg.norm(n)) @ np.diag([half_u, half_v, 1.0, 1.0])
    return {"type": "rectangle", "to_world": m, "bsdf": {"type": "diffuse", "reflectance": reflectance}}


def box_room(*, skylight: bool = False) -> dict:
    """A 6 m x 4 m x 4 m room (grey walls 0.5, floor 0.3, ceiling 0.7); optionally a 1 m wide
    skylight slot across the ceiling at x = 0."""
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 6},
         "floor": _rect((0, 0, 0), (0, 0, 1), 3, 2, 0.3),
         "wall_xn": _rect((-3, 0, 2), (1, 0, 0), 2, 2, 0.5), "wall_xp": _rect((3, 0, 2), (-1, 0, 0), 2, 2, 0.5),
         "wall_yn": _rect((0, -2, 2), (0, 1, 0), 2, 3, 0.5), "wall_yp": _rect((0, 2, 2), (0, -1, 0), 2, 3, 0.5)}
    if skylight:
        d["ceiling_a"] = _rect((-1.75, 0, 4), (0, 0, -1), 1.25, 2, 0.7)
        d["ceiling_b"] = _rect((1.75, 0, 4), (0, 0, -1), 1.25, 2, 0.7)
    else:
        d["ceiling"] = _rect((0, 0, 4), (0, 0, -1), 3, 2, 0.7)
    return d


def rectangle_illuminance_lux(luminance_cd_m2: float, width_m: float, length_m: float, height_m: float) -> float:
    """E below the centre of a parallel Lambertian rectangle: π L times four corner configuration
    factors, F = 1/(2π) [A/√(1+A²) atan(B/√(1+A²)) + B/√(1+B²) atan(A/√(1+B²))], A, B = half sides / h
    (Howell, *A catalog of radiation heat transfer configuration factors*, B-3)."""
    a, b = width_m / 2 / height_m, length_m / 2 / height_m
    f = (a / math.sqrt(1 + a * a) * math.atan(b / math.sqrt(1 + a * a))
         + b / math.sqrt(1 + b * b) * math.atan(a / math.sqrt(1 + b * b))) / (2 * math.pi)
    return math.pi * luminance_cd_m2 * 4 * f


# ----------------------------------------------------------------------------------------------
# The meter against the laws
# ----------------------------------------------------------------------------------------------

def test_point_lamp_obeys_the_cosine_law():
    """E = I cos θ / r² for a lamp 2.5 m up and 1.2 m aside; I = Φ / 4π."""
    lamp = L.Luminaire(flux_lm=15000.0, position_m=(1.2, -0.4, 2.5))
    r = M.read_illuminance(open_scene(L.LightingSpec(lamps=(lamp,))), point_m=(0.0, 0.0, 0.0), spp=4)
    d = np.asarray(lamp.position_m)
    expected = 15000.0 / (4 * math.pi) * (d[2] / np.linalg.norm(d)) / float(d @ d)
    assert r.illuminance_lux == pytest.approx(expected, rel=LUX_TOL)


def test_inverse_square_for_a_point_lamp():
    """Doubling the distance quarters the illuminance: E(2 m) / E(4 m) = 4."""
    e = [M.read_illuminance(open_scene(L.LightingSpec(lamps=(L.Luminaire(flux_lm=10000.0, position_m=(0, 0, h)),))),
                            point_m=(0, 0, 0), spp=4).illuminance_lux for h in (2.0, 4.0)]
    assert e[0] / e[1] == pytest.approx(4.0, rel=RATIO_TOL)


def test_spot_lamp_on_axis_and_in_its_falloff():
    """On the axis E = I0 / h²; at 32° off axis (between beam 25° and cutoff 40°)
    E = I0 f(32°) cos 32° / r², with Mitsuba's linear falloff and I0 = Φ / Ω_eff."""
    lamp = L.Luminaire(kind="spot", flux_lm=12000.0, position_m=(0.0, 0.0, 3.0), cutoff_deg=40.0, beam_deg=25.0)
    scene = open_scene(L.LightingSpec(lamps=(lamp,)))
    i0 = 12000.0 / L.spot_effective_solid_angle_sr(40.0, 25.0)
    on_axis = M.read_illuminance(scene, point_m=(0, 0, 0), spp=4).illuminance_lux
    assert on_axis == pytest.approx(i0 / 9.0, rel=LUX_TOL)
    theta = math.radians(32.0)
    p = (3.0 * math.tan(theta), 0.0, 0.0)
    off_axis = M.read_illuminance(scene, point_m=p, spp=4).illuminance_lux
    expected = i0 * L.spot_falloff(32.0, 40.0, 25.0) * math.cos(theta) ** 3 / 9.0
    assert off_axis == pytest.approx(expected, rel=LUX_TOL)


def test_spot_flux_lands_on_the_floor():
    """All of a spot's flux (cutoff 30° at 2 m: a 1.15 m disc) falls on a 3 m x 3 m floor:
    ∑ E dA over an orthographic view of the floor (E = π Y / ρ per pixel) must equal Φ."""
    lamp = L.Luminaire(kind="spot", flux_lm=6000.0, position_m=(0.0, 0.0, 2.0), cutoff_deg=30.0, beam_deg=20.0)
    half = 1.5
    scene = open_scene(L.LightingSpec(lamps=(lamp,)), max_depth=2)
    scene["floor"] = _rect((0, 0, 0), (0, 0, 1), half, half, 1.0)
    scene["camera"] = {"type": "orthographic", "to_world": M._frame(np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
                       @ np.diag([half, half, 1, 1]),
                       "film": {"type": "hdrfilm", "width": 64, "height": 64, "rfilter": {"type": "box"}}}
    img = render.render(render.load_scene(scene), spp=16, seed=3)
    e = M.illuminance_from_luminance(img[..., :3] @ np.asarray(L.LUMINANCE_WEIGHTS), reflectance=1.0)
    flux = float(e.mean()) * (2 * half) ** 2
    assert flux == pytest.approx(6000.0, rel=LUX_TOL)


def test_area_lamp_matches_the_rectangle_configuration_factor():
    """A 1.2 m x 0.6 m panel 1.5 m above P: E = π L F with L = Φ / (π A) (Howell B-3)."""
    lamp = L.Luminaire(kind="area", flux_lm=9000.0, position_m=(0.0, 0.0, 1.5), width_m=1.2, length_m=0.6)
    r = M.read_illuminance(open_scene(L.LightingSpec(lamps=(lamp,))), point_m=(0, 0, 0), spp=NOISY_SPP)
    expected = rectangle_illuminance_lux(L.panel_luminance_cd_m2(lamp), 1.2, 0.6, 1.5 - M.LIFT_M)
    assert r.stderr_lux / r.illuminance_lux < MAX_REL_STDERR
    assert r.illuminance_lux == pytest.approx(expected, rel=LUX_TOL)


def test_sun_and_sky_on_an_open_plane():
    """Sun at 35° elevation: E_sun sin 35°; a uniform sky of luminance E_sky / π adds E_sky."""
    day = L.DaylightSpec(enabled=True, sun_elevation_deg=35.0, sun_azimuth_deg=20.0,
                         sun_illuminance_lux=60000.0, sky_illuminance_lux=15000.0)
    r = M.read_illuminance(open_scene(L.LightingSpec(lamps=(), daylight=day)), point_m=(0, 0, 0), spp=NOISY_SPP)
    assert r.illuminance_lux == pytest.approx(60000.0 * math.sin(math.radians(35.0)) + 15000.0, rel=LUX_TOL)


def test_doubling_a_lamps_flux_doubles_its_contribution():
    """In a room with interreflections, lamp B's contribution E(A+B) - E(A) doubles when Φ_B does.
    Same seed for all three readings: common random numbers cancel the Monte Carlo noise, so what
    is left is the lamp model's linearity."""
    a = L.Luminaire(name="a", flux_lm=10000.0, position_m=(-1.5, 0.5, 3.5))

    def reading(flux_b: float) -> float:
        lamps = (a, L.Luminaire(name="b", kind="spot", flux_lm=flux_b, position_m=(1.0, 0.0, 3.5)))
        return M.read_illuminance({**box_room(), **L.emitters(L.LightingSpec(lamps=lamps))},
                                  point_m=(0.5, 0.0, 0.8), spp=1024, seed=5).illuminance_lux

    e_a, e_ab, e_a2b = reading(0.0), reading(5000.0), reading(10000.0)
    assert e_ab - e_a > 0.2 * e_a  # lamp b matters at P
    assert (e_a2b - e_a) / (e_ab - e_a) == pytest.approx(2.0, rel=RATIO_TOL)


def test_meter_in_absorbing_haze_sees_beer_lambert():
    """Pure absorber (albedo 0), lamp 3 m above P: E = I / h² exp(-σt h), σt = ln 20 / V."""
    haze = HazeSpec(enabled=True, visibility_m=20.0, albedo=0.0)
    spec = L.LightingSpec(lamps=(L.Luminaire(intensity_cd=1000.0, position_m=(0, 0, 3.0)),))
    scene = add_haze({**open_scene(spec), "camera": {"type": "perspective"}}, haze)
    r = M.read_illuminance(scene, point_m=(0, 0, 0), spp=NOISY_SPP)
    h = 3.0 - M.LIFT_M
    expected = 1000.0 / h**2 * math.exp(-haze.sigma_t_per_m * (h + M.CAMERA_GAP_M))
    assert r.illuminance_lux == pytest.approx(expected, rel=LUX_TOL)


# ----------------------------------------------------------------------------------------------
# Target illuminance mode
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("lamp", [
    L.Luminaire(name="p", kind="point", position_m=(-1.0, 0.5, 3.6)),
    L.Luminaire(name="s", kind="spot", position_m=(1.0, -0.5, 3.6), cutoff_deg=50.0, beam_deg=35.0),
    L.Luminaire(name="a", kind="area", position_m=(0.0, 0.0, 3.95), width_m=1.2, length_m=0.6),
], ids=["point", "spot", "area"])
def test_target_mode_meets_the_target_for_each_lamp_kind(lamp):
    """Scale the lamp so the meter at P reads 300 lx; an independent reading (other seed) must agree."""
    spec = L.LightingSpec(lamps=(lamp,), target_illuminance_lux=300.0, target_point_m=(0.4, 0.3, 0.8))
    scene, sol = M.apply_target_illuminance(box_room(), spec, spp=NOISY_SPP, seed=1)
    assert sol.fixed_lux == 0.0 and sol.lamp_scale > 0.0
    check = M.read_illuminance(scene, point_m=spec.target_point_m, spp=NOISY_SPP, seed=99)
    assert check.stderr_lux / check.illuminance_lux < MAX_REL_STDERR
    assert check.illuminance_lux == pytest.approx(300.0, rel=LUX_TOL)


def test_target_mode_with_mixed_lamps_a_dead_one_and_daylight():
    """Daylight through a skylight is fixed; the lamps (one dead, one dimmed) make up the rest of 500 lx
    and keep their ratios."""
    lamps = (L.Luminaire(name="p", position_m=(-1.5, 0.5, 3.6)),
             L.Luminaire(name="s", kind="spot", position_m=(1.5, -0.5, 3.6), dimming=0.5),
             L.Luminaire(name="a", kind="area", position_m=(-1.0, -1.0, 3.95)),
             L.Luminaire(name="dead", position_m=(1.0, 1.0, 3.6), failed=True))
    day = L.DaylightSpec(enabled=True, sun_illuminance_lux=0.0, sky_illuminance_lux=3000.0)
    spec = L.LightingSpec(lamps=lamps, target_illuminance_lux=500.0, target_point_m=(0.5, 0.3, 0.8), daylight=day)
    scene, sol = M.apply_target_illuminance(box_room(skylight=True), spec, spp=NOISY_SPP, seed=1)
    assert 0.0 < sol.fixed_lux < 500.0
    check = M.read_illuminance(scene, point_m=spec.target_point_m, spp=NOISY_SPP, seed=99)
    assert check.illuminance_lux == pytest.approx(500.0, rel=LUX_TOL)
    y = {k: L.luminance(v["intensity"]["value"]) for k, v in scene.items() if k in ("lamp_p", "lamp_s", "lamp_dead")}
    assert y["lamp_s"] / y["lamp_p"] == pytest.approx(
        0.5 * L.peak_intensity_cd(lamps[1]) / L.peak_intensity_cd(lamps[0]), rel=1e-9)
    assert y["lamp_dead"] == 0.0


def test_target_mode_solves_the_linear_equation_with_other_emitters():
    """A 1000 cd lamp 2 m above P gives 250 lx, another emitter in the scene (not a lamp of the spec)
    100 lx; for 300 lx the lamps need k = (300 - 100) / 250 = 0.8. (With two delta lights the path
    tracer picks one per sample, so the readings are no longer noise-free.)"""
    spec = L.LightingSpec(lamps=(L.Luminaire(intensity_cd=1000.0, position_m=(0, 0, 2.0)),),
                          target_illuminance_lux=300.0)
    scene = {**open_scene(spec), "sign": {"type": "point", "position": [0, 0, 2.0], "intensity": 400.0}}
    sol = M.solve_lamp_scale(scene, spec, spp=NOISY_SPP)
    assert sol.fixed_lux == pytest.approx(100.0, rel=LUX_TOL)
    assert sol.lamp_scale == pytest.approx(0.8, rel=LUX_TOL)


def test_target_mode_errors_are_clear():
    """Daylight above the target, or no working lamp, cannot be scaled into the target."""
    day = L.DaylightSpec(enabled=True, sun_illuminance_lux=0.0, sky_illuminance_lux=10000.0)
    too_bright = L.LightingSpec(target_illuminance_lux=100.0, daylight=day)
    with pytest.raises(ScenarioError, match="daylight and other emitters alone give"):
        M.solve_lamp_scale(open_scene(too_bright), too_bright, spp=64)
    dead = L.LightingSpec(lamps=(L.Luminaire(failed=True),), target_illuminance_lux=100.0)
    with pytest.raises(ScenarioError, match="no lamp lights the target point"):
        M.solve_lamp_scale(open_scene(dead), dead, spp=4)
    assert M.apply_target_illuminance(open_scene(dead), L.LightingSpec())[1] is None


def test_meter_scene_replaces_the_sensors_and_keeps_their_medium():
    haze = HazeSpec(enabled=True)
    scene = add_haze({"type": "scene", "cam_a": {"type": "perspective"}, "cam_b": {"type": "thinlens"}}, haze)
    d = M.meter_scene(scene, point_m=(1.0, 2.0, 0.5))
    assert "cam_a" not in d and "cam_b" not in d
    assert d[M.METER_SENSOR_KEY]["medium"] == scene["cam_a"]["medium"]
    with pytest.raises(ValueError, match="point_m"):
        M.meter_scene(scene, point_m=(1.0, 2.0))
    with pytest.raises(ValueError, match="normal"):
        M.meter_scene(scene, point_m=(0, 0, 0), normal=(0, 0, 0))
