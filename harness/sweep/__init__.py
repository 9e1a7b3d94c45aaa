"""Sweeps: the sweep spec, the executors and the results store."""
