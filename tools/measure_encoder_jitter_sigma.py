"""A/B of the refined stereo's encoder sigma under encoder count jitter, on the same renders.

    PYTHONPATH=. python tools/measure_encoder_jitter_sigma.py [JITTER_COUNTS] [PAIRS]   (default 0.6 10)

``A``: the sensor as it is (``sensors.stereo.baseline.encoder_translation``: the travel length's
sigma is ``resolution * sqrt(1/6 + k^2)``, ``k`` the standing axis's count change, 0 when it stands
still). ``B``: the same with the latched counts' jitter in it, ``resolution * sqrt(1/6 + max(2 v, k^2))``
with ``v`` the variance of a rounded Gaussian of ``JITTER_COUNTS`` (what a calibration field for the
encoders' jitter would give the sensor). Both evaluate each rendered pair of industrial-bay (half
resolution, 16 spp, refined mode, the seeds of tools/measure_anycrane.py); B only swaps the
function in the sensor's namespace for the duration of its evaluation.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from scipy.stats import norm

import sensors.stereo.sensor as stereo_sensor
from harness.experiment.spec import experiment_from_mapping
from harness.experiment.trials import evaluate_stereo, stereo_plan, summarise_markers, trial_overrides
from harness.render.capture import capture_stereo
from harness.render.hall import HallRenderer
from harness.render.renders import stereo_renders
from sensors.stereo.baseline import encoder_translation


def rounded_gaussian_variance(sigma_counts: float) -> float:
    """Var(round(N(0, sigma))) [count^2] (about sigma^2 + 1/12 from sigma ~ 0.5 on, 0 as sigma -> 0)."""
    k = np.arange(-60, 61)
    return float((k ** 2 * (norm.cdf((k + 0.5) / sigma_counts) - norm.cdf((k - 0.5) / sigma_counts))).sum())


def with_jitter(v_counts2: float):
    def translation(cal, first, second):
        r = encoder_translation(cal, first, second)
        if not isinstance(r, tuple) or not r[1]:
            return r
        t, sigma = r
        res = cal.trolley_m_per_count if t[0] else cal.bridge_m_per_count
        k2 = (sigma / res) ** 2 - 1.0 / 6.0
        return t, res * math.sqrt(1.0 / 6.0 + max(2.0 * v_counts2, k2))
    return translation


def main() -> None:
    jitter = float(sys.argv[1]) if len(sys.argv) > 1 else 0.6
    n_pairs = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    patched = with_jitter(rounded_gaussian_variance(jitter))
    preset = "industrial-bay"
    base = trial_overrides(preset, resolution_scale=0.5, spp=16, extra=[f"encoders.count_noise_sigma={jitter}"])
    outs = {"A": [], "B": []}
    z = {"A": [], "B": []}
    renderer, t0 = None, time.time()
    for off, seed in stereo_plan(n_pairs, 20240404):
        exp = experiment_from_mapping({"preset": preset}, overrides=base + [
            f"stereo.trolley_start_offset_m={off:.6f}", f"seed={seed}", "modules.stereo_mode=refined"])
        renderer = renderer or HallRenderer(exp.scenario)
        rend = stereo_renders(exp, renderer, capture_stereo(exp.scenario, renderer,
                                                            exposure_s=exp.stereo_sensor.exposure_s))
        for which, fn in (("A", encoder_translation), ("B", patched)):
            stereo_sensor.encoder_translation = fn
            try:
                o = evaluate_stereo(exp, rend)
            finally:
                stereo_sensor.encoder_translation = encoder_translation
            outs[which].append(o)
            b = o.details.get("baseline") or {}
            if "baseline_m" in b:
                z[which].append((b["baseline_m"] - b["true_m"]) / b["sigma_m"])
        print(f"pair {len(outs['A'])} ({time.time() - t0:.0f} s): baseline z A {z['A'][-1]:+.2f}, B {z['B'][-1]:+.2f}",
              flush=True)
    n = len(exp.scenario.markers.markers)
    for which in "AB":
        zs = np.asarray(z[which])
        print(which, summarise_markers(outs[which], n).line(), f"; baseline z rms {np.sqrt(np.mean(zs ** 2)):.2f}, "
              f"max |z| {np.abs(zs).max():.2f}")


if __name__ == "__main__":
    main()
