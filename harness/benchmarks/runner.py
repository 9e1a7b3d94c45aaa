"""``craneval bench``: medians and spreads of the hot paths, as benchmarks, not timed tests.

The machines are shared and noisy, so every figure is a median with its spread (IQR, min, p99,
max) over many repetitions, and comparisons should be quoted as ratios of medians.
"""
from __future__ import annotations

import importlib
import json
import platform
import sys
from dataclasses import asdict, dataclass

import numpy as np

from harness.errors import UsageError

#: name -> (module path, default repetitions)
BENCHMARKS: dict[str, tuple[str, int]] = {
    "stereo": ("harness.benchmarks.stereo", 30),
    "sway": ("harness.benchmarks.sway", 500),
    "sway2d": ("harness.benchmarks.sway2d", 300),
    "render": ("harness.benchmarks.render", 5),
    "sequence": ("harness.benchmarks.sequence", 20),
    "objects": ("harness.benchmarks.objects", 7),
    "engine": ("harness.benchmarks.engine", 5),
    "stereo-real": ("harness.benchmarks.stereo_real", 3),
    "loop": ("harness.benchmarks.loop", 40),
    "mapping": ("harness.benchmarks.mapping", 30),
}


@dataclass(frozen=True)
class TimingStats:
    """Summary of one timing series [ms]."""

    name: str
    n: int
    median_ms: float
    mean_ms: float
    std_ms: float
    min_ms: float
    p99_ms: float
    max_ms: float
    iqr_ms: float

    @classmethod
    def of(cls, name: str, samples_ms) -> "TimingStats":
        a = np.asarray(samples_ms, dtype=float)
        if a.size == 0:
            raise ValueError(f"benchmark series {name!r} has no samples")
        q25, q50, q75, q99 = np.percentile(a, [25, 50, 75, 99])
        return cls(name, int(a.size), float(q50), float(a.mean()), float(a.std(ddof=1) if a.size > 1 else 0.0),
                   float(a.min()), float(q99), float(a.max()), float(q75 - q25))


def run_benchmarks(names: list[str] | None = None, *, repeats: int | None = None,
                   progress=print) -> list[TimingStats]:
    names = names or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise UsageError(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(BENCHMARKS)}")
    out = BenchResults()
    for name in names:
        module_path, default_repeats = BENCHMARKS[name]
        try:
            module = importlib.import_module(module_path)
        except ModuleNotFoundError as exc:
            if exc.name == module_path:
                progress(f"bench: {name}: not available yet ({module_path} missing)")
                continue
            raise
        progress(f"bench: {name} ({repeats or default_repeats} repetitions)...")
        series = module.run(repeats=repeats or default_repeats)
        out.extend(TimingStats.of(k, v) for k, v in series.items())
        out.reports.update(getattr(series, "reports", {}))  # tables beside the timings (stereo-real)
    return out


class BenchResults(list):
    """Timing stats, and per benchmark that has one a report ``{"text": ..., "data": ...}``."""

    def __init__(self) -> None:
        super().__init__()
        self.reports: dict[str, dict] = {}


def machine_description() -> dict:
    import os
    return {"python": sys.version.split()[0], "platform": platform.platform(),
            "cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine()}


def format_table(stats: list[TimingStats]) -> str:
    head = (f"{'series':44s} {'n':>5s} {'median':>9s} {'IQR':>8s} {'sigma':>8s} {'min':>8s} {'p99':>8s} "
            f"{'max':>8s}  [ms]")
    rows = [head, "-" * len(head)]
    for s in stats:
        rows.append(f"{s.name:44s} {s.n:5d} {s.median_ms:9.3f} {s.iqr_ms:8.3f} {s.std_ms:8.3f} {s.min_ms:8.3f} "
                    f"{s.p99_ms:8.3f} {s.max_ms:8.3f}")
    rows.extend(f"\n{rep['text']}" for rep in getattr(stats, "reports", {}).values())
    return "\n".join(rows)


def to_json(stats: list[TimingStats]) -> str:
    reports = {k: rep["data"] for k, rep in getattr(stats, "reports", {}).items()}
    return json.dumps({"machine": machine_description(), "series": [asdict(s) for s in stats],
                       **({"reports": reports} if reports else {})}, indent=2)
