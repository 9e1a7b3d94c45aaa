"""The real sensors wrapped with known regressions, to measure what the regression gate catches.

Each factory has the module contract (``Factory(calibration, mode=...)``, ``measure``), so that an
experiment names it like any module under test, e.g. ``modules.sway =
"harness.testing.injected:SwayBias"``; it builds the production sensor and changes its output by
a stated amount:

==================  ======  ==============================================================
factory             role    regression
==================  ======  ==============================================================
``SwayBias``        sway    every reading's angle + :data:`SWAY_BIAS_DEG` (0.1 deg)
``MarkerScale``     stereo  every marker range x (1 + :data:`RANGE_SCALE`) (+1 %)
``SwayDropouts``    sway    :data:`EXTRA_DROPOUT_SHARE` (10 %) of the frames seen so far, rounded
                            half up, turned from readings into NoMeasurement: +10 percentage
                            points of dropout rate over 20 frames exactly
``SwayLatency``     sway    extra computation of :data:`LATENCY_FACTOR` (50 %) of the CPU time
                            the real ``measure`` took on the same frame
==================  ======  ==============================================================

Latency: the harness times each ``measure`` call with a wall clock (exposure to output inside the
module, :func:`harness.experiment.pipeline.evaluate_sway`), so only time actually spent inside ``measure``
shows in ``sway.latency_median_ms``; extra computation is what a slower module is, and it scales
with the machine's load as the real work does, so the measured rise is 50 % at any load.

:class:`FakeScores` is a task function without rendering whose scores carry the registry's names,
for testing the gate and the sweep report quickly (``--task-fn
harness.testing.injected:fake_scores_task``; ``biased_fake_scores_task`` adds the sway bias).
"""
from __future__ import annotations

import dataclasses
import math
import time

from harness.experiment.pipeline import Outcome
from sensors.common import NoMeasurement
from sensors.stereo import MotionStereo
from sensors.sway import RopeSwaySensor

#: Added to every sway reading [deg].
SWAY_BIAS_DEG = 0.1
#: Relative change of every marker range [1].
RANGE_SCALE = 0.01
#: Share of the frames seen that are turned into dropouts [1].
EXTRA_DROPOUT_SHARE = 0.10
#: Sleep after each measure, as a share of the time that measure took [1].
LATENCY_FACTOR = 0.5

__all__ = ["SWAY_BIAS_DEG", "RANGE_SCALE", "EXTRA_DROPOUT_SHARE", "LATENCY_FACTOR", "SwayBias", "MarkerScale",
           "SwayDropouts", "SwayLatency", "INJECTED", "FakeScores", "fake_scores_task", "biased_fake_scores_task"]


class _Wrapped:
    inner_factory = RopeSwaySensor

    def __init__(self, calibration, mode: str = "refined"):
        self.inner = self.inner_factory(calibration, mode=mode)
        self.mode = f"{getattr(self.inner, 'mode', mode)}+{type(self).__name__}"


class SwayBias(_Wrapped):
    """The sway sensor with every angle :data:`SWAY_BIAS_DEG` too large."""

    def measure(self, frame):
        r = self.inner.measure(frame)
        return dataclasses.replace(r, sway_deg=r.sway_deg + SWAY_BIAS_DEG) if r else r


class SwayDropouts(_Wrapped):
    """The sway sensor, dropping a reading whenever fewer than round(10 % of the frames seen) were dropped.

    Deterministic (no random draw): over n frames exactly ``floor(0.1 n + 0.5)`` readings more are
    dropouts, as long as the real sensor measures enough frames. One instance serves one run.
    """

    def __init__(self, calibration, mode: str = "refined"):
        super().__init__(calibration, mode)
        self.seen = 0
        self.extra = 0

    def measure(self, frame):
        r = self.inner.measure(frame)
        self.seen += 1
        if r and self.extra < math.floor(EXTRA_DROPOUT_SHARE * self.seen + 0.5):
            self.extra += 1
            return NoMeasurement("fit_uncertain", "injected dropout (harness.testing.injected.SwayDropouts)")
        return r


