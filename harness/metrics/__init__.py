"""The metric registry: every score craneval reports, with its unit, better direction and gate threshold.

Each family lives in its own module (one published definition per function) and returns a result
dataclass whose ``as_metrics()`` gives ``{registry name: value}``:

==============  ================================  ==========================  ========
family          function                          source                      module
==============  ================================  ==========================  ========
``marker``      :func:`marker_range_errors`       paper Tab. 2, depth bench.  stereo
``disparity``   :func:`score_disparity`           Middlebury v3, ETH3D, KITTI stereo
``depth``       :func:`depth_errors`              AbsRel/RMSE/δ1 (Eigen 2014) stereo
``heightmap``   :func:`heightmap_errors`          RMSE vs truth height map    stereo
``sway``        :func:`score_sway`                metrics.md, paper §2        sway
``sway2d``      :func:`score_sway2d`              per axis, as ``sway``       sway2d
``loop``        :func:`loop_metrics`              closed-loop acceptance      loop
``map``         :func:`score_map`                 workspace map vs truth map  mapping
==============  ================================  ==========================  ========

Names are ``family.quantity_unit``; a bracketed qualifier picks one instance of a metric without
changing its definition: ``marker.range_error_m[3]`` (marker 3), ``disparity.bad_2px_pct[nonocc]``
(the mask). :func:`get_metric` accepts qualified names. ``better`` is ``"lower"``, ``"higher"`` or
``"zero"`` (a signed error such as a bias: closer to zero is better, so the gate compares ``|x|``).
``threshold`` is the smallest change in the metric's own unit that the regression gate counts as a
regression (:mod:`harness.gate.comparison`); ``version`` goes up whenever a definition changes, so that the
gate never compares numbers that mean different things.
"""
from __future__ import annotations

from dataclasses import dataclass

from harness.errors import HarnessError
from harness.metrics._validate import MetricInputError
from harness.metrics.depth import DepthErrors, depth_errors
from harness.metrics.disparity import (
    BAD_THRESHOLDS_PX,
    DisparityScores,
    Eth3dScores,
    MaskScores,
    MiddleburyScores,
    eth3d,
    kitti_d1,
    middlebury,
    score_disparity,
)
from harness.metrics.heightmap import HeightMapErrors, heightmap_errors
from harness.metrics.loop import LoopMetrics, loop_metrics
from harness.metrics.mapping import MapScores, score_map
from harness.metrics.stereo import MarkerErrors, marker_range_errors
from harness.metrics.sway import (
    Lag,
    LatencyStats,
    NoLag,
    SwayErrors,
    SwayScores,
    lag_by_xcorr,
    latency_stats,
    pendulum_frequency_hz,
    phase_lag_deg,
    score_sway,
    sway_errors,
)
from harness.metrics.sway2d import Sway2dScores, score_sway2d

__all__ = ["Metric", "METRICS", "HEADLINE_METRICS", "FAMILY_MODULE", "BETTER_DIRECTIONS", "UnknownMetricError", "MetricInputError",
           "get_metric", "metric_names", "metric_versions", "split_metric_name",
           "marker_range_errors", "MarkerErrors", "score_disparity", "middlebury", "eth3d", "kitti_d1",
           "DisparityScores", "MaskScores", "MiddleburyScores", "Eth3dScores", "depth_errors", "DepthErrors",
           "heightmap_errors", "HeightMapErrors", "score_map", "MapScores", "score_sway", "sway_errors",
           "latency_stats", "lag_by_xcorr", "phase_lag_deg", "pendulum_frequency_hz", "SwayScores", "SwayErrors",
           "LatencyStats", "Lag", "NoLag", "loop_metrics", "LoopMetrics", "score_sway2d", "Sway2dScores"]

#: The module under test whose output each family scores (the gate's "module identity" key).
FAMILY_MODULE = {"marker": "stereo", "disparity": "stereo", "depth": "stereo", "heightmap": "stereo",
                 "map": "stereo", "sway": "sway", "loop": "sway", "sway2d": "sway2d"}
