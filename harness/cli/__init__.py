"""The ``craneval`` command line: argparse and printing, one module per command group."""
from harness.cli.main import main

__all__ = ["main"]
