"""``craneval bench stereo-real``: the dense matcher against plain OpenCV SGBM on real pairs.

The pairs are the dev set ``<repo>/../shared/data/stereo-dev`` (see :data:`DEV_SET`; Middlebury 2005/2006 and ETH3D; its
README and MANIFEST.json): rectified grey images with ground-truth disparity (``gt.npy``, NaN =
unknown). Each pair is matched in three conditions:

* ``clean``: the images as stored;
* ``noise``: Gaussian noise of :data:`NOISE_SIGMA_DN` on both images (seeded per pair), rounded
  and clipped to 8 bit;
* ``gain``: the right image times :data:`GAIN` plus :data:`OFFSET_DN` (rounded, clipped).

Matchers: our profiles (:data:`PROFILES`) and plain SGBM with the reference parameters
(:func:`sgbm_reference`), all with the same disparity levels: the smallest multiple of 16 above
the pair's largest true disparity plus one pixel (``disparity_range_px`` in MANIFEST.json), as a
calibrated rig would search. OpenCV runs on one thread.

Figures per pair, condition and matcher (``harness.metrics.disparity``, over pixels with known
truth): density (ETH3D coverage) [%], bad-2 over estimated pixels [%], bad-2 over the pixels that
both the matcher and SGBM estimate (and SGBM's on the same pixels) [%], total bad-2 (Middlebury
``totbad``: holes count as bad) [%], A50 (median absolute error of the estimates) [px], and CPU time
(median of ``repeats`` runs of ``time.process_time``, the matchers interleaved in one process)
[ms], each with its ratio to SGBM's. The verdict columns check the required bounds:
total bad-2 <= 0.7 x SGBM's, bad-2 on common pixels <= SGBM's, A50 <= SGBM's, CPU time <=
:data:`TIME_BOUNDS` x SGBM's (the time bound is judged on the medians over all pairs).

Run ``craneval bench stereo-real [--json] [--repeats N]`` or ``python -m harness.benchmarks.stereo_real``.
"""
from __future__ import annotations

import json
import sys
import time
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from harness.errors import UsageError
from harness.metrics.disparity import eth3d, middlebury

REPO = Path(__file__).resolve().parents[2]
#: Where the dev set is looked for: ``shared/`` beside the clone (CI's layout), then beside the
#: folder that holds the clone (a git worktree such as ``/work/wt/NAME`` next to ``/work/shared``).
DEV_SET_CANDIDATES = tuple(p / "shared" / "data" / "stereo-dev" for p in (REPO.parent, REPO.parent.parent))
DEV_SET = next((p for p in DEV_SET_CANDIDATES if p.is_dir()), DEV_SET_CANDIDATES[0])

CONDITIONS = ("clean", "noise", "gain")
NOISE_SIGMA_DN = 3.0
NOISE_SEED = 14
GAIN = 0.8
OFFSET_DN = 10.0
#: Our profiles in the benchmark, and the CPU-time bound of each as a share of SGBM's.
PROFILES = ("accurate", "fast")
TIME_BOUNDS = {"accurate": 1.5, "fast": 0.7}
TOTBAD_RATIO_MAX = 0.7
BAD_PX = 2.0


@dataclass(frozen=True)
class Pair:
    """One rectified grey pair of the dev set, its truth [px] (NaN = unknown) and the levels searched."""

    name: str
    left: np.ndarray
    right: np.ndarray
    truth: np.ndarray
    levels: int


@dataclass(frozen=True)
class Row:
    """One matcher on one pair in one condition (percentages and px as in the module docstring)."""

    pair: str
    condition: str
    matcher: str
    density_pct: float
    bad2_pct: float
    bad2_common_pct: float
    sgbm_bad2_common_pct: float
    totbad2_pct: float
    a50_px: float
    sgbm_a50_px: float
    cpu_ms: float
    totbad2_ratio: float
    a50_ratio: float
    cpu_ratio: float

    @property
    def verdicts(self) -> dict[str, bool]:
        """The per-pair bounds (the time bound is judged on medians, see :func:`time_verdicts`)."""
        return {"totbad2": self.totbad2_ratio <= TOTBAD_RATIO_MAX,
                "bad2_common": self.bad2_common_pct <= self.sgbm_bad2_common_pct,
                "a50": self.a50_px <= self.sgbm_a50_px}


def dev_set(root: Path = DEV_SET) -> Path:
    """The dev set's folder, or a :class:`UsageError` that says where it was looked for."""
    if not (root / "MANIFEST.json").is_file():
        looked = ", ".join(str(p) for p in dict.fromkeys((root, *DEV_SET_CANDIDATES)))
        raise UsageError(f"stereo dev set not found (no MANIFEST.json in {looked}): the shared/ folder "
                         f"must lie beside the repository")
    return root


