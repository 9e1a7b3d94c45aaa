"""The sweep heat maps' colour scale is centred on the tolerance (with the tolerance outside
the data's range, passing cells were coloured red and failing ones pale)."""
from __future__ import annotations

import pytest

from harness.report.figures import _heat_norm
from harness.report.sweep_data import TOLERANCES, within

CASES = {  # metric (its direction), cells all on one side of the tolerance or straddling it
    "higher, all failing": ("marker.coverage_2sigma", [0.5, 0.6, 0.8]),
    "higher, all passing": ("marker.coverage_2sigma", [0.85, 0.9, 0.99]),
    "lower, all failing": ("sway.rmse_deg", [0.2, 0.3, 0.5]),
    "lower, all passing": ("sway.rmse_deg", [0.01, 0.02, 0.05]),
    "lower, straddling": ("sway.rmse_deg", [0.01, 0.2, 0.5]),
    "lower, one value": ("sway.rmse_deg", [0.3]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_passing_cells_are_green_failing_ones_red_and_the_tolerance_is_the_middle(case):
    metric, values = CASES[case]
    cmap, norm = _heat_norm(metric, values)
    assert float(norm(TOLERANCES[metric].value)) == pytest.approx(0.5)
    for v in values:
        r, g, _, _ = cmap(float(norm(v)))
        assert (g > r) == within(metric, v), f"{metric} = {v}: rgb {r:.2f} {g:.2f}"
