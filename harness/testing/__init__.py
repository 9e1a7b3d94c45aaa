"""Helpers for testing the harness itself (not used by a normal run): modules with injected regressions."""
