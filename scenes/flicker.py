"""Mains flicker of the hall lamps, and what one camera exposure sees of it.

Lamps on AC mains pulse at twice the mains frequency (100 Hz on 50 Hz mains, 120 Hz on 60 Hz),
because the light follows the power, which peaks on both half-waves. The model here is the first
harmonic of that pulsing, with the lamp's rated output as its mean::

    I(t) / I_mean = 1 + m cos(2 pi f t + phi)

==================  ========  =============  ===================================================
parameter           unit      range          meaning
==================  ========  =============  ===================================================
``m``               1         [0, 1]         modulation depth = IES "percent flicker" / 100 =
                                             (I_max - I_min) / (I_max + I_min)
``f``               Hz        > 0            flicker frequency: 100 or 120 for mains, other
                                             values for PWM-dimmed LED drivers
``phi``             deg       any            phase at t = 0 (spec phase plus the lamp's offset)
==================  ========  =============  ===================================================

A camera integrates the light over its exposure window [t0, t1], so a frame sees the mean of
I(t) over that window, which has a closed form (see :func:`exposure_mean`). Typical depths:
incandescent 5-15 %, fluorescent on magnetic ballasts about 30 %, metal-halide high-bays on
magnetic ballasts 40-60 %, LED with a good driver below 5 %.

A lamp on phase L2 or L3 of a three-phase supply is shifted by 120 or 240 degrees of *mains* phase,
which is 240 or 480 (= 120) degrees of the flicker waveform, since the flicker runs at twice the
mains frequency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np


@dataclass(frozen=True)
class FlickerSpec:
    """Mains flicker of all hall lamps: I(t)/I_mean = 1 + m cos(2 pi f t + phi).

    ======================  ====  =========  ==============================================
    field                   unit  range      meaning
    ======================  ====  =========  ==============================================
    ``modulation_depth``    1     [0, 1]     m; 0 switches flicker off
    ``frequency_hz``        Hz    > 0        f; 100 (50 Hz mains) or 120 (60 Hz mains)
    ``phase_deg``           deg   any        phi at t = 0 s (each lamp adds its own offset)
    ======================  ====  =========  ==============================================
    """

    modulation_depth: float = field(default=0.0, metadata={
        "unit": "1", "range": (0.0, 1.0),
        "doc": "flicker modulation depth m = (I_max - I_min) / (I_max + I_min); 0 = steady light"})
    frequency_hz: float = field(default=100.0, metadata={
        "unit": "Hz", "gt": 0.0,
        "doc": "flicker frequency: twice the mains frequency (100 Hz at 50 Hz mains, 120 Hz at 60 Hz)"})
    phase_deg: float = field(default=0.0, metadata={
        "unit": "deg", "doc": "phase of the flicker waveform at t = 0 s"})

    def __post_init__(self) -> None:
        _check_numbers(self)

    @property
    def period_s(self) -> float:
        """One flicker period [s] (10 ms at 100 Hz)."""
        return 1.0 / self.frequency_hz


def waveform(spec: FlickerSpec, t_s, *, phase_offset_deg: float = 0.0):
    """Instantaneous relative intensity I(t)/I_mean at time(s) ``t_s`` [s]; mean over a period = 1."""
    phase = math.radians(spec.phase_deg + phase_offset_deg)
    out = 1.0 + spec.modulation_depth * np.cos(2.0 * np.pi * spec.frequency_hz * np.asarray(t_s, float) + phase)
    return float(out) if np.ndim(out) == 0 else out


def exposure_mean(spec: FlickerSpec, t0_s, t1_s, *, phase_offset_deg: float = 0.0):
    """Mean relative intensity over the exposure window [t0_s, t1_s] [s]: what one frame sees.

    Integrating 1 + m cos(w t + phi) over the window and dividing by its length T = t1 - t0 gives::

        1 + m [sin(w t1 + phi) - sin(w t0 + phi)] / (w T)  =  1 + m cos(w t_mid + phi) sinc(f T)

    with w = 2 pi f, t_mid = (t0 + t1) / 2 and sinc(x) = sin(pi x) / (pi x). The second form is
    the one computed: it stays exact as T -> 0 (the instantaneous value) and is 1 for whole periods.
    Arrays broadcast, so a sequence can pass all its frames' windows at once.
    """
    t0 = np.asarray(t0_s, float)
    t1 = np.asarray(t1_s, float)
    if np.any(t1 < t0):
        raise ValueError(f"exposure window must have t1_s >= t0_s, got t0_s={t0_s}, t1_s={t1_s}")
    phase = math.radians(spec.phase_deg + phase_offset_deg)
    f = spec.frequency_hz
    mid = 0.5 * (t0 + t1)
    out = 1.0 + spec.modulation_depth * np.cos(2.0 * np.pi * f * mid + phase) * np.sinc(f * (t1 - t0))
    return float(out) if np.ndim(out) == 0 else out


def _check_numbers(spec) -> None:
    """Range checks from the fields' metadata, so a spec built in code fails as a scenario would.

    Shared by the lighting and flicker specs; the messages name ``Class.field``, its unit and the
    allowed range.
    """
    name = type(spec).__name__
    for f in fields(spec):
        value = getattr(spec, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        unit = f.metadata.get("unit", "")
        unit = f" {unit}" if unit and unit != "1" else ""
        if not math.isfinite(value):
            raise ValueError(f"{name}.{f.name} must be a finite number{unit}, got {value!r}")
        gt = f.metadata.get("gt")
        if gt is not None and not value > gt:
            raise ValueError(f"{name}.{f.name} must be > {gt}{unit}, got {value!r}")
        lo, hi = f.metadata.get("range", (None, None))
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            if hi is None:
                allowed = f">= {lo}{unit}"
            elif lo is None:
                allowed = f"<= {hi}{unit}"
            else:
                allowed = f"in [{lo}, {hi}]{unit}"
            raise ValueError(f"{name}.{f.name} must be {allowed}, got {value!r}")
