"""Workspace mapping runs: scan plans, exact truth maps (ray cast straight down), scores and the
``craneval map`` output. The fusion itself is production code: :mod:`sensors.stereo.mapping`."""
