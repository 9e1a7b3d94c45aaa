"""Hall lighting: photometric conversions, colour temperature, lamp states and the emitter dicts."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from scenes import lighting as L
from scenes.flicker import FlickerSpec, exposure_mean

#: CIE Illuminant A (a Planckian radiator at 2856 K) is published as xy = (0.44757, 0.40745)
#: (CIE 15:2004, table T.3); a 1 nm blackbody integration reproduces it to about 4e-5.
ILLUMINANT_A_XY = (0.44757, 0.40745)
ILLUMINANT_A_TOL = 1e-4
#: CIE D65 (the daylight locus at 6504 K), xy = (0.31271, 0.32902) (CIE 15:2004).
D65_XY = (0.31271, 0.32902)
D65_TOL = 2e-4
#: Kang et al. (2002) fit the Planckian locus to about 1e-3 in xy over 1667-25000 K.
KANG_TOL = 1e-3
#: Required: the chromaticity of a rendered white patch within 0.003 in xy.
RENDERED_XY_TOL = 0.003
#: colour-science's sRGB matrices are the 4-decimal IEC 61966-2-1 values, so RGB -> XYZ is not the
#: exact inverse of XYZ -> RGB: the round trip moves xy by up to about 4e-6.
SRGB_ROUND_TRIP_TOL = 2e-5
#: Numerical quadrature of the spot falloff against the closed form.
SOLID_ANGLE_TOL = 1e-6


def planckian_xy(cct_k: float) -> np.ndarray:
    """colour-science's Planckian xy, computed here independently of scenes.lighting."""
    import colour

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        xyz = colour.sd_to_XYZ(colour.sd_blackbody(cct_k, colour.SpectralShape(360, 830, 1)),
                               colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"])
    return np.asarray(colour.XYZ_to_xy(xyz))


# ----------------------------------------------------------------------------------------------
# Photometry
# ----------------------------------------------------------------------------------------------

def test_point_lamp_intensity_is_flux_over_four_pi():
    """Isotropic source: Φ = 4π I, so 12 566.37 lm is 1000 cd."""
    lamp = L.Luminaire(kind="point", flux_lm=4000 * math.pi)
    assert L.peak_intensity_cd(lamp) == pytest.approx(1000.0, rel=1e-12)
    assert L.rated_flux_lm(L.Luminaire(intensity_cd=1000.0)) == pytest.approx(4000 * math.pi, rel=1e-12)


@pytest.mark.parametrize("cutoff, beam", [(60.0, 45.0), (30.0, 20.0), (20.0, 1.0), (89.0, 88.9)])
def test_spot_solid_angle_matches_quadrature_of_mitsubas_falloff(cutoff, beam):
    """Ω_eff = 2π ∫ f(θ) sin θ dθ with Mitsuba's linear-in-angle falloff, by 200 001-point quadrature."""
    theta = np.linspace(0.0, math.radians(cutoff), 200_001)
    f = L.spot_falloff(np.degrees(theta), cutoff, beam)
    numeric = 2 * math.pi * np.trapezoid(f * np.sin(theta), theta)
    assert L.spot_effective_solid_angle_sr(cutoff, beam) == pytest.approx(numeric, rel=SOLID_ANGLE_TOL)


def test_spot_solid_angle_tends_to_the_hard_cone():
    """As beam -> cutoff the falloff becomes a hard cone of solid angle 2π (1 - cos α)."""
    assert L.spot_effective_solid_angle_sr(40.0, 40.0 - 1e-6) == pytest.approx(
        2 * math.pi * (1 - math.cos(math.radians(40.0))), rel=1e-6)


def test_spot_and_area_flux_round_trip():
    """Flux -> peak intensity -> flux is the identity for every kind."""
    for kind in ("point", "spot", "area"):
        lamp = L.Luminaire(kind=kind, flux_lm=12345.0, cutoff_deg=35.0, beam_deg=25.0)
        back = L.Luminaire(kind=kind, intensity_cd=L.peak_intensity_cd(lamp), cutoff_deg=35.0, beam_deg=25.0)
        assert L.rated_flux_lm(back) == pytest.approx(12345.0, rel=1e-12)


def test_area_panel_luminance_is_flux_over_pi_area():
    """One-sided Lambertian panel: Φ = π L A; a 0.6 m x 1.2 m panel of 9000 lm has L = 3978.87 cd/m²."""
    lamp = L.Luminaire(kind="area", flux_lm=9000.0, width_m=0.6, length_m=1.2)
    assert L.panel_luminance_cd_m2(lamp) == pytest.approx(9000.0 / (math.pi * 0.72), rel=1e-12)


def test_default_lamp_has_the_documented_flux():
    assert L.rated_flux_lm(L.Luminaire()) == L.DEFAULT_FLUX_LM


# ----------------------------------------------------------------------------------------------
# Colour temperature
# ----------------------------------------------------------------------------------------------

def test_planckian_xy_reproduces_illuminant_a():
    """Provenance: CIE Illuminant A is a 2856 K Planckian radiator (CIE 15:2004)."""
    assert L.cct_to_xy(2856.0) == pytest.approx(ILLUMINANT_A_XY, abs=ILLUMINANT_A_TOL)


@pytest.mark.parametrize("cct_k", [2000.0, 2700.0, 4000.0, 6500.0, 10000.0, 20000.0])
def test_planckian_xy_agrees_with_kang2002(cct_k):
    """An independent route to the Planckian locus: Kang et al. (2002)'s cubic fit."""
    import colour

    assert L.cct_to_xy(cct_k) == pytest.approx(colour.temperature.CCT_to_xy_Kang2002(cct_k), abs=KANG_TOL)


def test_planckian_is_not_the_daylight_locus():
    """At 4000-6500 K the two loci lie 0.0055-0.007 apart in y, more than the 0.003 the renders must
    meet: taking colour's CCT_to_xy default (the daylight locus) would fail the rendered test."""
    for cct_k in (4000.0, 6500.0):
        assert abs(L.cct_to_xy(cct_k)[1] - L.cct_to_xy(cct_k, locus="daylight")[1]) > RENDERED_XY_TOL


def test_daylight_locus_reproduces_d65():
    """Provenance: D65 sits on the CIE daylight locus at 6504 K (CIE 15:2004)."""
    assert L.cct_to_xy(6504.0, locus="daylight") == pytest.approx(D65_XY, abs=D65_TOL)


@pytest.mark.parametrize("cct_k", [2000.0, 3000.0, 5000.0, 8000.0, 25000.0])
def test_linear_srgb_has_unit_luminance_and_the_planckian_chromaticity(cct_k):
    rgb = L.cct_to_linear_srgb(cct_k)
    assert L.luminance(rgb) == pytest.approx(1.0, rel=1e-12)
    assert np.all(rgb >= 0)
    assert L.xy_of_linear_srgb(rgb) == pytest.approx(planckian_xy(cct_k), abs=SRGB_ROUND_TRIP_TOL)


def test_out_of_gamut_cct_is_clipped_with_a_warning():
    """Below about 1900 K the Planckian locus needs negative blue in sRGB."""
    with pytest.warns(RuntimeWarning, match="outside the sRGB gamut"):
        rgb = L.cct_to_linear_srgb(1200.0)
    assert rgb.min() == 0.0 and L.luminance(rgb) == pytest.approx(1.0)


def white_patch_scene(emitters: dict) -> dict:
    """A 2 cm white Lambertian patch at the origin, facing up, filled by an orthographic 8x8 view."""
    down = np.array([[-0.005, 0, 0, 0], [0, 0.005, 0, 0], [0, 0, -1, 0.01], [0, 0, 0, 1.0]])
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "camera": {"type": "orthographic", "to_world": down, "near_clip": 1e-3,
                       "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}}},
            "patch": {"type": "rectangle", "to_world": np.diag([0.01, 0.01, 1.0, 1.0]),
                      "bsdf": {"type": "diffuse", "reflectance": 1.0}},
            **emitters}


@pytest.mark.parametrize("cct_k", [2700.0, 4000.0, 6500.0])
def test_rendered_white_patch_has_the_planckian_chromaticity(cct_k):
    """A white Lambertian patch under one lamp, rendered in Mitsuba's RGB variant, converted back to xy
    (sRGB RGB -> XYZ), must sit within 0.003 of colour-science's Planckian xy."""
    from harness.render import adapter as render

    spec = L.LightingSpec(lamps=(L.Luminaire(flux_lm=5000.0, cct_k=cct_k, position_m=(0.3, 0.0, 2.0)),))
    img = render.render(render.load_scene(white_patch_scene(L.emitters(spec))), spp=4, seed=1)
    xy = L.xy_of_linear_srgb(img[..., :3].reshape(-1, 3).mean(axis=0))
    assert xy == pytest.approx(planckian_xy(cct_k), abs=RENDERED_XY_TOL)


# ----------------------------------------------------------------------------------------------
# Lamp states and emitter dicts
# ----------------------------------------------------------------------------------------------

def _y(d: dict) -> float:
    """Luminance of the photometric value in a lamp's dict."""
    v = d["emitter"]["radiance"] if d["type"] == "rectangle" else d["intensity"]
    return L.luminance(v["value"])


def test_dimming_failure_and_global_dimmer_scale_the_output():
    lamps = (L.Luminaire(name="a", flux_lm=4000 * math.pi),
             L.Luminaire(name="b", flux_lm=4000 * math.pi, dimming=0.25),
             L.Luminaire(name="c", flux_lm=4000 * math.pi, failed=True))
    em = L.emitters(L.LightingSpec(lamps=lamps, dimming=0.5))
    assert list(em) == ["lamp_a", "lamp_b", "lamp_c"]
    assert _y(em["lamp_a"]) == pytest.approx(500.0, rel=1e-9)
    assert _y(em["lamp_b"]) == pytest.approx(125.0, rel=1e-9)
    assert _y(em["lamp_c"]) == 0.0  # a dead lamp stays in the scene, dark


def test_flicker_window_scales_each_lamp_with_its_phase():
    """Three-phase wiring: L1, L2, L3 lamps see the flicker at phase offsets 0, 240, 120 degrees."""
    flicker = FlickerSpec(modulation_depth=0.4, frequency_hz=100.0)
    lamps = tuple(L.Luminaire(name=f"L{i + 1}", intensity_cd=100.0, flicker_phase_deg=ph)
                  for i, ph in enumerate((0.0, 240.0, 120.0)))
    spec = L.LightingSpec(lamps=lamps, flicker=flicker)
    window = (0.0012, 0.0032)
    em = L.emitters(spec, exposure_s=window)
    for lamp in lamps:
        expected = 100.0 * exposure_mean(flicker, *window, phase_offset_deg=lamp.flicker_phase_deg)
        assert _y(em[f"lamp_{lamp.name}"]) == pytest.approx(expected, rel=1e-9)
    # the three phases together are steady: cos(x) + cos(x + 240°) + cos(x + 120°) = 0
    assert sum(_y(e) for e in em.values()) == pytest.approx(300.0, rel=1e-9)
    assert L.emitters(spec, exposure_s=None)["lamp_L1"]["intensity"]["value"] == pytest.approx(
        (L.cct_to_linear_srgb(4000.0) * 100.0).tolist())


def test_daylight_entries_and_sun_direction():
    """Sun at 30° elevation, azimuth 90° (toward +y): light travels along (0, -cos 30°, -sin 30°);
    the uniform sky has luminance E_sky / π."""
    day = L.DaylightSpec(enabled=True, sun_elevation_deg=30.0, sun_azimuth_deg=90.0,
                         sun_illuminance_lux=50000.0, sky_illuminance_lux=12000.0)
    em = L.emitters(L.LightingSpec(daylight=day))
    assert em["sun"]["direction"] == pytest.approx([0.0, -math.cos(math.radians(30)), -0.5], abs=1e-12)
    assert L.luminance(em["sun"]["irradiance"]["value"]) == pytest.approx(50000.0, rel=1e-9)
    assert L.luminance(em["sky"]["radiance"]["value"]) == pytest.approx(12000.0 / math.pi, rel=1e-9)
    assert "sun" not in L.emitters(L.LightingSpec())


def test_frame_parameters_name_real_mitsuba_parameters():
    """The keys that relight a frame must exist in mi.traverse of the loaded scene, with these values."""
    from harness.render import adapter as render
    from harness.render import backend

    mi = backend.mitsuba()
    spec = L.LightingSpec(lamps=(L.Luminaire(name="p"), L.Luminaire(name="s", kind="spot"),
                                 L.Luminaire(name="a", kind="area")),
                          flicker=FlickerSpec(modulation_depth=0.3))
    scene = render.load_scene({"type": "scene", **L.emitters(spec, exposure_s=(0.0, 0.001))})
    params = mi.traverse(scene)
    frame = L.frame_parameters(spec, (0.0, 0.001))
    assert sorted(frame) == ["lamp_a.emitter.radiance.value", "lamp_p.intensity.value", "lamp_s.intensity.value"]
    for key, value in frame.items():
        assert np.ravel(np.array(params[key])) == pytest.approx(value, rel=1e-6)


def test_area_panel_faces_its_aim():
    """The rectangle's local +z (its emitting side) must point along ``aim``."""
    d = L.lamp_emitter(L.Luminaire(kind="area", aim=(1.0, 0.0, -1.0), width_m=2.0, length_m=1.0))
    m = d["to_world"]
    assert m[:3, 2] == pytest.approx([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    assert np.linalg.norm(m[:3, 0]) == pytest.approx(1.0) and np.linalg.norm(m[:3, 1]) == pytest.approx(0.5)
    assert np.linalg.det(m[:3, :3]) > 0


# ----------------------------------------------------------------------------------------------
# Bad values
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(flux_lm=-100.0), r"Luminaire\.flux_lm must be >= 0"),
    (dict(intensity_cd=-1.0), r"Luminaire\.intensity_cd"),
    (dict(cct_k=900.0), r"Luminaire\.cct_k must be in \[1000.0, 25000.0\] K"),
    (dict(cct_k=30000.0), r"Luminaire\.cct_k"),
    (dict(kind="tube"), r"Luminaire\.kind must be one of point, spot, area"),
    (dict(flux_lm=1.0, intensity_cd=1.0), r"Luminaire\.flux_lm and Luminaire\.intensity_cd"),
    (dict(kind="spot", cutoff_deg=30.0, beam_deg=30.0), r"Luminaire\.beam_deg .* Luminaire\.cutoff_deg"),
    (dict(width_m=0.0), r"Luminaire\.width_m must be > 0"),
    (dict(dimming=1.01), r"Luminaire\.dimming"),
    (dict(position_m=(1.0, 2.0)), r"Luminaire\.position_m"),
    (dict(aim=(0.0, 0.0, 0.0)), r"Luminaire\.aim"),
    (dict(flux_lm=float("inf")), r"Luminaire\.flux_lm must be a finite number"),
])
def test_bad_luminaire_values_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        L.Luminaire(**kwargs)


