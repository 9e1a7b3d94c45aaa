"""Benchmarks for ``craneval bench``.

Each module here defines ``run(*, repeats: int) -> dict[str, list[float]]``: named series of
timings in milliseconds (one sample per repetition), e.g. ``{"sway.refined.total": [...]}``.
Register a module in :data:`harness.benchmarks.runner.BENCHMARKS`.
"""
