"""The regression gate: statistics (``stats``), comparison (``comparison``), the baseline format
(``baseline``), outputs (``outputs``) and the gate suite that runs the real modules (``suite``).

The names below are the gate's public API; ``suite`` is not imported here since it pulls in the
renderer and the executors.
"""
from harness.gate.baseline import (
                                   BASELINE_KIND,
                                   FORMAT_VERSION,
                                   BaselineError,
                                   baseline_from_dict,
                                   baseline_to_dict,
                                   read_baseline,
                                   write_baseline,
)
from harness.gate.comparison import (
                                   NO_MEASUREMENT,
                                   NOISE_FACTOR,
                                   STATUSES,
                                   TESTS,
                                   Comparison,
                                   GateConfig,
                                   GateInputError,
                                   GateResult,
                                   NoMeasurementCount,
                                   Provenance,
                                   RunSamples,
                                   compare,
                                   min_baseline_seeds,
)
from harness.gate.outputs import (
                                   render_junit,
                                   render_markdown,
                                   write_junit,
                                   write_markdown,
)
from harness.gate.stats import bootstrap_p_worse, holm, mannwhitney_floor

__all__ = ["FORMAT_VERSION", "BASELINE_KIND", "NO_MEASUREMENT", "STATUSES", "TESTS", "NOISE_FACTOR",
           "BaselineError", "GateInputError", "Provenance", "NoMeasurementCount", "RunSamples", "GateConfig",
           "Comparison", "GateResult", "compare", "read_baseline", "write_baseline", "baseline_to_dict",
           "baseline_from_dict", "render_markdown", "render_junit", "write_markdown", "write_junit",
           "mannwhitney_floor", "min_baseline_seeds", "holm", "bootstrap_p_worse"]
