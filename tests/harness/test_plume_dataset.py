"""``craneval render`` with dust plumes: each stereo view's truth carries the visibility along its rays."""
from __future__ import annotations

import numpy as np
import pytest

from harness.cli.main import main
from harness.io.exr import read_exr
from scenes import haze as H

TINY = ["-s", "render.resolution_scale=0.1", "-s", "render.spp=1"]
BACKGROUND_M = 30.0


def _scenario(tmp_path, rate_m: float):
    f = tmp_path / f"plume-{rate_m:g}.toml"
    f.write_text(f'preset = "paper-lab"\n[haze]\nenabled = true\nvisibility_m = {BACKGROUND_M}\ngrid_cell_m = 0.5\n'
                 f'[[haze.plumes]]\nsource_m = [3.0, 5.0, 0.2]\nrate_m = {rate_m}\nspread_m = 0.6\n')
    return f


def _visibility(tmp_path, rate_m):
    out = tmp_path / f"ds-{rate_m:g}"
    assert main(["render", str(_scenario(tmp_path, rate_m)), "--out", str(out), *TINY]) == 0
    return read_exr(out / "stereo/view0_truth.exr")["visibility_m"]


@pytest.mark.slow  # 40 s at load 5 with a cold kernel cache: HazePath's grid kernel compiles first
def test_visibility_truth_is_the_background_without_dust_and_lower_through_a_plume(tmp_path):
    empty = _visibility(tmp_path, 0.0)  # a plume of no dust: the grid carries the background only
    hit = np.isfinite(empty)
    assert hit.mean() > 0.9
    np.testing.assert_allclose(empty[hit], BACKGROUND_M, rtol=1e-4)
    dusty = _visibility(tmp_path, 3.0)
    assert np.all(dusty[hit] <= BACKGROUND_M * (1 + 1e-4))
    assert np.nanmin(dusty) < 0.7 * BACKGROUND_M  # rays through the plume see less far


def test_a_plume_needs_the_box_its_grid_fills():
    spec = H.HazeSpec(enabled=True, plumes=(H.PlumeSpec(source_m=(0, 0, 0), rate_m=1.0),))
    with pytest.raises(ValueError, match="bounds_m"):
        H.add_haze({"type": "scene", "cam": {"type": "perspective"}}, spec)