def levels_for(max_disparity_px: float) -> int:
    """Disparity levels searched for a pair: the multiple of 16 above its largest disparity + 1 px."""
    return int(-(-(float(max_disparity_px) + 1.0) // 16) * 16)


def load_pairs(root: Path = DEV_SET) -> list[Pair]:
    """Every pair of the dev set, in MANIFEST order, as grey uint8 images."""
    manifest = json.loads((dev_set(root) / "MANIFEST.json").read_text())
    pairs = []
    for entry in manifest["pairs"]:
        folder = root / "pairs" / entry["name"]
        files = entry["files"]
        left = cv2.imread(str(folder / files["left"]), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(folder / files["right"]), cv2.IMREAD_GRAYSCALE)
        if left is None or right is None:
            raise UsageError(f"stereo dev set: cannot read the images of {entry['name']} in {folder}")
        truth = np.load(folder / files["gt"]).astype(np.float32)
        pairs.append(Pair(entry["name"], left, right, truth, levels_for(entry["disparity_range_px"][1])))
    return pairs


def _to_uint8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def apply_condition(condition: str, pair: Pair) -> tuple[np.ndarray, np.ndarray]:
    """The pair's images in one of :data:`CONDITIONS` (noise seeded by the pair's name)."""
    if condition == "clean":
        return pair.left, pair.right
    if condition == "noise":
        rng = np.random.default_rng([NOISE_SEED, zlib.crc32(pair.name.encode())])
        return tuple(_to_uint8(img + rng.normal(0.0, NOISE_SIGMA_DN, img.shape)) for img in (pair.left, pair.right))
    if condition == "gain":
        return pair.left, _to_uint8(pair.right.astype(np.float32) * GAIN + OFFSET_DN)
    raise UsageError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")


def sgbm_reference(left: np.ndarray, right: np.ndarray, levels: int) -> np.ndarray:
    """Plain OpenCV SGBM (the reference): 3-way, block 3, P1 72, P2 288, uniqueness 10,
    speckle 100 px / 2, disp12MaxDiff 1, OpenCV's other defaults; px, NaN = hole."""
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=levels, blockSize=3, P1=72, P2=288,
                                    disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
                                    mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = matcher.compute(left, right)
    d = raw.astype(np.float32) / 16.0
    d[raw < 0] = np.nan
    return d


def _ours(profile: str, levels: int):
    from sensors.stereo.dense import DenseMatcherSpec, match
    spec = DenseMatcherSpec(num_disparities=levels, profile=profile)
    return lambda left, right: match(left, right, spec)


def _timed(matchers: dict, left, right, repeats: int) -> tuple[dict, dict]:
    """Each matcher's output and CPU times [ms], runs interleaved so that drift hits all alike."""
    times = {k: [] for k in matchers}
    out = {}
    for _ in range(repeats):
        for k, fn in matchers.items():
            t0 = time.process_time()
            out[k] = fn(left, right)
            times[k].append((time.process_time() - t0) * 1e3)
    return out, times


def _figures(truth, est, ref) -> dict[str, float]:
    mb, e = middlebury(truth, est), eth3d(truth, est)
    common = np.isfinite(est) & np.isfinite(ref)
    has_common = bool((common & np.isfinite(truth)).any())
    nan = float("nan")
    return {"density_pct": e.coverage_pct, "bad2_pct": e.bad_pct[BAD_PX], "totbad2_pct": mb.totbad_pct[BAD_PX],
            "a50_px": mb.quantiles_px[50],
            "bad2_common_pct": eth3d(truth, est, mask=common).bad_pct[BAD_PX] if has_common else nan,
            "sgbm_bad2_common_pct": eth3d(truth, ref, mask=common).bad_pct[BAD_PX] if has_common else nan}


def _ratio(a: float, b: float) -> float:
    return a / b if b else float("nan")


def evaluate(pairs: list[Pair], *, profiles=PROFILES, conditions=CONDITIONS, repeats: int = 3,
             series: dict | None = None) -> list[Row]:
    """Rows for every pair, condition and matcher ("sgbm" first in each group).

    ``series``, when given, receives per matcher and condition the CPU time [ms] of each repetition
    summed over the pairs (``stereo_real.<matcher>.<condition>.cpu``).
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    rows = []
    try:
        for condition in conditions:
            for pair in pairs:
                left, right = apply_condition(condition, pair)
                matchers = {"sgbm": lambda a, b, n=pair.levels: sgbm_reference(a, b, n)}
                matchers.update({p: _ours(p, pair.levels) for p in profiles})
                out, samples = _timed(matchers, left, right, repeats)
                cpu = {k: float(np.median(v)) for k, v in samples.items()}
                if series is not None:
                    _add_series(series, condition, samples)
                ref = _figures(pair.truth, out["sgbm"], out["sgbm"])
                for name, est in out.items():
                    f = _figures(pair.truth, est, out["sgbm"])
                    rows.append(Row(pair.name, condition, name, cpu_ms=cpu[name], sgbm_a50_px=ref["a50_px"],
                                    totbad2_ratio=_ratio(f["totbad2_pct"], ref["totbad2_pct"]),
                                    a50_ratio=_ratio(f["a50_px"], ref["a50_px"]),
                                    cpu_ratio=_ratio(cpu[name], cpu["sgbm"]), **f))
    finally:
        cv2.setNumThreads(threads)
    return rows


def _add_series(series: dict, condition: str, samples: dict) -> None:
    """Add one pair's CPU times [ms] per repetition to the per-matcher, per-condition totals."""
    for matcher, times in samples.items():
        total = series.setdefault(f"stereo_real.{matcher}.{condition}.cpu", [0.0] * len(times))
        total[:] = [t + x for t, x in zip(total, times)]


def time_verdicts(rows: list[Row]) -> dict[str, dict[str, float | bool]]:
    """Per profile: the median CPU-time ratio to SGBM over all rows, its bound, and the verdict."""
    out = {}
    for profile, bound in TIME_BOUNDS.items():
        ratios = [r.cpu_ratio for r in rows if r.matcher == profile]
        if ratios:
            med = float(np.median(ratios))
            out[profile] = {"median_cpu_ratio": med, "max_cpu_ratio": float(np.max(ratios)), "bound": bound,
                            "ok": med <= bound}
    return out


def format_rows(rows: list[Row]) -> str:
    """The per-pair table, one line per matcher, SGBM's line first in each group."""
    head = (f"{'condition':9s} {'pair':22s} {'matcher':9s} {'dens%':>6s} {'bad2%':>6s} {'common':>13s} "
            f"{'totbad2%':>8s} {'xSGBM':>6s} {'A50px':>6s} {'xSGBM':>6s} {'cpu ms':>7s} {'xSGBM':>6s}  bounds")
    lines = [head, "-" * len(head)]
    for r in rows:
        common = f"{r.bad2_common_pct:5.2f}/{r.sgbm_bad2_common_pct:5.2f}" if r.matcher != "sgbm" else ""
        marks = "" if r.matcher == "sgbm" else " ".join(
            f"{k}:{'ok' if v else 'FAIL'}" for k, v in r.verdicts.items())
        lines.append(f"{r.condition:9s} {r.pair[:22]:22s} {r.matcher:9s} {r.density_pct:6.1f} {r.bad2_pct:6.2f} "
                     f"{common:>13s} {r.totbad2_pct:8.2f} {r.totbad2_ratio:6.2f} {r.a50_px:6.3f} {r.a50_ratio:6.2f} "
                     f"{r.cpu_ms:7.1f} {r.cpu_ratio:6.2f}  {marks}")
    lines.append("common = bad-2 % over the pixels both this matcher and SGBM estimate: ours/SGBM's")
    for profile, v in time_verdicts(rows).items():
        fails = sum(not all(r.verdicts.values()) for r in rows if r.matcher == profile)
        n = sum(r.matcher == profile for r in rows)
        lines.append(f"{profile}: CPU time median {v['median_cpu_ratio']:.2f} x SGBM (max {v['max_cpu_ratio']:.2f}, "
                     f"bound {v['bound']:.2f}: {'ok' if v['ok'] else 'FAIL'}); per-pair bounds met on "
                     f"{n - fails} of {n} pair-conditions")
    return "\n".join(lines)


class SeriesWithReport(dict):
    """Timing series [ms] for :mod:`harness.bench`, with the quality table riding along."""

    def __init__(self, series: dict, text: str, data: dict) -> None:
        super().__init__(series)
        self.reports = {"stereo-real": {"text": text, "data": data}}


def run(*, repeats: int) -> SeriesWithReport:
    """``craneval bench stereo-real``: CPU-time series per matcher, condition and pair, and the table."""
    series: dict[str, list[float]] = {}
    rows = evaluate(load_pairs(), repeats=repeats, series=series)
    data = {"rows": [dict(asdict(r), verdicts=r.verdicts) for r in rows], "time": time_verdicts(rows),
            "noise_sigma_dn": NOISE_SIGMA_DN, "noise_seed": NOISE_SEED, "gain": GAIN, "offset_dn": OFFSET_DN}
    return SeriesWithReport(series, format_rows(rows), data)


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    res = run(repeats=args.repeats)
    rep = res.reports["stereo-real"]
    print(json.dumps(rep["data"], indent=1) if args.json else rep["text"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
