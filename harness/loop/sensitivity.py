"""How much sensor error a move tolerates: the largest latency, noise and dropout rate still meeting the spec.

Each error is studied alone, on the truth sensor through one wrapper of :mod:`harness.loop.run`
(so the figure is the controller's tolerance, not a particular module's), over :data:`SEEDS`
(noise and dropouts are random: a level passes only if the move passes with every seed):

============================  ====  ==============================================================
error                         unit  sensor
============================  ====  ==============================================================
``latency_unknown_s``         s     readings delayed, stamped on arrival (the controller cannot tell)
``latency_known_s``           s     readings delayed, stamped at exposure (the estimator predicts)
``noise_sigma_deg``           deg   white Gaussian noise on every reading
``dropout_fraction``          1     a random share of frames gives no measurement
============================  ====  ==============================================================

Search: bisection on [0, ``hi``] for the boundary between passing and failing, to ``tol``,
assuming that more error never helps (checked only at the ends: 0 must pass, else the move itself
fails and the answer is NaN; if ``hi`` passes the answer is ``hi``, reported as "at least").
A non-monotone pass/fail curve (a limit cycle that happens to end inside the band) would make the
answer one of its boundaries, not necessarily the smallest: the study reports what it checked.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from harness.loop.run import run_loop, truth_sensor, with_dropouts, with_latency, with_noise
from harness.loop.scores import score_loop

__all__ = ["SEEDS", "ERRORS", "Tolerance", "largest_passing", "sensitivity"]

#: Seeds of the random errors; a level passes when every seed's move passes.
SEEDS = (0, 1, 2)

#: error -> (make the sensor from (level, seed), upper end of the search, tolerance (the error's
#: unit), whether it is random: a deterministic error is run with the first seed only).
ERRORS = {
    "latency_unknown_s": (lambda v, s: with_latency(truth_sensor(), v, stamped_at="arrival"), 1.0, 0.005, False),
    "latency_known_s": (lambda v, s: with_latency(truth_sensor(), v), 1.5, 0.01, False),
    "noise_sigma_deg": (lambda v, s: with_noise(truth_sensor(), v, 1000 + s), 2.0, 0.005, True),
    "dropout_fraction": (lambda v, s: with_dropouts(truth_sensor(), v, 2000 + s), 0.99, 0.01, True),
}


@dataclass(frozen=True)
class Tolerance:
    """The largest error level that met the spec (``at_least``: the search's upper end passed)."""

    error: str
    largest_passing: float
    at_least: bool
    first_failing: float          # the smallest level seen to fail (inf when none did)
    runs: int                     # loop runs the search took


def _passes(spec, acceptance, make, level: float, seeds) -> bool:
    return all(score_loop(run_loop(spec, make(level, s)), acceptance).passed for s in seeds)


def largest_passing(spec, acceptance, error: str, *, seeds=SEEDS) -> Tolerance:
    """Bisect the largest level of ``error`` (:data:`ERRORS`) at which ``spec``'s move meets ``acceptance``."""
    if error not in ERRORS:
        raise ValueError(f"error = {error!r}; expected one of {', '.join(ERRORS)}")
    make, hi, tol, random = ERRORS[error]
    seeds = tuple(seeds) if random else tuple(seeds)[:1]
    if not _passes(spec, acceptance, make, 0.0, seeds):
        return Tolerance(error, math.nan, False, 0.0, len(seeds))
    runs = 2 * len(seeds)
    if _passes(spec, acceptance, make, hi, seeds):
        return Tolerance(error, hi, True, math.inf, runs)
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        runs += len(seeds)
        if _passes(spec, acceptance, make, mid, seeds):
            lo = mid
        else:
            hi = mid
    return Tolerance(error, lo, False, hi, runs)


def sensitivity(spec, acceptance, errors=tuple(ERRORS), *, seeds=SEEDS) -> dict[str, Tolerance]:
    """:func:`largest_passing` of each error in ``errors``."""
    return {e: largest_passing(spec, acceptance, e, seeds=seeds) for e in errors}