BETTER_DIRECTIONS = ("lower", "higher", "zero")


class UnknownMetricError(HarnessError, LookupError):
    """A metric name that is not in the registry; the message lists the valid names."""


@dataclass(frozen=True)
class Metric:
    """One registry entry: what a number means, in which unit, which way is better, what counts as worse.

    ==========  ==================================================================
    field       meaning
    ==========  ==================================================================
    name        ``family.quantity_unit`` (without a qualifier)
    unit        ``m``, ``mm``, ``%``, ``px``, ``deg``, ``ms``, ``s``, ``1`` (a share or ratio), ``count``
    better      ``"lower"``, ``"higher"`` or ``"zero"`` (signed; ``|x|`` lower is better)
    definition  one line naming the source of the definition
    threshold   default regression threshold of the gate, in ``unit``
    version     bumped whenever the definition changes
    qualifier   what a ``[...]`` suffix selects (``"marker id"``, ``"mask"``), or None
    ==========  ==================================================================
    """

    name: str
    unit: str
    better: str
    definition: str
    threshold: float
    version: int = 1
    qualifier: str | None = None

    def __post_init__(self) -> None:
        if self.better not in BETTER_DIRECTIONS:
            raise ValueError(f"{self.name}: better must be one of {BETTER_DIRECTIONS}, got {self.better!r}")
        if not self.threshold >= 0:
            raise ValueError(f"{self.name}: threshold must be >= 0 in {self.unit}, got {self.threshold!r}")
        if self.family not in FAMILY_MODULE:
            raise ValueError(f"{self.name}: unknown family {self.family!r}")

    @property
    def family(self) -> str:
        return self.name.split(".", 1)[0]

    @property
    def module(self) -> str:
        """Role of the module under test that produces it (``"stereo"`` or ``"sway"``)."""
        return FAMILY_MODULE[self.family]


_MB = "Middlebury v3 SDK evaldisp"


def _disparity_entries() -> list[Metric]:
    m: list[Metric] = []
    q = "mask"
    for t in BAD_THRESHOLDS_PX:
        m.append(Metric(f"disparity.bad_{t:g}px_pct", "%", "lower",
                        f"{_MB}: share of evaluated pixels with a valid estimate and |d - d_gt| > {t:g} px",
                        1.0, qualifier=q))
    m.append(Metric("disparity.invalid_pct", "%", "lower", f"{_MB}: share of evaluated pixels with no estimate",
                    1.0, qualifier=q))
    for t in BAD_THRESHOLDS_PX:
        m.append(Metric(f"disparity.totbad_{t:g}px_pct", "%", "lower", f"{_MB}: bad_{t:g}px + invalid", 1.0,
                        qualifier=q))
    m += [Metric("disparity.avgerr_px", "px", "lower", f"{_MB}: mean |d - d_gt| over valid estimates", 0.05,
                 qualifier=q),
          Metric("disparity.rms_px", "px", "lower", "Middlebury v3: RMS of d - d_gt over valid estimates", 0.1,
                 qualifier=q)]
    for qq, thr in zip((50, 90, 95, 99), (0.05, 0.1, 0.2, 0.5)):
        m.append(Metric(f"disparity.a{qq}_px", "px", "lower",
                        f"Middlebury v3: {qq} % quantile of |d - d_gt| over valid estimates", thr, qualifier=q))
    for t in BAD_THRESHOLDS_PX:
        m.append(Metric(f"disparity.eth3d_bad_{t:g}px_pct", "%", "lower",
                        f"ETH3D two-view: share of estimated pixels with |d - d_gt| > {t:g} px (holes not counted)",
                        1.0, qualifier=q))
    m += [Metric("disparity.eth3d_coverage_pct", "%", "higher",
                 "ETH3D two-view: N_est / N_gt, share of known truth with an estimate", 1.0, qualifier=q),
          Metric("disparity.kitti_d1_pct", "%", "lower",
                 "KITTI 2015 D1: share with |err| > 3 px and |err|/d_gt > 5 % (holes count as outliers)", 1.0,
                 qualifier=q)]
    return m