class SwayLatency(_Wrapped):
    """The sway sensor doing :data:`LATENCY_FACTOR` more work: it spins for that share of the
    CPU time its own ``measure`` took on the frame."""

    def measure(self, frame):
        t0 = time.thread_time()
        r = self.inner.measure(frame)
        # Extra computation, not a sleep: on a loaded machine the spin is slowed by the same CPU
        # share as the real work, so the wall-clock rise stays +50 % whatever the load (a sleep
        # is not slowed, and load drift between seeds then hid it: measured in CI at load 5).
        end = time.thread_time() + LATENCY_FACTOR * (time.thread_time() - t0)
        while time.thread_time() < end:
            pass
        return r


class MarkerScale(_Wrapped):
    """The motion-stereo sensor with every marker range (and its depth) :data:`RANGE_SCALE` too long."""

    inner_factory = MotionStereo

    def measure(self, first, second):
        r = self.inner.measure(first, second)
        if not r:
            return r
        k = 1.0 + RANGE_SCALE
        markers = tuple(dataclasses.replace(m, range_m=m.range_m * k, z_m=m.z_m * k) for m in r.markers)
        return dataclasses.replace(r, markers=markers)


#: name -> (role, import path) of every injected regression.
INJECTED: dict[str, tuple[str, str]] = {
    "sway bias +0.1 deg": ("sway", f"{__name__}:SwayBias"),
    "marker range +1 %": ("stereo", f"{__name__}:MarkerScale"),
    "sway dropouts +10 %": ("sway", f"{__name__}:SwayDropouts"),
    "sway latency +50 %": ("sway", f"{__name__}:SwayLatency"),
}


# ---------------------------------------------------------------------------------------------
# A fake task with the registry's metric names, for testing the gate and the sweep report without
# rendering (``craneval gate --task-fn``, ``craneval sweep --task-fn``).


# Fake tasks return the pipeline's own result type, so the engine handles them like real ones.
FakeOutcome = Outcome


class FakeScores:
    """Scores of known shape from one seeded draw per task; no render, no module.

    ``sway.rmse_deg`` is 0.15° where the light is under 40 lx or the haze visibility under 15 m,
    else 0.05° (seed noise 0.003°): the sweep report's envelope for it is known by construction.
    Every other gate metric is a constant plus seed noise well inside its gate threshold;
    ``sway_bias_deg`` is added to the sway bias (an injected regression).
    """

    uses_renderer = False

    def __init__(self, sway_bias_deg: float = 0.0):
        self.sway_bias_deg = sway_bias_deg

    def __call__(self, exp, *, cache):
        import numpy as np

        from harness.seeds import rng
        scn = exp.scenario
        g = rng(scn.seed, "fake-scores")
        lux = scn.lighting.target_illuminance_lux or 300.0
        vis = scn.haze.visibility_m if scn.haze.enabled else math.inf
        rmse = (0.15 if lux < 40.0 or vis < 15.0 else 0.05) + 0.003 * g.standard_normal()
        n = 20
        t = np.arange(n) / 16.0
        true = 2.0 * np.cos(2 * np.pi * 0.5 * t)
        err = self.sway_bias_deg + rmse * g.standard_normal(n)
        metrics = {
            "sway.rmse_deg": rmse, "sway.bias_deg": self.sway_bias_deg + 0.003 * g.standard_normal(),
            "sway.p95_abs_deg": 2 * rmse, "sway.max_abs_deg": 3 * rmse, "sway.dropout_rate": 0.0,
            "sway.latency_median_ms": 1.0 + 0.01 * g.standard_normal(),
            "marker.range_error_mean_pct": 0.05 * g.standard_normal(),
            "marker.range_abs_error_mean_pct": 0.15 + 0.02 * g.standard_normal(),
            "marker.rms_rel_error_pct": 0.2 + 0.02 * g.standard_normal(),
            "marker.max_abs_rel_error_pct": 0.35 + 0.03 * g.standard_normal(),
            "marker.coverage_2sigma": 1.0, "marker.missing_count": 0.0,
        }
        details = {"sway": {"timestamp_s": t.tolist(), "sway_true_deg": true.tolist(),
                            "sway_est_deg": (true + err).tolist()}}
        return FakeOutcome(metrics, {"sway.dropouts": 0}, {}, details)


#: The fake task, unchanged and with the sway bias regression.
fake_scores_task = FakeScores()
biased_fake_scores_task = FakeScores(sway_bias_deg=SWAY_BIAS_DEG)