def test_spot_cone_is_checked_only_for_spots():
    """cutoff_deg / beam_deg mean nothing to a point or area lamp, so their consistency is not forced."""
    assert L.Luminaire(kind="point", cutoff_deg=30.0).cutoff_deg == 30.0


def test_bad_lighting_values_name_the_field():
    with pytest.raises(ValueError, match=r"LightingSpec\.target_illuminance_lux must be > 0"):
        L.LightingSpec(target_illuminance_lux=0.0)
    with pytest.raises(ValueError, match=r"LightingSpec\.lamps: .*lamp_x"):
        L.LightingSpec(lamps=(L.Luminaire(name="x"), L.Luminaire(name="x")))
    with pytest.raises(ValueError, match=r"DaylightSpec\.sun_elevation_deg"):
        L.DaylightSpec(sun_elevation_deg=95.0)
    with pytest.raises(ValueError, match=r"DaylightSpec\.sky_cct_k"):
        L.DaylightSpec(sky_cct_k=3000.0)
    with pytest.raises(ValueError, match="cct_k must lie in"):
        L.cct_to_xy(500.0)


def test_global_cct_replaces_every_lamps_own():
    """``lighting.cct_k`` is the one key a sweep turns for the hall's light colour: each lamp's
    emitter then has the Planckian colour of that temperature, whatever the lamp said itself."""
    lamps = (L.Luminaire(kind="point", cct_k=2700.0, position_m=(0.0, 0.0, 3.0)),
             L.Luminaire(kind="spot", cct_k=6500.0, position_m=(1.0, 0.0, 3.0), name="b"))
    spec = L.LightingSpec(lamps=lamps, cct_k=3500.0)
    assert [lamp.cct_k for lamp in spec.lamps] == [3500.0, 3500.0]
    rgb = L.cct_to_linear_srgb(3500.0)
    for d in L.emitters(spec).values():
        v = np.asarray(d["intensity"]["value"])
        assert np.allclose(v / v.max(), rgb / rgb.max(), rtol=1e-12)
    unset = L.LightingSpec(lamps=lamps)
    assert [lamp.cct_k for lamp in unset.lamps] == [2700.0, 6500.0]
    with pytest.raises(ValueError, match=r"LightingSpec.cct_k must be in \[1000.0, 25000.0\] K, got 500.0"):
        L.LightingSpec(lamps=lamps, cct_k=500.0)