def _sway2d_entries() -> list[Metric]:
    """The down-looking 2-axis sensor (harness.metrics.sway2d); thresholds a fraction of its working
    bounds (RMSE 0.01 deg, bias 0.005 deg, max 0.03 deg per axis), not of the side sensor's."""
    d = "2-axis sway, {}: {} over measured frames"
    m: list[Metric] = []
    for axis, name in (("x", "θx (x-z plane)"), ("y", "θy (y-z plane)")):
        m += [Metric(f"sway2d.rmse_{axis}_deg", "deg", "lower", d.format(name, "RMSE of measured - true"), 0.005),
              Metric(f"sway2d.bias_{axis}_deg", "deg", "zero", d.format(name, "mean of measured - true"), 0.003),
              Metric(f"sway2d.max_abs_{axis}_deg", "deg", "lower", d.format(name, "max |measured - true|"), 0.015)]
    return m + [
        Metric("sway2d.radial_rmse_deg", "deg", "lower", d.format("both axes", "RMSE of hypot(err_x, err_y)"), 0.005),
        Metric("sway2d.radial_max_deg", "deg", "lower", d.format("both axes", "max hypot(err_x, err_y)"), 0.015),
        Metric("sway2d.dropout_rate", "1", "lower", "2-axis sway: share of frames with no measurement", 0.05),
        Metric("sway2d.rope_length_rmse_m", "m", "lower",
               d.format("rope length (pivot to target centre)", "RMSE of measured - true"), 0.005),
        Metric("sway2d.rope_length_bias_m", "m", "zero",
               d.format("rope length (pivot to target centre)", "mean of measured - true"), 0.005),
        Metric("sway2d.latency_median_ms", "ms", "lower", "2-axis sway, as metrics.md: median measure() time per frame", 2.0),
        Metric("sway2d.latency_p99_ms", "ms", "lower", "2-axis sway, as metrics.md: 99th percentile measure() time per frame", 4.0),
    ]


