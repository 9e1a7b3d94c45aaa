"""Is the stereo module's encoder sigma what the crane's counts scatter by?

The harness latches counts as a crane does (``scenes.encoders``: floor to whole counts, Gaussian
count jitter rounded, only on the moving axis); ``sensors.stereo.baseline.encoder_translation``
states the travel length's 1-sigma. Over many seeded start positions the z-scores (length error /
stated sigma) must have an rms near 1: below, the fusion under-weights the encoders; above, it
over-weights them and the fused baseline's sigma is too small.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.experiment.calibration import stereo_calibration
from scenes import encoders
from scenes.scenario import load_preset
from sensors.common import EncoderCounts
from sensors.stereo.baseline import encoder_translation, rounded_jitter_variance

#: Start positions drawn (the rms of z is then known to about 1 %).
N_STARTS = 4000
#: Accepted rms of z: quantisation alone gives sqrt(6 f (1 - f)) for the fixed baseline's count
#: fraction f (industrial-bay: f = 0.178, 0.94), whatever the start.
Z_RMS_RANGE = (0.75, 1.25)


def _z_rms(jitter_counts: float) -> float:
    scn = load_preset("industrial-bay", overrides=[f"encoders.count_noise_sigma={jitter_counts}"])
    cal = stereo_calibration(scn)
    B = scn.stereo.baseline_m
    rng = np.random.default_rng(20261217)
    z = []
    for x0 in rng.uniform(5.0, 15.0, N_STARTS):
        c1, c2 = (EncoderCounts(**encoders.counts(x, 20.0, 4.0, spec=scn.encoders, rng=rng, moving=("trolley",)))
                  for x in (x0, x0 + B))
        t, sigma = encoder_translation(cal, c1, c2)
        z.append((np.linalg.norm(t) - B) / sigma)
    return float(np.sqrt(np.mean(np.square(z))))


@pytest.mark.parametrize("jitter_counts", [0.0, 0.3, 0.6, 1.5])
def test_encoder_sigma_matches_the_counts_scatter(jitter_counts):
    lo, hi = Z_RMS_RANGE
    assert lo <= _z_rms(jitter_counts) <= hi


@pytest.mark.parametrize("sigma_counts", [0.0, 0.2, 0.6, 2.0])
def test_rounded_jitter_variance_is_what_rounded_draws_scatter_by(sigma_counts):
    draws = np.round(np.random.default_rng(7).normal(0.0, sigma_counts, 400_000)) if sigma_counts else np.zeros(10)
    # the sample variance of 400 000 draws is known to 0.5 % (relative), so 2 % catches a wrong formula
    # (s^2 alone is 0.36 at 0.6 where the rounded variance is 0.44)
    assert rounded_jitter_variance(sigma_counts) == pytest.approx(float(draws.var()), rel=0.02, abs=1e-12)
