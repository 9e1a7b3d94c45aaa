"""What ``craneval CMD --help`` says beyond the options: each command's description and exit codes.

In one table so that every command has both (``gate``, ``results``, ``report``, ``doctor``
and ``bench`` had no description, no command listed its exit codes). A command module that sets its
own ``description=`` or ``epilog=`` keeps it.
"""
from __future__ import annotations

import argparse

#: What each command is for, in the words of its ``--help``.
DESCRIPTIONS: dict[str, str] = {
    "doctor": "Show which renderer backend this machine gets (llvm_ad_rgb with libLLVM >= 17, else "
              "scalar_rgb), where libLLVM is, the versions of Mitsuba, Dr.Jit, OpenCV and NumPy, and the "
              "renderer's thread count.",
    "render": "Render one scenario (a TOML file over the paper-lab preset, plus -s overrides) into the "
              "dataset layout: stereo views with exact truth, a sway still, camera images, manifest.json. "
              "The directory appears only when complete.",
    "adequacy": "Is the path tracer's noise small against the cameras' own noise? Renders each camera "
                "twice with different seeds and compares the render noise with the EMVA 1288 sensor noise.",
    "bench": "Time the hot paths (matching, sway steps, rendering) and print medians with their spread "
             "(IQR, min, p99, max) in ms; compare medians of one machine and one process only.",
    "sweep": "Run a sweep file: expand its axes and seeds into tasks, validate every one, render each "
             "distinct scene once (cached), run the modules under test, score them, and store a row per "
             "task in DIR/results.parquet, then write DIR/index.html. Killed runs continue with --resume.",
    "results": "Print a summary table of a sweep's results (mean and 95 % interval of each headline "
               "metric, optionally per value of a swept key) and export every row as CSV.",
    "paper": "Reproduce Tab. 2, Fig. 4/5, Fig. 7 and Tab. 3 of the paper in the synthetic hall, in both "
             "the paper's and the refined mode; writes DIR/index.html, DIR/summary.json and the rendered inputs.",
    "evaluate": "Score the modules under test on any scenario: render its stereo pairs (several trolley "
                "offsets and seeds) and a sway sequence, run the modules on the DN images, score markers, "
                "dense depth, height map and sway against the truth; writes DIR/summary.json, DIR/index.html, "
                "the error plots and the images the modules saw. The directory appears only when complete.",
    "gate": "Regression gate: run the fixed suite (or judge a finished sweep with --from-results) and "
            "compare its headline metrics with a baseline, seed distribution against seed distribution "
            "(significance and effect size). --update-baseline writes the baseline instead.",
    "loop": "One closed-loop anti-sway move: the sway camera's view of the current crane state rendered at "
            "each sensor frame, read by the module under test, handed to the controller after its latency; "
            "beside it the perfect sensor and the shaper alone. Writes DIR/summary.json, CSVs and "
            "DIR/index.html; the move's pass or fail against the spec is in summary.json, not the exit code.",
    "map": "Map the hall floor as a crane would: a raster (or list) of stops from the scenario's [map] "
           "section, a stereo pair at each with the encoder counts, fused into one height and obstacle map "
           "and scored against the exact truth map (ray cast down); writes DIR/index.html, DIR/summary.json "
           "and the maps. The directory appears only when complete.",
    "report": "(Re)write a sweep's report, DIR/index.html with its figures in DIR/report/, from the "
              "results on disk (the failure gallery re-senses cached renders).",
}

#: Exit codes every command shares.
USAGE_ERROR = "usage error: bad input file, option or output path; one line on stderr, nothing written"
INTERRUPTED = "interrupted (Ctrl-C)"

#: Per command: its exit codes besides the shared 2 and 130.
EXIT_CODES: dict[str, dict[int, str]] = {
    "doctor": {0: "a backend renders", 2: "nothing can render (the reason is printed)"},
    "sweep": {0: "every task ok",
              1: "some tasks failed (timed out included); their results are recorded and the report says "
                 "so at the top; --resume --retry-failed runs them again",
              3: "infrastructure lost (no Dask worker joined, or the scheduler went away); unfinished tasks "
                 "have no record, so --resume runs them"},
    "gate": {0: "every comparison of the suite was made, none worse or newly failing",
             1: "a comparison is worse or newly failing (a regression)",
             2: "usage error (bad baseline, suite or option), or not everything was compared: a condition, "
                "module or metric definition changed, or the baseline lacks a condition (the summary says "
                "\"compared k of n\"; metrics that neither side measured are left out of n)"},
}
_DEFAULT_EXIT_CODES = {0: "success"}


def exit_codes(command: str) -> dict[int, str]:
    """Every exit code of ``command`` and its meaning, in ascending order."""
    codes = {**EXIT_CODES.get(command, _DEFAULT_EXIT_CODES)}
    codes.setdefault(2, USAGE_ERROR)
    codes[130] = INTERRUPTED
    return dict(sorted(codes.items()))


def epilog(command: str) -> str:
    """The ``--help`` epilog: ``exit codes:`` and one line per code."""
    return "exit codes:\n" + "\n".join(f"  {code:<3d} {text}" for code, text in exit_codes(command).items())


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, except that an ``exit codes:`` epilog keeps its lines (a table)."""

    def _fill_text(self, text, width, indent):
        if text.startswith("exit codes:"):
            return "\n".join(indent + line for line in text.splitlines())
        return super()._fill_text(text, width, indent)


def document(subparsers: argparse._SubParsersAction) -> None:
    """Give every registered command its description and exit codes, unless it set its own."""
    for name, parser in subparsers.choices.items():
        if not parser.description:
            parser.description = DESCRIPTIONS[name]
        if not parser.epilog:
            parser.epilog = epilog(name)
            if parser.formatter_class is argparse.HelpFormatter:
                parser.formatter_class = HelpFormatter


__all__ = ["DESCRIPTIONS", "EXIT_CODES", "HelpFormatter", "exit_codes", "epilog", "document"]