_ENTRIES: list[Metric] = [
    # markers: per marker (qualifier = marker id) and aggregated; paper Tab. 2 definitions
    Metric("marker.range_error_m", "m", "zero", "paper Tab. 2: r_est - r_true of one marker", 0.005,
           qualifier="marker id"),
    Metric("marker.range_abs_error_m", "m", "lower", "paper Tab. 2: |r_est - r_true| of one marker", 0.005,
           qualifier="marker id"),
    Metric("marker.range_error_pct", "%", "zero", "paper Tab. 2: 100 (r_est - r_true) / r_true of one marker",
           0.5, qualifier="marker id"),
    Metric("marker.range_abs_error_pct", "%", "lower", "paper Tab. 2: 100 |r_est - r_true| / r_true of one marker",
           0.5, qualifier="marker id"),
    Metric("marker.range_error_mean_m", "m", "zero", "mean of r_est - r_true over measured markers (bias)", 0.005),
    Metric("marker.range_abs_error_mean_m", "m", "lower", "mean |r_est - r_true| over measured markers", 0.005),
    Metric("marker.range_error_mean_pct", "%", "zero", "mean relative range error over measured markers", 0.5),
    Metric("marker.range_abs_error_mean_pct", "%", "lower", "mean |relative range error| over measured markers",
           0.5),
    Metric("marker.rms_rel_error_pct", "%", "lower", "paper §1: RMS of per-marker relative range errors", 0.5),
    Metric("marker.max_abs_rel_error_pct", "%", "lower", "largest |relative range error| over measured markers",
           1.0),
    # a gate watches understated uncertainty (coverage falling); overstated σ shows in the band width
    Metric("marker.coverage_1sigma", "1", "higher",
           "share of measured markers with |r_est - r_true| <= 1σ stated (Gaussian: 0.68)", 0.15),
    Metric("marker.coverage_2sigma", "1", "higher",
           "share of measured markers with |r_est - r_true| <= 2σ stated (Gaussian: 0.95)", 0.15),
    Metric("marker.missing_count", "count", "lower", "markers with no range measurement", 0.5),
    *_disparity_entries(),
    Metric("depth.abs_rel", "1", "lower", "Eigen et al. 2014 AbsRel: mean |Z - Z_gt| / Z_gt", 0.005),
    Metric("depth.rmse_m", "m", "lower", "Eigen et al. 2014 RMSE of Z - Z_gt", 0.01),
    Metric("depth.delta1", "1", "higher", "Eigen et al. 2014 δ1: share with max(Z/Z_gt, Z_gt/Z) < 1.25", 0.01),
    Metric("depth.coverage", "1", "higher", "share of known truth depth with an estimate (ETH3D coverage)", 0.01),
    Metric("heightmap.rmse_m", "m", "lower", "RMSE of h - h_gt over cells defined in both height maps", 0.01),
    Metric("heightmap.max_abs_error_m", "m", "lower", "max |h - h_gt| over cells defined in both maps", 0.05),
    Metric("heightmap.coverage", "1", "higher", "share of defined truth cells that the map defines", 0.02),
    # workspace map (harness.metrics.mapping): qualifier [all] / [smooth] (without step cells). Version 2:
    # scored over the cells both shots of a pair see (occlusion included), obstacles = the scene's objects
    Metric("map.height_rmse_m", "m", "lower", "RMSE of h - h_gt over scored map cells", 0.002, qualifier="cells", version=2),
    Metric("map.height_p95_m", "m", "lower", "95th percentile of |h - h_gt| (the error a 95 % share of scored cells stays within)", 0.004,
           qualifier="cells", version=2),
    Metric("map.height_max_abs_m", "m", "lower", "max |h - h_gt| over scored map cells", 0.05, qualifier="cells", version=2),
    Metric("map.coverage", "1", "higher", "share of known truth cells the scan sees (both shots of a pair) that the map knows",
           0.01, version=2),
    Metric("map.unseen_known_share", "1", "lower", "share of the map's known cells more than one cell from any "
           "seen cell (guessed where no camera looked; should be 0)", 0.001),
    Metric("map.outlier_share", "1", "lower", "share of scored cells with |h - h_gt| > 3 sigma stated", 0.01, version=2),
    Metric("map.coverage_2sigma", "1", "higher", "share of scored cells with |h - h_gt| <= 2 sigma (Gaussian: 0.95)",
           0.03, version=2),
    Metric("map.obstacle_recall", "1", "higher", "share of true obstacles of a size class touched by an estimate",
           0.01, qualifier="size class", version=2),
    Metric("map.obstacle_precision", "1", "higher", "share of estimated obstacles touching a true one of the class",
           0.01, qualifier="size class", version=2),
    Metric("map.free_space_false_alarm", "1", "lower", "share of truly free seen cells the map marks occupied", 0.002, version=2),
    Metric("map.time_per_pair_ms", "ms", "lower", "median fusion time per pair over the scan (its max: summary.json)", 2.0),
    Metric("sway.rmse_deg", "deg", "lower", "metrics.md: RMS of measured - true angle over measured frames", 0.05),
    Metric("sway.bias_deg", "deg", "zero", "metrics.md: mean of measured - true angle over measured frames", 0.05),
    Metric("sway.max_abs_deg", "deg", "lower", "metrics.md: max |measured - true| over measured frames", 0.2),
    Metric("sway.p95_abs_deg", "deg", "lower", "metrics.md: 95th percentile of |measured - true|", 0.1),
    Metric("sway.dropout_rate", "1", "lower", "metrics.md: share of frames with no measurement", 0.05),
    Metric("sway.latency_median_ms", "ms", "lower", "metrics.md: median latency from exposure to output", 5.0),
    Metric("sway.latency_p99_ms", "ms", "lower", "metrics.md: 99th percentile latency, exposure to output", 10.0),
    Metric("sway.lag_ms", "ms", "zero", "metrics.md: delay of measured behind true series by cross-correlation",
           5.0),
    Metric("sway.phase_lag_deg", "deg", "zero", "paper §2: phase lag 360° f_n delay at the pendulum frequency",
           2.0),
    *_sway2d_entries(),
    # closed loop (harness.loop.scores): one full-speed move and stop, the spec Froude-scaled to the rope
    Metric("loop.residual_sway_mm", "mm", "lower",
           "crane acceptance test: max hook sway from within_s after the halt to the end of the run", 0.5),
    Metric("loop.settle_time_s", "s", "lower",
           "crane acceptance test: time from the halt until the hook sway stays inside the spec band (inf: never)", 0.1),
    Metric("loop.peak_sway_deg", "deg", "lower", "crane acceptance test: max sway angle from the vertical before the halt", 0.1),
    Metric("loop.move_time_s", "s", "lower", "crane acceptance test: from the trolley's start to its halt", 0.1),
    Metric("loop.position_error_mm", "mm", "zero", "crane acceptance test: trolley x at the end of the run minus the target",
           1.0),
    Metric("loop.passed", "1", "higher",
           "crane acceptance test: 1 if settle_time_s <= the spec's within_s (mean over moves: share that meet the spec)", 0.05),
]

