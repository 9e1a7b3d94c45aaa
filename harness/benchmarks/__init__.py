"""Benchmarks for ``craneval bench``.

Each module here defines ``run(*, repeats: int) -> dict[str, list[float]]``: named series of
timings in milliseconds (one sample per repetition), e.g. ``{"sway.refined.total": [...]}``.
Register a module in :data:`harness.benchmarks.runner.BENCHMARKS`.
"""
from __future__ import annotations

import contextlib


@contextlib.contextmanager
def one_opencv_thread():
    """OpenCV on one thread inside the block (one core's figures), the earlier count restored after."""
    import cv2
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(threads)
