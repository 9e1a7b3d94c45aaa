"""Render adequacy: render noise against the camera's own noise, and the spp that meets the bound."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from harness.camera.sensor import CameraSensor, imx273_cmos, temporal_noise_dn
from harness.render.adequacy import (
    MAX_RENDER_TO_SENSOR_NOISE,
    RenderNoiseWarning,
    assess,
)

RATIO_TOL = 0.05  # the median-based estimate over 4096 pixels is good to ~2 %


def _spec():
    return imx273_cmos(width_px=64, height_px=64, lens=imx273_cmos().lens.__class__(cos4_falloff=False))


@pytest.mark.parametrize("ratio", [0.1, 1.0, 3.0])
def test_known_render_noise_is_recovered(ratio):
    """Add Gaussian 'render noise' of a known multiple of the camera's σy to a flat radiance."""
    spec = _spec()
    cam = CameraSensor(spec)
    flat = np.full((64, 64), 30.0)
    mean_dn = float(cam.expected_dn(flat).mean())
    dn_per_cd = (cam.expected_dn(flat * 1.01).mean() - mean_dn) / (0.01 * 30.0)
    sigma_l = ratio * float(temporal_noise_dn(spec, mean_dn)) / dn_per_cd
    rng = np.random.default_rng(5)
    a = (flat + rng.normal(0, sigma_l, flat.shape))[..., None] * np.ones(3)
    b = (flat + rng.normal(0, sigma_l, flat.shape))[..., None] * np.ones(3)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = assess(a, b, spec, spp=64)
    assert out.ratio == pytest.approx(ratio, rel=RATIO_TOL)
    assert out.adequate == (ratio <= MAX_RENDER_TO_SENSOR_NOISE)
    assert any(issubclass(x.category, RenderNoiseWarning) for x in w) == (not out.adequate)
    # Noise falls as 1/sqrt(spp): the recommended spp brings the ratio to the bound.
    assert out.recommended_spp == pytest.approx(64 * (ratio / MAX_RENDER_TO_SENSOR_NOISE) ** 2, rel=0.12)


def test_all_saturated_is_a_clear_error():
    spec = _spec()
    hot = np.full((64, 64, 3), 1e6)
    with pytest.raises(ValueError, match="no pixel between dark and saturation"):
        assess(hot, hot, spec, spp=4)


@pytest.mark.slow
def test_default_preset_keeps_render_noise_under_the_bound(capsys):
    """The render-adequacy bound: the default spp is chosen so that render noise stays <= 1/3 of the
    camera's, on both cameras at full resolution; one bounce of interreflection at the same spp does not (the
    check can fail: it is why max_depth defaults to 2)."""
    from harness.cli.main import main
    assert main(["adequacy", "scenes/presets/paper-lab.toml"]) == 0
    out = capsys.readouterr()
    rows = {line.split()[0]: line.split() for line in out.out.splitlines() if line.split()[:1] in (["stereo"], ["sway"])}
    for which in ("stereo", "sway"):
        assert rows[which][5] == "adequate", out.out
        assert float(rows[which][4]) <= MAX_RENDER_TO_SENSOR_NOISE
    assert "warning" not in out.err


def test_one_bounce_warns_and_recommends_more_samples():
    from harness.experiment.spec import load_experiment
    from harness.render.adequacy import assess_experiment
    exp = load_experiment("scenes/presets/paper-lab.toml",
                          overrides=["render.max_depth=3", "render.resolution_scale=0.25", "render.spp=16"])
    with pytest.warns(RenderNoiseWarning, match=r"camera: render noise is .* spp would meet it"):
        res = assess_experiment(exp)
    assert all(not r.adequate and r.recommended_spp > 16 for r in res.values())


def test_bad_spp_is_a_usage_error(capsys):
    from harness.cli.main import main
    assert main(["adequacy", "scenes/presets/paper-lab.toml", "--spp", "0"]) == 2
    assert "--spp must be a positive sample count, got 0" in capsys.readouterr().err