#: Every metric by name, in report order.
METRICS: dict[str, Metric] = {m.name: m for m in _ENTRIES}

#: The headline metrics: what the regression gate compares per condition and what the sweep report
#: judges against its operating tolerances (one list for both; every name is in the registry).
HEADLINE_METRICS: tuple[str, ...] = (
    "sway.rmse_deg", "sway.bias_deg", "sway.p95_abs_deg", "sway.max_abs_deg", "sway.dropout_rate",
    "sway.latency_median_ms",
    "marker.range_error_mean_pct", "marker.range_abs_error_mean_pct", "marker.rms_rel_error_pct",
    "marker.max_abs_rel_error_pct", "marker.coverage_2sigma", "marker.missing_count",
    "depth.abs_rel", "disparity.bad_2px_pct[nonocc]", "heightmap.rmse_m",
    "sway2d.rmse_x_deg", "sway2d.rmse_y_deg", "sway2d.bias_x_deg", "sway2d.bias_y_deg", "sway2d.dropout_rate",
)
assert len(METRICS) == len(_ENTRIES), "duplicate metric name in the registry"


def split_metric_name(name: str) -> tuple[str, str | None]:
    """``"disparity.bad_2px_pct[nonocc]"`` -> ``("disparity.bad_2px_pct", "nonocc")``."""
    if name.endswith("]") and "[" in name:
        base, q = name[:-1].split("[", 1)
        if q and "[" not in q and "]" not in q:
            return base, q
    return name, None


def get_metric(name: str) -> Metric:
    """The registry entry of ``name`` (qualified or not), or an error listing the valid names."""
    base, qualifier = split_metric_name(name)
    m = METRICS.get(base)
    if m is None:
        raise UnknownMetricError(f"unknown metric {name!r}; valid names: {', '.join(METRICS)}")
    if qualifier is not None and m.qualifier is None:
        raise UnknownMetricError(f"metric {base!r} takes no [qualifier], got {name!r}")
    return m


def metric_names() -> list[str]:
    """All registry names (unqualified), in report order."""
    return list(METRICS)


def metric_versions() -> dict[str, int]:
    """Definition version of every metric, for the provenance of a run or a baseline."""
    return {name: m.version for name, m in METRICS.items()}
