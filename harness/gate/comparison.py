"""The statistical regression gate: is a candidate run worse than the baseline, metric by metric?

Inputs are per-seed samples ``{condition_id: {metric_name: [value per seed]}}``, per-condition
"no measurement" counts and provenance, for the baseline and for the candidate (:class:`RunSamples`).
Each (condition, metric) pair is one :class:`Comparison`, marked

* ``worse`` — significantly worse after Holm's correction over the whole suite **and** worse by
  more than the metric's own threshold (difference of medians, in the metric's unit);
* ``newly failing`` — more "no measurement" than the baseline, by more than
  ``GateConfig.newly_failing_rate`` (a share): either the condition's counts or the seeds that
  gave no value for the metric;
* ``better`` — the same two conditions in the other direction (informational);
* ``not significant`` — neither;
* ``not comparable`` — the metric's definition version, the module under test that produces it,
  or the condition's scenario hash changed; the metric or condition is missing on one side; or
  fewer than ``GateConfig.min_samples`` finite values on a side;
* ``not measured`` — neither side has a single value of the metric for the condition (a metric
  the suite does not produce there, e.g. depth metrics without a depth module): nothing to judge,
  and nothing that the candidate lost.

The verdict (:attr:`GateResult.exit_code`) is 1 on any ``worse`` or ``newly failing``; otherwise 2
when any comparison is ``not comparable`` or there is none at all (nothing, or not everything,
was compared: a gate that judged nothing must not pass — regenerate the baseline or run the
suite it was made from); else 0.

Why the test is chosen as it is (the design)
--------------------------------------------
A gate must both fail on a real regression with the 5 fresh seeds a CI run affords, and stay
quiet on noise across hundreds of comparisons. Two facts decide the test:

1. **Rank tests have a floor.** The exact one-sided Mann–Whitney U test of ``n_c`` candidate
   against ``n_b`` baseline seeds cannot give a p-value below ``1 / C(n_c + n_b, n_c)``, reached
   when every candidate seed is worse than every baseline seed: 1/252 = 0.004 for 5 vs 5,
   1/3003 = 3.3e-4 for 5 vs 10, 5.4e-6 for 10 vs 10 (:func:`mannwhitney_floor`). Holm's first
   step needs ``p <= α/m`` for ``m`` comparisons; at α = 0.05 that is 1.25e-4 for m = 400. So with
   5 vs 5 Mann–Whitney can never fail a suite of more than 12 comparisons, with 5 vs 10 never one of
   more than 150: a gate that cannot fail. No distribution-free test escapes this: the floor is
   the probability of the most extreme ordering under exchangeable seeds.
2. **Baseline seeds are cheap, fresh seeds are not.** The baseline is made once
   (``--update-baseline``); every CI run pays for its seeds. The floor falls fast with ``n_b``:
   with 5 fresh seeds, 13 baseline seeds make the exact test usable for m = 400, 16 for m = 1000
   (:func:`min_baseline_seeds`).

Hence, per comparison (``GateConfig.test = "auto"``):

* **exact one-sided Mann–Whitney U** (:func:`scipy.stats.mannwhitneyu`, ``method="exact"``; ties
  get the untied null distribution, which is conservative) when its floor is at most ``α / m`` —
  it can pass even Holm's strictest step, and its false-alarm control needs no assumption;
* otherwise, **the percentile bootstrap of the difference of medians**, computed exactly (the
  limit of infinitely many resamples, from the multinomial law of a resample's order statistics —
  no Monte Carlo, so no seed and no resolution floor): ``p = P*(median(c*) - median(b*) <= 0)``.
  Its p-value is not bounded by the rank floor, so the gate keeps its power with 5 vs 10 seeds; the
  price is that at such sizes the bootstrap is anti-conservative on its own: it treats (near-)
  complete separation as conclusive, which chance produces more often than α/m. The effect
  threshold then carries the false-alarm protection. Measured on synthetic suites (seed noise
  normal, ``tests/harness/test_gate.py`` run as a script, 200 repetitions, α = 0.05):

  =========================================  ===============  =================
  unchanged suite, 5 fresh vs 10 baseline      m = 100 (exact)   m = 200 (bootstrap)
  =========================================  ===============  =================
  every threshold 0 (significance alone)       4.0 % failing     18.5 % failing
  thresholds at 2 seed σ                       0 %               0.5 %
  thresholds at 2.5 or 3 seed σ                0 %               0 %
  =========================================  ===============  =================

  With 10 fresh seeds the exact test is used up to m = 9000 and no unchanged suite failed. Power,
  5 fresh seeds, thresholds at 3 seed σ: a regression of 2 thresholds was marked worse in every
  one of 200 injected comparisons in both regimes (1.5 thresholds: 92 % exact, 97 % bootstrap).
  Comparisons whose threshold is within ``NOISE_FACTOR`` robust seed σ of the baseline are listed
  in the report, and so is the baseline size that would restore the exact test.

Holm's step-down correction runs over every comparison that reached a test (``m``), separately for
the worse and the better direction, at family-wise level ``GateConfig.alpha``. For ``better ==
"zero"`` metrics (signed errors such as a bias) the gate compares ``|x|``.

Baseline file: JSON with ``format_version`` (:data:`FORMAT_VERSION`), ``kind``, provenance (who,
when, commit, seeds, metric definition versions, module identities, scenario hashes) and per
condition the per-metric samples (``null`` for a seed without a value) and the no-measurement
counts. Reading checks everything and lists every problem at once (:class:`BaselineError`);
writing is atomic (temporary file + ``os.replace``).
"""
from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from harness.errors import HarnessError
from harness.gate.stats import holm, mannwhitney_floor, median, p_greater, robust_sigma
from harness.metrics import UnknownMetricError, get_metric, metric_versions

#: Metric name of the per-condition "no measurement" comparison.
NO_MEASUREMENT = "no_measurement"

STATUSES = ("worse", "newly failing", "better", "not significant", "not comparable", "not measured")

TESTS = ("auto", "mannwhitney", "bootstrap")

#: A threshold below this many robust seed σ (1.4826 MAD of the baseline) is "within seed noise".
NOISE_FACTOR = 2.0

_FAILING = ("worse", "newly failing")


class GateInputError(HarnessError, ValueError):
    """Samples, counts or options handed to the gate that it cannot judge; lists every problem."""


@dataclass(frozen=True)
class Provenance:
    """Where a run's numbers come from: what makes two runs comparable, and who made them.

    ===============  ==============================================================================
    field            meaning
    ===============  ==============================================================================
    metric_versions  metric name -> definition version (default: this craneval's registry)
    modules          role (``"stereo"``, ``"sway"``) -> identity of the module under test: its import
                     path and mode (``"sensors.stereo:StereoSensor[refined]"``), *not* its code
                     version — a change of code is what the gate is for
    scenarios        condition id -> hash of the resolved scenario specification
    seeds            the seeds the samples come from
    created_by       user name
    created_at       ISO 8601 time, UTC
    commit           git commit of the code that made the run
    render_code      digest of the code that rendered the run's images
                     (:func:`harness.provenance.render_code_digest`; part of each scenario hash)
    ===============  ==============================================================================
    """

    metric_versions: Mapping[str, int] = field(default_factory=metric_versions)
    modules: Mapping[str, str] = field(default_factory=dict)
    scenarios: Mapping[str, str] = field(default_factory=dict)
    seeds: tuple[int, ...] = ()
    created_by: str = ""
    created_at: str = ""
    commit: str = ""
    render_code: str = ""

    @classmethod
    def now(cls, **kwargs) -> "Provenance":
        """Provenance stamped with the current user and UTC time (other fields as given)."""
        from harness.provenance import user_name
        kwargs.setdefault("created_by", user_name())
        kwargs.setdefault("created_at", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
        return cls(**kwargs)


@dataclass(frozen=True)
class NoMeasurementCount:
    """How many attempts of a condition gave no measurement (``count``) out of ``total``."""

    count: int
    total: int

    @property
    def rate(self) -> float:
        return self.count / self.total if self.total else 0.0


@dataclass(frozen=True)
class RunSamples:
    """One run as the gate sees it: per-seed metric values, no-measurement counts, provenance.

    ``samples[condition_id][metric_name]`` is a sequence of values, one per seed; NaN (or None)
    for a seed that gave no value. ``no_measurement[condition_id]`` counts the attempts (tasks,
    frames, markers: the caller's choice, the same in both runs) that gave no measurement.
    """

    samples: Mapping[str, Mapping[str, Sequence[float]]]
    no_measurement: Mapping[str, NoMeasurementCount] = field(default_factory=dict)
    provenance: Provenance = field(default_factory=Provenance)


@dataclass(frozen=True)
class GateConfig:
    """How the gate decides.

    ====================  =====  ===============================================================
    field                 unit   meaning
    ====================  =====  ===============================================================
    alpha                 1      family-wise false-alarm level of Holm's correction
    test                  -      ``"auto"`` (see the module docstring), ``"mannwhitney"``,
                                 ``"bootstrap"``
    min_samples           1      fewest finite values per side for a comparison
    newly_failing_rate    1      rise in the no-measurement share that counts as newly failing
    thresholds            unit   per-metric overrides of the registry threshold, by qualified
                                 (``a.b[c]``) or base name; the qualified name wins
    ====================  =====  ===============================================================
    """

    alpha: float = 0.05
    test: str = "auto"
    min_samples: int = 3
    newly_failing_rate: float = 0.1
    thresholds: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problems = []
        if not (0 < self.alpha < 1):
            problems.append(f"alpha must be in (0, 1), got {self.alpha!r}")
        if self.test not in TESTS:
            problems.append(f"test must be one of {', '.join(TESTS)}, got {self.test!r}")
        if not (isinstance(self.min_samples, int) and self.min_samples >= 2):
            problems.append(f"min_samples must be an integer >= 2, got {self.min_samples!r}")
        if not (0 <= self.newly_failing_rate < 1):
            problems.append(f"newly_failing_rate must be a share in [0, 1), got {self.newly_failing_rate!r}")
        for name, value in self.thresholds.items():
            try:
                get_metric(name)
            except UnknownMetricError as e:
                problems.append(f"thresholds: {e}")
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                problems.append(f"thresholds[{name!r}] must be a number >= 0 in the metric's unit, got {value!r}")
        if problems:
            raise GateInputError("; ".join(problems))

    def threshold_for(self, name: str) -> float:
        from harness.metrics import split_metric_name
        base, _ = split_metric_name(name)
        if name in self.thresholds:
            return float(self.thresholds[name])
        if base in self.thresholds:
            return float(self.thresholds[base])
        return get_metric(name).threshold


def min_baseline_seeds(n_candidate: int, n_tests: int, *, alpha: float = 0.05, limit: int = 10_000) -> int:
    """Fewest baseline seeds that let exact Mann–Whitney pass Holm's first step over ``n_tests``."""
    level = alpha / max(n_tests, 1)
    for n_b in range(1, limit + 1):
        if mannwhitney_floor(n_candidate, n_b) <= level:
            return n_b
    raise GateInputError(f"no baseline up to {limit} seeds reaches α/m = {level:.3g} with {n_candidate} fresh seeds")


@dataclass(frozen=True)
class Comparison:
    """One (condition, metric) judgement.

    Medians are of the raw values in the metric's unit; ``delta_worse`` is the difference of
    medians oriented so that positive = worse (for ``better == "zero"``: of ``|x|``). For the
    no-measurement comparison the medians are the two rates and ``delta_worse`` their difference.
    ``p_worse_holm`` / ``p_better_holm`` are Holm-adjusted; NaN where no test ran.
    """

    condition_id: str
    metric: str
    unit: str
    better: str
    status: str
    reason: str
    baseline_median: float = math.nan
    candidate_median: float = math.nan
    delta_worse: float = math.nan
    threshold: float = math.nan
    n_baseline: int = 0
    n_candidate: int = 0
    missing_baseline: int = 0
    missing_candidate: int = 0
    test: str = ""
    p_worse: float = math.nan
    p_worse_holm: float = math.nan
    p_better: float = math.nan
    p_better_holm: float = math.nan
    p_floor: float = math.nan
    seed_sigma: float = math.nan

    @property
    def failing(self) -> bool:
        return self.status in _FAILING

    @property
    def threshold_within_noise(self) -> bool:
        """The threshold is below ``NOISE_FACTOR`` robust seed σ: a false alarm is then less unlikely."""
        return bool(math.isfinite(self.seed_sigma) and self.threshold < NOISE_FACTOR * self.seed_sigma)


@dataclass(frozen=True)
class GateResult:
    """Every comparison of the suite and the verdict; render with :func:`render_markdown` / :func:`render_junit`."""

    comparisons: tuple[Comparison, ...]
    alpha: float
    n_tests: int
    notes: tuple[str, ...] = ()
    baseline_provenance: Provenance | None = None
    candidate_provenance: Provenance | None = None

    @property
    def n_judgeable(self) -> int:
        """Comparisons the suite asks for: all but the ``not measured`` ones."""
        return sum(c.status != "not measured" for c in self.comparisons)

    @property
    def n_compared(self) -> int:
        """Comparisons actually judged: neither ``not comparable`` nor ``not measured``."""
        return sum(c.status not in ("not comparable", "not measured") for c in self.comparisons)

    @property
    def complete(self) -> bool:
        """Every comparison the suite asks for was judged, and there was at least one."""
        return self.n_judgeable > 0 and self.n_compared == self.n_judgeable

    @property
    def exit_code(self) -> int:
        """1 when any comparison is worse or newly failing; else 2 when not everything (or nothing)
        was compared (:attr:`complete`); else 0."""
        if any(c.failing for c in self.comparisons):
            return 1
        return 0 if self.complete else 2

    @property
    def verdict(self) -> str:
        """``FAIL``, ``NOT COMPARABLE`` or ``PASS``, as :attr:`exit_code` decides."""
        return {0: "PASS", 1: "FAIL", 2: "NOT COMPARABLE"}[self.exit_code]

    @property
    def compared_text(self) -> str:
        """``compared k of n`` (the ``not measured`` ones left out of n)."""
        return f"compared {self.n_compared} of {self.n_judgeable}"

    @property
    def counts(self) -> dict[str, int]:
        out = dict.fromkeys(STATUSES, 0)
        for c in self.comparisons:
            out[c.status] += 1
        return out

    @property
    def failures(self) -> list[Comparison]:
        return [c for c in self.comparisons if c.failing]


def as_floats(values) -> np.ndarray:
    return np.array([math.nan if v is None else float(v) for v in values], dtype=float)


def check_run(run: RunSamples, label: str) -> None:
    problems = []
    if not isinstance(run.samples, Mapping):
        raise GateInputError(f"{label}.samples must map condition ids to {{metric: [values]}}")
    for cond, metrics in run.samples.items():
        if not isinstance(metrics, Mapping):
            problems.append(f"{label}.samples[{cond!r}] must map metric names to value lists")
            continue
        for name, values in metrics.items():
            if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
                problems.append(f"{label}.samples[{cond!r}][{name!r}] must be a list of values per seed")
                continue
            try:
                as_floats(values)
            except (TypeError, ValueError):
                problems.append(f"{label}.samples[{cond!r}][{name!r}] holds a value that is not a number")
    for cond, nm in run.no_measurement.items():
        if not (isinstance(nm, NoMeasurementCount) and 0 <= nm.count <= nm.total):
            problems.append(f"{label}.no_measurement[{cond!r}] must be a NoMeasurementCount with "
                            f"0 <= count <= total, got {nm!r}")
    if problems:
        raise GateInputError(f"{len(problems)} problem(s): " + "; ".join(problems))


def _orient(values: np.ndarray, better: str) -> np.ndarray:
    """Badness: larger = worse."""
    if better == "zero":
        return np.abs(values)
    return -values if better == "higher" else values


def _provenance_problem(metric_name: str, bp: Provenance, cp: Provenance) -> str | None:
    m = get_metric(metric_name)
    vb, vc = bp.metric_versions.get(m.name), cp.metric_versions.get(m.name)
    if vb is None or vc is None or vb != vc:
        return f"definition version of {m.name} changed ({vb} -> {vc})"
    ib, ic = bp.modules.get(m.module), cp.modules.get(m.module)
    if ib != ic:
        return f"{m.module} module changed ({ib} -> {ic})"
    return None


def _scenario_problem(cond: str, bp: Provenance, cp: Provenance) -> str | None:
    hb, hc = bp.scenarios.get(cond), cp.scenarios.get(cond)
    if hb != hc:
        if bp.render_code != cp.render_code:
            return (f"the render code changed ({bp.render_code[:12] or 'unrecorded'} -> {cp.render_code[:12]}): "
                    f"renders differ; update the baseline with --update-baseline")
        return f"scenario of the condition changed ({hb} -> {hc})"
    return None


@dataclass
class _Pending:
    """A comparison that reached the statistical test (filled in two passes)."""

    base: dict
    cand: np.ndarray
    base_vals: np.ndarray
    p_worse: float = math.nan
    p_better: float = math.nan
    test: str = ""
    floor: float = math.nan


def compare(baseline: RunSamples, candidate: RunSamples, *, config: GateConfig | None = None) -> GateResult:
    """Judge ``candidate`` against ``baseline``, every metric of every condition (see the module docstring)."""
    config = config or GateConfig()
    check_run(baseline, "baseline")
    check_run(candidate, "candidate")
    bp, cp = baseline.provenance, candidate.provenance
    done: list[Comparison | _Pending] = []
    notes: list[str] = []
    if not bp.scenarios and not cp.scenarios:
        notes.append("no scenario hashes in either run: conditions are assumed unchanged")

    conditions = list(dict.fromkeys([*baseline.samples, *candidate.samples]))
    for cond in conditions:
        b_metrics = baseline.samples.get(cond, {})
        c_metrics = candidate.samples.get(cond, {})
        scen = _scenario_problem(cond, bp, cp)
        done.extend(_no_measurement_comparison(cond, baseline, candidate, config, scen))
        for name in dict.fromkeys([*b_metrics, *c_metrics]):
            done.append(_metric_comparison(cond, name, b_metrics, c_metrics, bp, cp, config, scen))

    pending = [p for p in done if isinstance(p, _Pending)]
    m = len(pending)
    tests_used = {"mannwhitney": 0, "bootstrap": 0}
    groups: dict[tuple[str, int, int], list[_Pending]] = {}
    for p in pending:
        p.floor = mannwhitney_floor(p.cand.size, p.base_vals.size)
        if config.test == "auto":
            p.test = "mannwhitney" if p.floor <= config.alpha / m else "bootstrap"
        else:
            p.test = config.test
        tests_used[p.test] += 1
        groups.setdefault((p.test, p.cand.size, p.base_vals.size), []).append(p)
    for (test, _, _), members in groups.items():
        c = np.stack([p.cand for p in members])
        b = np.stack([p.base_vals for p in members])
        for p, pw, pb in zip(members, p_greater(c, b, test), p_greater(b, c, test)):
            p.p_worse, p.p_better = float(pw), float(pb)
    adj_worse = holm([p.p_worse for p in pending])
    adj_better = holm([p.p_better for p in pending])
    judged = {id(p): _judge(p, aw, ab, config.alpha) for p, aw, ab in zip(pending, adj_worse, adj_better)}
    comparisons = tuple(judged[id(c)] if isinstance(c, _Pending) else c for c in done)

    if m:
        notes.append(f"Holm over m = {m} comparisons at α = {config.alpha:g} (α/m = {config.alpha / m:.3g}); "
                     f"Mann–Whitney U (exact, one-sided) for {tests_used['mannwhitney']}, "
                     f"exact bootstrap of the median shift for {tests_used['bootstrap']}")
    boot = [p for p in pending if p.test == "bootstrap"]
    if boot and config.test == "auto":
        n_c = min(p.cand.size for p in boot)
        n_b = min(p.base_vals.size for p in boot)
        need = min_baseline_seeds(n_c, m, alpha=config.alpha)
        notes.append(f"Mann–Whitney cannot reach α/m = {config.alpha / m:.3g} with {n_c} vs {n_b} seeds "
                     f"(floor {mannwhitney_floor(n_c, n_b):.3g}); the bootstrap was used, and the metric "
                     f"thresholds carry the false-alarm protection. A baseline of >= {need} seeds "
                     f"makes the exact test usable for this suite")
    noisy = [c for c in comparisons if c.threshold_within_noise]
    if noisy:
        names = ", ".join(f"{c.condition_id}/{c.metric}" for c in noisy[:10])
        more = f" and {len(noisy) - 10} more" if len(noisy) > 10 else ""
        notes.append(f"{len(noisy)} threshold(s) lie within {NOISE_FACTOR:g} seed σ of the baseline, where "
                     f"noise can pass them: {names}{more}")
    return GateResult(comparisons=comparisons, alpha=config.alpha, n_tests=m, notes=tuple(notes),
                      baseline_provenance=bp, candidate_provenance=cp)


def _no_measurement_comparison(cond, baseline, candidate, config, scen) -> list[Comparison]:
    nb, nc = baseline.no_measurement.get(cond), candidate.no_measurement.get(cond)
    if nb is None or nc is None:
        return []
    common = dict(condition_id=cond, metric=NO_MEASUREMENT, unit="1", better="lower",
                  baseline_median=nb.rate, candidate_median=nc.rate, delta_worse=nc.rate - nb.rate,
                  threshold=config.newly_failing_rate, n_baseline=nb.total, n_candidate=nc.total,
                  missing_baseline=nb.count, missing_candidate=nc.count)
    if scen:
        return [Comparison(status="not comparable", reason=scen, **common)]
    what = f"no measurement in {nc.count} of {nc.total} vs {nb.count} of {nb.total}"
    if nc.rate - nb.rate > config.newly_failing_rate:
        return [Comparison(status="newly failing", reason=what, **common)]
    if nb.rate - nc.rate > config.newly_failing_rate:
        return [Comparison(status="better", reason=what, **common)]
    return [Comparison(status="not significant", reason=what, **common)]


def _metric_comparison(cond, name, b_metrics, c_metrics, bp, cp, config, scen):
    try:
        metric = get_metric(name)
    except UnknownMetricError:
        return Comparison(cond, name, "", "", "not comparable",
                          f"{name!r} is not in this craneval's metric registry (removed or renamed)")
    common = dict(condition_id=cond, metric=name, unit=metric.unit, better=metric.better)
    if name not in b_metrics or name not in c_metrics:
        side = "baseline" if name not in b_metrics else "candidate"
        return Comparison(status="not comparable", reason=f"not in the {side}", **common)
    problem = scen or _provenance_problem(name, bp, cp)
    threshold = config.threshold_for(name)
    b_all, c_all = as_floats(b_metrics[name]), as_floats(c_metrics[name])
    b, c = b_all[np.isfinite(b_all)], c_all[np.isfinite(c_all)]
    common.update(threshold=threshold, n_baseline=int(b.size), n_candidate=int(c.size),
                  missing_baseline=int(b_all.size - b.size), missing_candidate=int(c_all.size - c.size),
                  baseline_median=median(b), candidate_median=median(c))
    if problem:
        return Comparison(status="not comparable", reason=problem, **common)
    share_b = (b_all.size - b.size) / b_all.size if b_all.size else 0.0
    share_c = (c_all.size - c.size) / c_all.size if c_all.size else 0.0
    if share_c - share_b > config.newly_failing_rate:
        return Comparison(status="newly failing",
                          reason=f"no value in {c_all.size - c.size} of {c_all.size} candidate seeds vs "
                                 f"{b_all.size - b.size} of {b_all.size}", **common)
    if b.size == 0 and c.size == 0:
        return Comparison(status="not measured", reason="no value on either side", **common)
    if min(b.size, c.size) < config.min_samples:
        return Comparison(status="not comparable",
                          reason=f"too few values ({c.size} candidate, {b.size} baseline; "
                                 f"need {config.min_samples} each)", **common)
    ob, oc = _orient(b, metric.better), _orient(c, metric.better)
    # the noise figure is the spread of the values themselves (for "zero" metrics |x| would fold it)
    common.update(delta_worse=median(oc) - median(ob), seed_sigma=robust_sigma(b))
    return _Pending(base=common, cand=oc, base_vals=ob)


def _judge(p: _Pending, p_worse_holm: float, p_better_holm: float, alpha: float) -> Comparison:
    d, thr = p.base["delta_worse"], p.base["threshold"]
    u = "" if p.base["unit"] == "1" else f" {p.base['unit']}"
    stats = dict(test=p.test, p_worse=p.p_worse, p_worse_holm=float(p_worse_holm), p_better=p.p_better,
                 p_better_holm=float(p_better_holm), p_floor=p.floor)
    if p_worse_holm <= alpha and d > thr:
        status, reason = "worse", f"worse by {d:.4g} > {thr:g}{u}, Holm p = {p_worse_holm:.3g}"
    elif p_better_holm <= alpha and -d > thr:
        status, reason = "better", f"better by {-d:.4g} > {thr:g}{u}, Holm p = {p_better_holm:.3g}"
    else:
        status = "not significant"
        sig = min(p_worse_holm, p_better_holm) <= alpha
        reason = ("significant, but within the threshold" if sig else
                  "beyond the threshold, but not significant" if abs(d) > thr else "no change beyond noise")
    return Comparison(status=status, reason=reason, **p.base, **stats)
